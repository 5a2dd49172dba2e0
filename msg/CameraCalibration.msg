# Intrinsic and extrinsic calibration of one camera (OpenCV model).

string name
# Optical frame id of this camera (z forward, x right, y down).
string frame_id
uint32 width
uint32 height

# Row-major 3x3 camera matrix in pixels.
float64[9] k
# OpenCV distortion coefficients (k1, k2, p1, p2[, k3[, k4, k5, k6]]).
float64[] d

# World-to-camera transform: x_cam = R * x_world + t, R row-major, t in metres.
float64[9] r
float64[3] t
