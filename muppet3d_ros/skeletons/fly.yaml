# DeepFly3D's tethered Drosophila (Guenel et al., eLife 2019; realdata/fly-7cam), 38 points.
name: fly
description: Drosophila, DeepFly3D's 38 points in its order (per side, legs front, middle, hind from body-coxa to tarsus tip, then antenna and three abdominal stripes; left side first).
keypoints: [LF_body_coxa, LF_coxa_femur, LF_femur_tibia, LF_tibia_tarsus, LF_tarsus_tip, LM_body_coxa, LM_coxa_femur, LM_femur_tibia, LM_tibia_tarsus, LM_tarsus_tip, LH_body_coxa, LH_coxa_femur, LH_femur_tibia, LH_tibia_tarsus, LH_tarsus_tip, L_antenna, L_stripe_0, L_stripe_1, L_stripe_2, RF_body_coxa, RF_coxa_femur, RF_femur_tibia, RF_tibia_tarsus, RF_tarsus_tip, RM_body_coxa, RM_coxa_femur, RM_femur_tibia, RM_tibia_tarsus, RM_tarsus_tip, RH_body_coxa, RH_coxa_femur, RH_femur_tibia, RH_tibia_tarsus, RH_tarsus_tip, R_antenna, R_stripe_0, R_stripe_1, R_stripe_2]
edges:
  - [LF_body_coxa, LF_coxa_femur]
  - [LF_coxa_femur, LF_femur_tibia]
  - [LF_femur_tibia, LF_tibia_tarsus]
  - [LF_tibia_tarsus, LF_tarsus_tip]
  - [LM_body_coxa, LM_coxa_femur]
  - [LM_coxa_femur, LM_femur_tibia]
  - [LM_femur_tibia, LM_tibia_tarsus]
  - [LM_tibia_tarsus, LM_tarsus_tip]
  - [LH_body_coxa, LH_coxa_femur]
  - [LH_coxa_femur, LH_femur_tibia]
  - [LH_femur_tibia, LH_tibia_tarsus]
  - [LH_tibia_tarsus, LH_tarsus_tip]
  - [L_stripe_0, L_stripe_1]
  - [L_stripe_1, L_stripe_2]
  - [RF_body_coxa, RF_coxa_femur]
  - [RF_coxa_femur, RF_femur_tibia]
  - [RF_femur_tibia, RF_tibia_tarsus]
  - [RF_tibia_tarsus, RF_tarsus_tip]
  - [RM_body_coxa, RM_coxa_femur]
  - [RM_coxa_femur, RM_femur_tibia]
  - [RM_femur_tibia, RM_tibia_tarsus]
  - [RM_tibia_tarsus, RM_tarsus_tip]
  - [RH_body_coxa, RH_coxa_femur]
  - [RH_coxa_femur, RH_femur_tibia]
  - [RH_femur_tibia, RH_tibia_tarsus]
  - [RH_tibia_tarsus, RH_tarsus_tip]
  - [R_stripe_0, R_stripe_1]
  - [R_stripe_1, R_stripe_2]
flip_pairs:
  - [LF_body_coxa, RF_body_coxa]
  - [LF_coxa_femur, RF_coxa_femur]
  - [LF_femur_tibia, RF_femur_tibia]
  - [LF_tibia_tarsus, RF_tibia_tarsus]
  - [LF_tarsus_tip, RF_tarsus_tip]
  - [LM_body_coxa, RM_body_coxa]
  - [LM_coxa_femur, RM_coxa_femur]
  - [LM_femur_tibia, RM_femur_tibia]
  - [LM_tibia_tarsus, RM_tibia_tarsus]
  - [LM_tarsus_tip, RM_tarsus_tip]
  - [LH_body_coxa, RH_body_coxa]
  - [LH_coxa_femur, RH_coxa_femur]
  - [LH_femur_tibia, RH_femur_tibia]
  - [LH_tibia_tarsus, RH_tibia_tarsus]
  - [LH_tarsus_tip, RH_tarsus_tip]
  - [L_antenna, R_antenna]
  - [L_stripe_0, R_stripe_0]
  - [L_stripe_1, R_stripe_1]
  - [L_stripe_2, R_stripe_2]
# The thorax carries the six body-coxa joints rigidly.
rigid_parts:
  - [LF_body_coxa, LM_body_coxa, LH_body_coxa, RF_body_coxa, RM_body_coxa, RH_body_coxa]
anchor: LM_body_coxa
# Body about 2.5 mm; legs spread reach about 5 mm.
size: {body_length_m: 0.004, min_body_m: 0.001, max_body_m: 0.012}
# A leg swinging about 1 mm at 15 Hz accelerates by A w^2 = 9 m/s^2, far more than the
# pigeon's 30 m/s^2 scaled to a fly's size (0.4 m/s^2) allows.
motion: {accel_std: 10.0}
