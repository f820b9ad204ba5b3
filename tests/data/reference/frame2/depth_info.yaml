image_width: 96
image_height: 72
camera_name: depth
camera_matrix:
  rows: 3
  cols: 3
  data: [80.0, 0.0, 47.3, 0.0, 81.0, 35.8, 0.0, 0.0, 1.0]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [0.0, 0.0, 0.0, 0.0, 0.0]
