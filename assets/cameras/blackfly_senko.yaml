%YAML:1.0
---
# The authors' camera: FLIR Blackfly S BFS-U3-16S2M (monochrome, 1440x1080)
# behind a Senko fisheye lens, calibrated in OpenCV's fisheye
# (Kannala-Brandt) model. Values from the project's DESIGN.md, "Defaults,
# from the references" (Lensgraf et al., hardware setup of Sec. VI-A).
# Laid out as cv::FileStorage writes it.
calibration_time: "2024-05-01 12:00:00"
image_width: 1440
image_height: 1080
distortion_model: fisheye
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 3.9421e+02, 0., 7.2266e+02, 0., 3.9343e+02, 5.3660e+02, 0., 0.,
       1. ]
distortion_coefficients: !!opencv-matrix
   rows: 4
   cols: 1
   dt: d
   data: [ -1.33e-04, 7.506e-03, -9.86e-04, -1.11e-04 ]
# tidemark extension: the lens's valid field, degrees off the optical axis
# ("the default lens sees about 105 degrees"). Readers that do not know the
# key ignore it.
max_field_angle_deg: 105.0
