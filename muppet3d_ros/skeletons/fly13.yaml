# Two freely walking Drosophila seen from above (realdata/flies-2-one-view, SLEAP's
# tests/data/tracks): the .slp's own 13 nodes and 12 edges, in its node order.
name: fly13
description: Drosophila from above, 13 SLEAP nodes (head, thorax, abdomen, wing tips, leg tips of the fore, mid and hind legs, eyes), as labelled in SLEAP's tracking test clip.
keypoints: [head, thorax, abdomen, wingL, wingR, forelegL4, forelegR4, midlegL4, midlegR4,
  hindlegL4, hindlegR4, eyeL, eyeR]
# The labelling's own edges (its edge_names).
edges:
  - [head, eyeL]
  - [head, eyeR]
  - [thorax, head]
  - [thorax, abdomen]
  - [thorax, wingL]
  - [thorax, wingR]
  - [thorax, forelegL4]
  - [thorax, forelegR4]
  - [thorax, midlegL4]
  - [thorax, midlegR4]
  - [thorax, hindlegL4]
  - [thorax, hindlegR4]
# The .slp declares no symmetries; these are its L/R node names.
flip_pairs:
  - [wingL, wingR]
  - [forelegL4, forelegR4]
  - [midlegL4, midlegR4]
  - [hindlegL4, hindlegR4]
  - [eyeL, eyeR]
# The head capsule carries the eyes; legs, wings and abdomen move against the thorax.
rigid_parts:
  - [head, eyeL, eyeR]
anchor: thorax
head: {front: head, back: thorax, left: eyeL, right: eyeR}
# Body (head to wing tips) about 3 mm, as DeepFly3D's fly (fly.yaml).
size: {body_length_m: 0.004, min_body_m: 0.001, max_body_m: 0.012}
