# The default camera as a ROS sensor_msgs/CameraInfo YAML file (the format
# camera_calibration and camera_info_manager write), equidistant model.
image_width: 1440
image_height: 1080
camera_name: blackfly_senko
camera_matrix:
  rows: 3
  cols: 3
  data: [394.21, 0, 722.66, 0, 393.43, 536.6, 0, 0, 1]
distortion_model: equidistant
distortion_coefficients:
  rows: 1
  cols: 4
  data: [-0.000133, 0.007506, -0.000986, -0.000111]
rectification_matrix:
  rows: 3
  cols: 3
  data: [1, 0, 0, 0, 1, 0, 0, 0, 1]
projection_matrix:
  rows: 3
  cols: 4
  data: [394.21, 0, 722.66, 0, 0, 393.43, 536.6, 0, 0, 0, 1, 0]
