# The node graph that launch/muppet3d.launch.py and `muppet3d demo` start.
# Each camera gets its own namespace /<name> with a pose node and a tracker
# node; one fusion node subscribes /<name>/tracks of every camera.
cameras: [cam0, cam1, cam2, cam3]
# One pose node batching all cameras (true) or one pose node per camera (false).
batch_pose: true
# Keypoint layout of every node the launch file, graph_node and the demo start: a
# shipped skeleton (pigeon, mouse, fly, human) or the path of a skeleton YAML.
skeleton: pigeon
# Rig calibration (our YAML or an Anipose calibration.toml); empty: the fusion
# node takes it from the latched /muppet3d/calibration topic (bags carry it).
calibration: ""
# Run the pose, tracker and fusion nodes in one graph_node process (true) or
# one process per node (false). One process hands detections and tracks over
# in memory; separate processes run the model and the trackers and fusion in
# parallel, with no interpreter lock between them. On the 2-core machine of the
# README, separate processes sustain 15 frame sets/s from images (>= 98 %
# fused) against 10 for graph_node (`muppet3d bench live`), so they are the
# default here; measure on your machine before choosing.
one_process: false
