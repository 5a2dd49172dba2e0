# One global identity and the per-camera tracks bound to it.

int64 global_id

# Parallel to the enclosing table's camera_names: the bound per-camera track id,
# or -1 where no track of that camera is bound.
int64[] track_ids

# Parallel to camera_names: mean reprojection error of the bound track against
# the identity's 3D pose, in pixels, when the binding was last confirmed; 0 with
# cost_valid false where unbound or not yet measured (bags recorded before
# cost_valid existed hold NaN there).
float32[] costs
bool[] cost_valid

# Overall confidence in this identity in [0, 1] (fraction of recent frame sets in
# which it was triangulated).
float32 confidence
