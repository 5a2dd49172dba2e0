# Calibration of every camera of the rig; published latched (transient_local).

# frame_id = the world frame the extrinsics refer to.
std_msgs/Header header
CameraCalibration[] cameras
