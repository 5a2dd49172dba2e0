# Fusion node (fusion_node): synchronises every camera's tracks, fuses them into
# 3D poses with global identities.
/**:
  ros__parameters:
    # Camera names; the node subscribes <cam>/tracks for each.
    cameras: [cam0, cam1, cam2, cam3]
    # Rig calibration: our YAML, an Anipose calibration.toml or a 3D-POP sequence
    # directory. Empty: wait for the latched muppet3d/calibration topic (bags carry it).
    calibration: ""
    # Frame of the published poses and markers (REP-103, metres, z up).
    world_frame: world
    # Identity mode: reassociate | first_frame (the paper's). Empty: algorithm.identity.mode.
    mode: ""
    # QoS of the tracks subscriptions: reliable | best_effort | sensor_data.
    tracks_reliability: reliable
    queue_depth: 10
    # Markers vanish this long after their frame set unless refreshed (s).
    marker_lifetime_s: 0.5
    sync:
      # Largest stamp difference between the views of one frame set (s);
      # keep it under half a frame period.
      slop_s: 0.010
      # Longest wait (wall clock) for a missing view after a window's first message (s).
      deadline_s: 0.100
      # A camera silent this long stops holding the others back until it publishes again (s).
      stale_timeout_s: 1.0
      # Fewest views a frame set needs; smaller ones are dropped (counted).
      min_views: 2
      # Messages buffered per camera; the oldest is dropped beyond it (counted).
      max_buffer: 30
      # A stamp this far back means the source restarted (bag loop): reset (s).
      reset_jump_s: 1.0
      # How often the deadline is checked (s).
      poll_period_s: 0.010
