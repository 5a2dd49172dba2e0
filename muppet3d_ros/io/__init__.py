"""Other labs' recordings in, and results out, without ROS.

In: :mod:`.session` reads a recording folder into a :class:`~.session.Session`
(rig, per-camera images and 2D predictions in a skeleton's order), from an
Anipose-style session (:mod:`.anipose`: ``calibration.toml`` and one folder per
camera with a video and SLEAP (:mod:`.sleap`) or DeepLabCut (:mod:`.dlc`)
predictions) or a DeepFly3D folder (:mod:`.deepfly3d`); :mod:`.session_bag`
writes it as a rosbag2 bag the pipeline reads (``muppet3d import``).

Out: :mod:`.poses` reads fused 3D poses (a recorded bag or ``tracks3d.csv``);
:mod:`.poses_csv` and :mod:`.poses_nwb` write them as a CSV table and as NWB
with ndx-pose (``muppet3d export``).
"""
