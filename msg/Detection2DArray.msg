# All animals detected (and, after a tracker, tracked) in one camera image.

# Copied from the source image: stamp = exposure time, frame_id = the camera's
# optical frame (z forward, x right, y down).
std_msgs/Header header

# Name of the camera in the rig calibration (e.g. "cam0").
string camera_name

# Size of the source image in pixels.
uint32 image_width
uint32 image_height

# Keypoint order used by every detection below: the order of keypoint_names
# (the node's skeleton, parameter skeleton; the 3D-POP pigeon by default). A
# receiver takes the keypoints by these names into its own skeleton's order and
# rejects a message whose names are not its skeleton's keypoints.
string[] keypoint_names

Detection2D[] detections
