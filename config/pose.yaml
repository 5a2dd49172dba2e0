# Pose node (pose_node): camera images -> detections (boxes, scores, keypoints).
/**:
  ros__parameters:
    # Keypoint layout: a shipped skeleton (pigeon, mouse, fly, human; muppet3d_ros/skeletons/)
    # or the path of a skeleton YAML. The model must detect these keypoints (checked at
    # start-up); detections carry them in the skeleton's order. Nodes started by the
    # launch file, graph_node or the demo take config/graph.yaml's skeleton instead.
    skeleton: pigeon
    # 'fast' (our compact network, CPU-friendly), 'keypoint_rcnn' (the paper's model) or
    # 'onnx' (a lab's own export: weights = its model card, see muppet3d_ros/models/model_card.py).
    model: fast
    # What runs the fast model: torch, or onnxruntime (`muppet3d bench pose` measures both).
    backend: torch
    # Checkpoint path; empty = the fast model's shipped weights. keypoint_rcnn needs a path
    # (an upstream 3D-MuPPET checkpoint).
    weights: ""
    # auto (CUDA when present, else CPU) | cpu | cuda
    device: auto
    # Detections below this score are not published.
    score_threshold: 0.3
    # At most this many animals per image.
    max_animals: 10
    # Also run the model on each image's mirror and average the two (left and right
    # keypoints swapped back): twice the model's work for more accurate keypoints.
    flip_test: false
    # Subscribe image_raw/compressed (CompressedImage) if true, else image_raw (Image).
    compressed: true
    # Cameras served by this node, batched through one forward pass: [""] = the node's own
    # namespace; else e.g. [cam0, cam1, cam2, cam3] (topics /<cam>/image_raw...).
    cameras: [""]
    # How long a batch waits for the other cameras' frames once one has arrived (seconds).
    batch_wait_s: 0.02
    # CPU threads for inference (0 = torch's default, one per core; with onnxruntime, its
    # session's intra-op threads). One thread is fastest on a machine shared with other
    # nodes: extra threads spin while the cores are busy.
    threads: 1
    # Where shed captures are announced. Absolute, so that a pose node under /<cam> reaches
    # the fusion node's /muppet3d/frames_shed.
    shed_topic: /muppet3d/frames_shed
    # QoS: images with sensor-data QoS, detections reliable. The image queue is 4 deep (fixed
    # in pose_node.py), not 1: with 1, DDS overwrites a frame the executor has not reached yet
    # and the loss is silent; 4 hands every frame to the node, whose capture queue then sheds
    # whole captures, counted (shed/frame_sets) and announced on /muppet3d/frames_shed.
    input_reliability: sensor_data
    output_reliability: reliable
