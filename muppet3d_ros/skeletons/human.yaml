# The COCO person keypoints (Lin et al., ECCV 2014): what most human pose models output.
name: human
description: Human body, the 17 COCO keypoints in their order.
keypoints: [nose, left_eye, right_eye, left_ear, right_ear, left_shoulder, right_shoulder,
  left_elbow, right_elbow, left_wrist, right_wrist, left_hip, right_hip, left_knee, right_knee,
  left_ankle, right_ankle]
edges:
  - [left_ankle, left_knee]
  - [left_knee, left_hip]
  - [right_ankle, right_knee]
  - [right_knee, right_hip]
  - [left_hip, right_hip]
  - [left_shoulder, left_hip]
  - [right_shoulder, right_hip]
  - [left_shoulder, right_shoulder]
  - [left_shoulder, left_elbow]
  - [right_shoulder, right_elbow]
  - [left_elbow, left_wrist]
  - [right_elbow, right_wrist]
  - [left_eye, right_eye]
  - [nose, left_eye]
  - [nose, right_eye]
  - [left_eye, left_ear]
  - [right_eye, right_ear]
flip_pairs:
  - [left_eye, right_eye]
  - [left_ear, right_ear]
  - [left_shoulder, right_shoulder]
  - [left_elbow, right_elbow]
  - [left_wrist, right_wrist]
  - [left_hip, right_hip]
  - [left_knee, right_knee]
  - [left_ankle, right_ankle]
rigid_parts:
  - [nose, left_eye, right_eye, left_ear, right_ear]
  - [left_shoulder, right_shoulder, left_hip, right_hip]
anchor: left_hip
# The head's forward axis: from between the ears to the nose; the ears fix its roll.
head: {front: nose, back: [left_ear, right_ear], left: left_ear, right: right_ear}
size: {body_length_m: 1.7, min_body_m: 0.3, max_body_m: 2.5}
