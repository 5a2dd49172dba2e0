"""ROS-free core of the pipeline: numpy in, numpy out, deterministic."""
