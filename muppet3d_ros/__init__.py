"""Online multi-camera 3D pose and identity tracking of animal groups (3D-MuPPET) for ROS 2."""

from pkgutil import extend_path

# The generated interfaces (muppet3d_ros.msg) may live in another directory
# named muppet3d_ros on sys.path (the venv's site-packages when this is the
# source tree); extend_path adds every such directory to this package.
__path__ = extend_path(__path__, __name__)

__version__ = "0.1.0"
