# One animal detected in one camera image.

# Bounding box corners in pixels of the source image (same axes as Keypoint2D).
float32 x1
float32 y1
float32 x2
float32 y2

# Detector confidence in [0, 1] (1 for ground truth).
float32 score

# Keypoints in the order given by the enclosing array's keypoint_names.
Keypoint2D[] keypoints

# Per-camera track id assigned by a tracker, or TRACK_ID_NONE before tracking.
# Ground-truth messages carry the animal's identity here.
int64 TRACK_ID_NONE=-1
int64 track_id

# False while the tracker holds the track as tentative (fewer than min_hits
# consecutive matches); true for confirmed tracks and for ground truth.
bool track_confirmed
