# The fused 3D pose of one animal.

uint8 STATE_TENTATIVE=0   # seen, not yet confirmed by enough frames or views
uint8 STATE_CONFIRMED=1   # triangulated in this frame set
uint8 STATE_COASTING=2    # not triangulated in this frame set; keypoints are the filter's prediction

# Global identity, stable across cameras and time (never reused in a run).
int64 id
uint8 state

# Keypoints in metres in the world frame of the enclosing array, in the order of
# its keypoint_names. Where the keypoint could not be estimated the point is
# (0, 0, 0) and valid is false (bags recorded before valid existed hold NaN).
geometry_msgs/Point[] keypoints

# Per keypoint: confidence in [0, 1] (0 where missing) and the number of camera
# views that supported the triangulation (0 where missing or predicted).
float32[] confidence
uint16[] num_views

# Mean reprojection error of the triangulated keypoints over their supporting
# views, in pixels; 0 with has_reprojection_error false when nothing was
# triangulated in this frame set.
float32 reprojection_error
bool has_reprojection_error

# Per keypoint: whether keypoints, velocities and position_std hold an estimate.
# No float field carries NaN: JSON bridges (rosbridge, Foxglove) cannot.
bool[] valid

# Per keypoint: velocity in m/s (world frame) from the 3D filter; (0, 0, 0) where not valid.
geometry_msgs/Vector3[] velocities

# Per keypoint: standard deviation (m) of the position along each world axis
# (the filter's axes share one variance); 0 where not valid.
float32[] position_std

# Seconds from when the animal was last triangulated to the enclosing header's
# stamp: 0 in the frame set that triangulated it; a prediction's age.
float32 age_s

# Expected 3D distance (m) of the keypoints from the truth: the root mean square
# over the valid keypoints of sqrt(3) position_std; 0 where none is valid.
float32 expected_error_m

# Head pose in the world frame, where the skeleton declares a head and its
# front and back keypoints are valid: position = mean of the head's keypoints,
# orientation = the head frame (x forward back -> front, y left, z up; core/head.py).
# has_head false: identity orientation at (0, 0, 0).
geometry_msgs/Pose head
bool has_head
