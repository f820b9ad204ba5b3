image_width: 80
image_height: 60
camera_name: thermal
camera_matrix:
  rows: 3
  cols: 3
  data: [70.0, 0.0, 39.6, 0.0, 71.0, 29.1, 0.0, 0.0, 1.0]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [-0.21, 0.07, 0.0015, -0.001, -0.012]
