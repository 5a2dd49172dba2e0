# All animals detected (and, after a tracker, tracked) in one camera image.

# Copied from the source image: stamp = exposure time, frame_id = the camera's
# optical frame (z forward, x right, y down).
std_msgs/Header header

# Name of the camera in the rig calibration (e.g. "cam0").
string camera_name

# Size of the source image in pixels.
uint32 image_width
uint32 image_height

# Keypoint order used by every detection below (canonical 3D-POP order:
# hd_beak, hd_nose, hd_leftEye, hd_rightEye, bp_leftShoulder,
# bp_rightShoulder, bp_topKeel, bp_bottomKeel, bp_tail).
string[] keypoint_names

Detection2D[] detections
