%YAML:1.0
---
# Camera of tcamera_matrix: !!opencv-matrix
   rows: 3
 -  -matrix
   rows: 3
data: [ 0., 0., 0., 0., 0. ]
ta: [ 0., 0., 0., 0., 0. ]
