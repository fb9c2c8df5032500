%YAML:1.0
---
# Camera of the H-811.I2 hexapod set-up (Schempp & Schulz, Sensors 2022): Daheng MER2-503-36U3M,
# 2448x2048 px of 3.45 um, 35 mm lens with a 10 mm spacer. camera_matrix is eq. (18) of the
# paper; the paper reports no distortion, hence five zero coefficients.
rows: width: 2448
image_height: 2048
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 13742.116, 0., 1224., 0., 13742.116, 1024., 0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 1
   cols: 5
   dt: d
   data: [ 0., 0., 0., 0., 0. ]
