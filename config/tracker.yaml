# Per-camera SORT tracker (tracker_node), one per camera namespace.
# 3D-MuPPET's settings: SORT with max_age=10 and SORT's defaults otherwise.
/**:
  ros__parameters:
    # Keypoint layout: a shipped skeleton (pigeon, mouse, fly, human; muppet3d_ros/skeletons/)
    # or the path of a skeleton YAML. Detections are reordered to it by the names they
    # carry; messages of other names are rejected (rejected/keypoint_names). Nodes started
    # by the launch file, graph_node or the demo take config/graph.yaml's skeleton instead.
    skeleton: pigeon
    # Frames a track survives without a matching detection (run-time changeable).
    max_age: 10
    # Consecutive matches after a track's birth before it is confirmed (run-time changeable).
    min_hits: 3
    # Smallest IoU between a detection and a track's prediction that may match (run-time changeable).
    iou_threshold: 0.3
    # Publish detections of tentative tracks too, with track_confirmed false (run-time changeable).
    emit_tentative: false
    # QoS of the detections subscription and tracks publisher: reliable | best_effort | sensor_data.
    # Must be compatible with the publisher, or messages are silently dropped.
    input_reliability: reliable
    output_reliability: reliable
    # Queue depth of both topics (start-up only). Detections overwritten in a full
    # queue are counted as not_received/detections in the diagnostics.
    queue_depth: 10
