%YAML:1.0
---#
 heht: 2048
ca---mera_matrix, 0ff ec/t: 2047
camera_matrix., .010caMera_mat<cols*>-ficients: 