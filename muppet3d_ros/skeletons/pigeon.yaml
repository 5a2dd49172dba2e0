# The 3D-POP pigeon (Naik et al., CVPR 2023; used by 3D-MuPPET): the default skeleton.
name: pigeon
description: 3D-POP pigeon, 9 keypoints (head and body), the order of its annotation files.
keypoints: [hd_beak, hd_nose, hd_leftEye, hd_rightEye, bp_leftShoulder, bp_rightShoulder,
  bp_topKeel, bp_bottomKeel, bp_tail]
edges:
  - [hd_beak, hd_nose]
  - [hd_nose, hd_leftEye]
  - [hd_nose, hd_rightEye]
  - [hd_leftEye, hd_rightEye]
  - [hd_nose, bp_topKeel]
  - [bp_topKeel, bp_leftShoulder]
  - [bp_topKeel, bp_rightShoulder]
  - [bp_leftShoulder, bp_tail]
  - [bp_rightShoulder, bp_tail]
  - [bp_topKeel, bp_bottomKeel]
  - [bp_bottomKeel, bp_tail]
flip_pairs:
  - [hd_leftEye, hd_rightEye]
  - [bp_leftShoulder, bp_rightShoulder]
# Head and body are each nearly rigid: their bone lengths are learned per bird.
rigid_parts:
  - [hd_beak, hd_nose, hd_leftEye, hd_rightEye]
  - [bp_leftShoulder, bp_rightShoulder, bp_topKeel, bp_bottomKeel, bp_tail]
# 3D-MuPPET scores 3D tracking on the bottom keel with a 30 mm gate.
anchor: bp_bottomKeel
head: {front: hd_beak, back: hd_nose, left: hd_leftEye, right: hd_rightEye}
size: {body_length_m: 0.3, min_body_m: 0.08, max_body_m: 0.6}
