# All animals fused from one synchronised set of camera frames.

# stamp = the stamp of the frame set (the reference image stamp, copied from the
# source images); frame_id = the world frame (REP-103: x forward, y left, z up, metres).
std_msgs/Header header

# Keypoint order of every animal below: the fusion node's skeleton's keypoints
# (parameter skeleton; the 3D-POP pigeon by default).
string[] keypoint_names

# Cameras whose images contributed to this frame set.
string[] cameras

AnimalPose3D[] animals

# Frame sets shed upstream (the pose model could not keep up and skipped whole
# captures) since the previous message. A shed capture has no message at all;
# an animal missing from a published message was not seen in it.
uint32 frame_sets_shed
