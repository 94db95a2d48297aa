# The default camera as a Kalibr camchain (kalibr_calibrate_cameras output):
# pinhole projection with equidistant distortion.
cam0:
  cam_overlaps: []
  camera_model: pinhole
  distortion_coeffs: [-0.000133, 0.007506, -0.000986, -0.000111]
  distortion_model: equidistant
  intrinsics: [394.21, 393.43, 722.66, 536.6]
  resolution: [1440, 1080]
  rostopic: /camera/image_raw
  T_cam_imu:
  - [1.0, 0.0, 0.0, 0.0]
  - [0.0, 1.0, 0.0, 0.0]
  - [0.0, 0.0, 1.0, 0.0]
  - [0.0, 0.0, 0.0, 1.0]
