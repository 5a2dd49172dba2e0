# The node graph that launch/muppet3d.launch.py and `muppet3d demo` start.
# Each camera gets its own namespace /<name> with a pose node and a tracker
# node; one fusion node subscribes /<name>/tracks of every camera.
cameras: [cam0, cam1, cam2, cam3]
# One pose node batching all cameras (true) or one pose node per camera (false).
batch_pose: true
# Rig calibration (our YAML or an Anipose calibration.toml); empty: the fusion
# node takes it from the latched /muppet3d/calibration topic (bags carry it).
calibration: ""
# Run the pose, tracker and fusion nodes in one graph_node process (true) or
# one process per node (false). One process hands detections and tracks over
# in memory and saves an interpreter per node; on the 2-core machine measured
# in the README it fuses more frame sets per second (`muppet3d bench live`).
one_process: true
