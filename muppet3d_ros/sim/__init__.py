"""Synthetic multi-camera pigeon loft with full ground truth (ROS-free).

Modules, in the order data flows:

- :mod:`.scenario`: :class:`~.scenario.Scenario`, what to simulate (animals,
  duration, fps, cameras, resolution, seed, entries/exits, camera dropouts,
  crowding, stamp jitter).
- :mod:`.rig`: :func:`~.rig.make_rig`, cameras around a 2 m x 1.5 m arena.
- :mod:`.body`: a pigeon as ellipsoids with the 9 keypoints on their surfaces.
- :mod:`.motion`: walking, turning, standing, pecking, head bobbing; no
  interpenetration; birds stay in the arena.
- :mod:`.visibility`: ray-cast occlusion flags (0 outside, 1 occluded, 2 visible).
- :mod:`.sequence`: :func:`~.sequence.generate` -> :class:`~.sequence.SimSequence`
  (stamps, ids, 3D poses, 2D keypoints, visibility, boxes, dropout masks).
- :mod:`.noise`: :class:`~.noise.DetectionNoise` and
  :func:`~.noise.noisy_detections`, a 2D pose-detector model.
- :mod:`.render`: :class:`~.render.Renderer`, z-buffered images that agree
  with the visibility flags.
- :mod:`.export`: calibration files, MOT ground truth, the rosbag2 bag, 3D-POP files.

Everything is deterministic from the scenario's seed.
"""
