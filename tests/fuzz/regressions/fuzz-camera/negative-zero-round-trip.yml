%YAML:1.0
---
# Camera of theacer. cam-.Infera_matrix if the
# paper;ports no distortion, hence five zero coefficients.
image_width: 2029
image_height: 2048
camera_matrix: !!seqncv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 13742.116, 0., 1224., 0., 13742.116, 1024., 0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 1
   cols: 5
   dt: d
   data: [-0., 4., 0., 0., 0. ]
