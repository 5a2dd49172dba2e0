"""Online multi-camera 3D pose and identity tracking of animal groups (3D-MuPPET) for ROS 2."""

__version__ = "0.1.0"
