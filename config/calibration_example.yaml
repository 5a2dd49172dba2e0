# Example rig calibration: four 1920x1080 cameras on the corners of a 3.5 m square,
# 2 m up, all looking at a point 0.3 m above the arena centre.
#
# Schema (see muppet3d_ros/core/calibration.py; load with load_calibration()):
#   world_frame   frame the extrinsics refer to (REP-103, metres, z up)
#   cameras       list, one entry per camera:
#     name        unique camera name, also its topic namespace
#     frame_id    optional optical frame id (default <name>_optical_frame)
#     width/height  image size in pixels
#     K           3x3 camera matrix [[fx, 0, cx], [0, fy, cy], [0, 0, 1]] in pixels
#     dist        OpenCV distortion (k1, k2, p1, p2[, k3[, k4, k5, k6]]); 0, 4, 5 or 8 values
#     R or rvec   world-to-camera rotation: 3x3 matrix, or a Rodrigues vector (radians)
#     t           world-to-camera translation in metres: x_cam = R @ x_world + t
world_frame: world
cameras:
  - name: cam0
    width: 1920
    height: 1080
    K: [[1400.0, 0.0, 960.0], [0.0, 1400.0, 540.0], [0.0, 0.0, 1.0]]
    dist: [-0.12, 0.05, 0.0005, -0.0003, 0.0]
    rvec: [0.956263, 2.308623, -1.221948]
    t: [0.0, 0.2481, 3.1919]
  - name: cam1
    width: 1920
    height: 1080
    K: [[1400.0, 0.0, 960.0], [0.0, 1400.0, 540.0], [0.0, 0.0, 1.0]]
    dist: [-0.12, 0.05, 0.0005, -0.0003, 0.0]
    rvec: [0.956263, -2.308623, 1.221948]
    t: [0.0, 0.2481, 3.1919]
  - name: cam2
    width: 1920
    height: 1080
    K: [[1400.0, 0.0, 960.0], [0.0, 1400.0, 540.0], [0.0, 0.0, 1.0]]
    dist: [-0.12, 0.05, 0.0005, -0.0003, 0.0]
    rvec: [2.035302, -0.84305, 0.446224]
    t: [0.0, 0.2481, 3.1919]
  - name: cam3
    width: 1920
    height: 1080
    K: [[1400.0, 0.0, 960.0], [0.0, 1400.0, 540.0], [0.0, 0.0, 1.0]]
    dist: [-0.12, 0.05, 0.0005, -0.0003, 0.0]
    rvec: [2.035302, 0.84305, -0.446224]
    t: [0.0, 0.2481, 3.1919]
