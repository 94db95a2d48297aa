# The authors' FLIR Blackfly S with the Senko fisheye, calibrated under
# water (their 2024 tank calibration), in the parameter-file format of the
# Spinnaker camera driver their stack runs (spinnaker_sdk_camera_driver):
# one row a camera in each *_coeffs list, the intrinsic matrix row-major.
# The numbers are those of slensgra/Droplet_AUV_stack,
# param/flir_senko_barbados2024_tank.yaml; this file is ours.
#
# The driver's label says plumb_bob, but the four coefficients are the
# fisheye (Kannala-Brandt) model's k1..k4, which is how their localization
# reads them; tidemark reads a four-coefficient plumb_bob label so (see
# the README's "Camera files").
cam_ids:
- 19395495
master_cam: 19395495
image_width: 1440
image_height: 1080
distortion_model: plumb_bob
distortion_coeffs:
- [0.019230488157817856, -0.005150626645486822, 0.006663809618276714, -0.0016422394287517912]
# [fx s cx 0 fy cy 0 0 1]
intrinsic_coeffs:
- [443.461445, -0.768603, 729.970964, 0.0, 442.918447, 536.589714, 0.0, 0.0, 1.0]
# tidemark extension (as in blackfly_senko.yaml): the valid field, degrees
# off the optical axis. The fitted polynomial stays monotonic out to 114.8°,
# beyond what the tank calibration saw; a flat port narrows a lens's field
# in water (rays bend toward its normal) and a concentric dome keeps it, so
# the field is held to the 105° the lens sees in air.
max_field_angle_deg: 105.0
