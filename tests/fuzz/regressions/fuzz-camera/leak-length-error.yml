%YAML:1.0
image_width: 2448
image_height: -1
=camera dat]a: [ 13742.116, 1., 1224.,image_height: , 1024., 0., 0., 142.116, 1., 1224., 0., 13742.116, 1024., 0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 2
   :csol 2
   dt: d
   data: [ 0., 0., 0., 0. ]
