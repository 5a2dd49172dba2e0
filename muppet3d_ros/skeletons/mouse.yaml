# The 15-node mouse of the SLEAP / sleap-anipose minimal session (realdata/mouse-4cam).
name: mouse
description: Mouse, 15 nodes, as labelled in sleap-anipose's minimal session (TTI = tail-trunk intersection).
keypoints: [Nose, Ear_R, Ear_L, TTI, TailTip, Head, Trunk, Tail_0, Tail_1, Tail_2,
  Shoulder_left, Shoulder_right, Haunch_left, Haunch_right, Neck]
# The labelling's own edges (its edge_names).
edges:
  - [TTI, Head]
  - [TTI, Tail_0]
  - [TTI, Tail_1]
  - [TTI, Tail_2]
  - [TTI, Haunch_left]
  - [TTI, Haunch_right]
  - [TTI, Trunk]
  - [Head, Nose]
  - [Head, Neck]
  - [Head, Shoulder_left]
  - [Head, Shoulder_right]
  - [Head, Ear_R]
  - [Head, Ear_L]
  - [TTI, TailTip]
flip_pairs:
  - [Ear_L, Ear_R]
  - [Shoulder_left, Shoulder_right]
  - [Haunch_left, Haunch_right]
# The head keeps its shape; the body bends and the tail swings, so they are no rigid part.
rigid_parts:
  - [Nose, Ear_R, Ear_L, Head]
anchor: Trunk
head: {front: Nose, back: Head, left: Ear_L, right: Ear_R}
# Nose to tail-tip about 0.17 m for an adult mouse; nose to tail base about 0.1 m.
size: {body_length_m: 0.1, min_body_m: 0.02, max_body_m: 0.3}
