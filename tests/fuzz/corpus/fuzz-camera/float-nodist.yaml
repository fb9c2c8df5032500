%YAML:1.0
---
image_width: 100
image_height: 50
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: f
   data: [ 50., 0., 49.5, 0., 50., 24.5, 0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 0
   cols: 0
   dt: d
