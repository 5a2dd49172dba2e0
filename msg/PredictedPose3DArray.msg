# Every identity's pose predicted by the fusion's 3D filter to one instant,
# published at a rate of its own (parameter prediction.rate_hz), not the cameras'.

# stamp = the instant predicted to: the publish time plus horizon_s;
# frame_id = the world frame.
std_msgs/Header header

# How far past the publish time the poses are predicted (s; parameter prediction.horizon_s).
float32 horizon_s

# Stamp of the newest fused frame set the prediction starts from (its source images' stamp).
builtin_interfaces/Time source_stamp

# Keypoint order of every animal below (the fusion node's skeleton's).
string[] keypoint_names

# The animals of the newest fused frame set, every field at header.stamp:
# keypoints and velocities predicted, position_std and expected_error_m the
# prediction's expected error, age_s the time since each was last triangulated.
# state, confidence, num_views and reprojection_error are the frame set's.
AnimalPose3D[] animals
