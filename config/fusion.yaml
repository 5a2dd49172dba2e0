# Fusion node (fusion_node): synchronises every camera's tracks, fuses them into
# 3D poses with global identities.
/**:
  ros__parameters:
    # Camera names; the node subscribes <cam>/tracks for each.
    cameras: [cam0, cam1, cam2, cam3]
    # Rig calibration: our YAML, an Anipose calibration.toml or a 3D-POP sequence
    # directory. Empty: wait for the latched muppet3d/calibration topic (bags carry it).
    calibration: ""
    # Metres per translation unit of the calibration file; 0: the file's own (our
    # YAML: metres; Anipose: [metadata] unit_scale, else millimetres; 3D-POP: mm).
    # A YAML camera without K takes its intrinsics from <cam>/camera_info.
    calibration_unit_scale: 0.0
    # Frame of the published poses and markers (REP-103, metres, z up).
    world_frame: world
    # Keypoint layout: a shipped skeleton (pigeon, mouse, fly, human; muppet3d_ros/skeletons/)
    # or the path of a skeleton YAML. Tracks are reordered to it by the names they carry
    # (messages of other names are rejected: rejected/keypoint_names); poses carry its
    # names, markers its edges, and its body length scales the distance gates. Nodes
    # started by the launch file, graph_node or the demo take config/graph.yaml's instead.
    skeleton: pigeon
    # Identity mode: reassociate | cluster_once | paper. Empty: algorithm.identity.mode.
    mode: ""
    # QoS of the tracks subscriptions: reliable | best_effort | sensor_data.
    tracks_reliability: reliable
    # Per camera. A fusion slower than the trackers loses the oldest queued tracks;
    # they are counted as not_received/<cam>/tracks in the diagnostics.
    queue_depth: 10
    # Markers vanish this long after their frame set unless refreshed (s).
    marker_lifetime_s: 0.5
    prediction:
      # muppet3d/predicted: every identity moved with its body's motion to the publish
      # time plus horizon_s (a display's own latency), rate_hz times a second (0: off).
      rate_hz: 100.0
      horizon_s: 0.0
      # The body's velocity and turn are fitted over this much recent history (s).
      window_s: 0.2
      # Largest share of a core the stream may take (a prediction of 10 birds costs
      # about 7 ms here): ticks beyond it are skipped, so the frame sets come first.
      max_load: 0.5
    sync:
      # Largest difference between the capture times (stamp less the camera's learned
      # shutter phase) of the views of one frame set (s), until the frame period is
      # learned, and the smallest after; keep it under half a frame period.
      slop_s: 0.010
      # Once the frame period is learned, the window grows to this fraction of it
      # (<= 0.5); 0 keeps slop_s.
      slop_period_fraction: 0.5
      # Wait (wall clock) for a missing view after a window's first message, beyond
      # how much later that camera's frames typically arrive (s).
      deadline_s: 0.100
      # Longest wait for a camera whose frames always arrive late (a slow pose node);
      # a camera later than this is not waited for (s).
      max_wait_s: 1.0
      # A camera whose stamps run this far ahead of most other cameras' has a wrong
      # clock: its frames are left out until it agrees again (s).
      max_clock_offset_s: 0.2
      # A camera silent this long stops holding the others back until it publishes again (s).
      stale_timeout_s: 1.0
      # Fewest views a frame set needs; smaller ones are dropped (counted).
      min_views: 2
      # Messages buffered per camera; the oldest is dropped beyond it (counted).
      # Keep it above max_wait_s times the frame rate.
      max_buffer: 60
      # A stamp this far back means the source restarted (bag loop): reset (s).
      reset_jump_s: 1.0
      # How often the deadline is checked (s).
      poll_period_s: 0.010
    # Fusion algorithm (core/fusion.py FusionConfig); every key is a parameter
    # algorithm.<section>.<name>. Units SI; identity costs in box sizes sqrt(w h).
    algorithm:
      # Consecutive frame sets of agreeing views that confirm a new identity (a
      # frame set with three agreeing views confirms it at once, on a rig of three
      # or more cameras).
      confirm_frames: 3
      # Frame sets over which an identity's confidence (share triangulated) is averaged.
      confidence_window: 30
      identity:
        # reassociate (match every frame set, repair switches, late entries),
        # cluster_once (bind once with our clustering, then follow track ids) or
        # paper (3D-MuPPET's public code step by step; needs num_animals).
        mode: reassociate
        # Candidates join a cluster below this mean keypoint distance (paper: 200 mm).
        cluster_max_distance_m: 0.2
        # A pair of 2D poses is a 3D candidate when its keypoint rays pass this close.
        candidate_max_ray_gap_m: 0.03
        # Keypoints below this confidence are ignored by matching and clustering.
        min_keypoint_confidence: 0.2
        # Fewest keypoints a matching cost or candidate may rest on.
        min_shared_keypoints: 3
        # Largest reprojection cost of a match, in box sizes.
        match_gate: 0.6
        # Cost discount for an identity's bound track (hysteresis).
        keep_bonus: 0.15
        # Frame sets of disagreement before a bound track counts as switched.
        switch_frames: 5
        # Cameras that must agree on an unexplained animal to found an identity.
        min_views_new: 2
        # A new cluster closer than this to an identity's pose is that identity (m).
        new_identity_min_separation_m: 0.15
        # Only confirmed tracks may found an identity.
        require_confirmed_tracks: true
        # Identities unseen this long are retired (IDs are never reused) (s).
        retire_after_s: 3.0
        # Animals in the group; 0: unknown. Given, at most this many identities
        # exist and an animal back after its identity retired gets that id again.
        num_animals: 0
        # A retired identity can be an animal back this far per second away (m/s).
        reidentify_max_speed_m_s: 1.0
        # Bone lengths closer than this (relative) to the best fit's: ambiguous.
        reidentify_bone_margin: 0.03
        # A 3D candidate with a keypoint below/above these heights above the floor
        # is no animal: a wrong cross-view pairing is off its true depth (m). Only
        # where the world's up axis and floor are known (the world section).
        min_height_m: -0.03
        max_height_m: 3.0
        # A 3D candidate's largest keypoint distance must lie within these (m);
        # .nan: the skeleton's size priors (its file's size: min_body_m, max_body_m).
        min_body_size_m: .nan
        max_body_size_m: .nan
        # An identity's views agree when its keypoints reproject within this many
        # box sizes of its detections (mean); right pairings stay near the noise.
        max_view_disagreement: 0.2
        # Frame sets in a row of disagreeing views that dissolve an identity (its
        # detections are clustered again); above switch_frames.
        dissolve_frames: 10
      triangulation:
        # Fewest views per keypoint.
        min_views: 2
        # Views reprojecting farther than this are outliers (px, for images
        # gate_reference_width wide; each camera's gate scales with its width:
        # 10 px at 640 is 60 px at 3840).
        reproj_gate_px: 10.0
        # Image width (px) the gate is given for; 0: the gate is used as it is.
        gate_reference_width: 640.0
        # Views of a keypoint below this confidence are not used (0: every view
        # with a positive confidence is).
        min_confidence: 0.0
        # Lowest weight of a used view. With learn_weights it bounds the learned
        # weights; without, confidence ranks views above it (prior weights).
        weight_floor: 0.1
        # Each frame's own outlier bound: this many times the median error of views
        # outside the winning two-view hypothesis (0: only the fixed gate).
        outlier_scale: 5.0
        # Lowest such bound (px, for images gate_reference_width wide).
        min_gate_px: 1.5
        # Weigh views by what the frame's residuals say each confidence is worth,
        # not by the confidence itself (detectors differ in what it means).
        learn_weights: true
        # Gauss-Newton refinement after the DLT.
        refine: true
      smoothing:
        # Constant-velocity Kalman filter (core/smoothing.py SmoothingConfig).
        # Process noise: std of the white acceleration (m/s^2).
        accel_std: 30.0
        # Std of a triangulated keypoint at confidence 1 (m); divided by the confidence.
        measurement_std: 0.01
        # Velocity std of a newly started keypoint (m/s).
        init_velocity_std: 2.0
        # Confidences are clipped to at least this before scaling the measurement std.
        min_confidence: 0.1
        # Chi-square probability of the 3D innovation gate (0: no gating).
        gate_probability: 0.9999
        # Consecutive gated measurements that restart a keypoint at the measurement.
        gate_reset_after: 5
        # Longest prediction without a measurement before a keypoint is dropped (s).
        max_coast_s: 1.0
        # Time over which a keypoint's velocity is forgotten (s; .inf: constant velocity).
        velocity_memory_s: 0.05
      skeleton:
        # Learned bone lengths (core/skeleton.py SkeletonConfig) check keypoints
        # triangulated from few views and place those that disagree.
        enabled: true
        # Views both ends of a bone need in a frame to teach its length.
        learn_min_views: 3
        # Frames a bone needs before it is used.
        min_samples: 15
        # Largest change of a learned length per frame (m).
        clip_m: 0.005
        # Keypoints from at most this many views are checked.
        few_views: 2
        # RMS disagreement with the bones beyond which a keypoint is placed (m).
        tolerance_m: 0.012
        # Well-seen partners a keypoint needs to be placed.
        min_anchors: 2
        # Where fewer partners are well seen (an animal only two views see): median
        # disagreement with all partners beyond which a keypoint is placed by those
        # partners that agree with the others (m).
        peer_tolerance_m: 0.03
        # A checked keypoint that moved from its prediction this much farther than
        # its partners moved from theirs is placed too: a rigid part moves as a whole (m).
        max_jump_m: 0.05
        # Std of the Kalman prediction as the placement's prior (m).
        prior_std_m: 0.02
        # Factor on the confidence of a placed keypoint.
        placed_confidence: 0.3
      # Check each camera's views against what the other cameras agree on
      # (core/view_consistency.py); a camera that keeps disagreeing is named in the
      # diagnostics, down-weighted, then left out of the triangulation.
      check_consistency: true
      consistency:
        # Frame sets each camera's running figures cover.
        window: 100
        # Frame sets with a figure a camera needs before it is judged.
        min_frames: 20
        # Largest median landing error (box sizes) of a camera agreeing with a frame
        # set's best camera pair.
        agree_box: 0.15
        # A camera is flagged (left out) at this many times the other cameras' figure...
        flag_ratio: 3.0
        # ... and cleared at this many; between the two its weight falls linearly.
        clear_ratio: 2.0
        # Least reference figure (box sizes) a camera is compared with.
        floor_box: 0.02
        # Keypoints a camera must share with a camera pair's points for a figure.
        min_points: 3
        # Check every this many frame sets (the check costs about half a fusion step).
        interval: 3
      world:
        # The world frame's up axis and floor (core/world.py WorldConfig): the
        # height gates need both. [] / .nan: from the calibration where it declares
        # them (our YAML's up/floor_m, 3D-POP's Vicon world), else estimated from
        # where the animals walk. The simulator's world: up [0.0, 0.0, 1.0], floor 0.0.
        up: []
        floor_m: .nan
        # Estimate what neither gives (logged as an identity event when found).
        estimate: true
        # Animal poses the estimate waits for.
        estimate_samples: 60
        # Accept the floor only where the animals' spread across it is at most this
        # fraction of their spread along it.
        max_flatness: 0.25
