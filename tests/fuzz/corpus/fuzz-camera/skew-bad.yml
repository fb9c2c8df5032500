%YAML:1.0
image_width: 2448
image_height: -1
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 13742.116, 1., 1224., 0., 13742.116, 1024., 0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 2
   cols: 2
   dt: d
   data: [ 0., 0., 0., 0. ]
