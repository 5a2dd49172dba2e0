# The fused 3D pose of one animal.

uint8 STATE_TENTATIVE=0   # seen, not yet confirmed by enough frames or views
uint8 STATE_CONFIRMED=1   # triangulated in this frame set
uint8 STATE_COASTING=2    # not triangulated in this frame set; keypoints are the filter's prediction

# Global identity, stable across cameras and time (never reused in a run).
int64 id
uint8 state

# Keypoints in metres in the world frame of the enclosing array, in the order of
# its keypoint_names. NaN where the keypoint could not be estimated.
geometry_msgs/Point[] keypoints

# Per keypoint: confidence in [0, 1] (0 where missing) and the number of camera
# views that supported the triangulation (0 where missing or predicted).
float32[] confidence
uint8[] num_views

# Mean reprojection error of the triangulated keypoints over their supporting
# views, in pixels; NaN when nothing was triangulated in this frame set.
float32 reprojection_error
