"""The rig's camera frames as tf: ``world -> <cam>_optical_frame`` static transforms."""

from __future__ import annotations

from builtin_interfaces.msg import Time
from geometry_msgs.msg import TransformStamped
from scipy.spatial.transform import Rotation
from tf2_msgs.msg import TFMessage

from ..core.camera import Rig


def rig_transforms(rig: Rig, stamp: Time) -> TFMessage:
    """One message with every camera's optical frame in the rig's world frame.

    A calibration gives world-to-camera ``x_cam = R x_world + t``; tf wants the
    child frame's pose in its parent: rotation ``R^T`` and translation the camera
    centre ``-R^T t``. All cameras go in one message, as tf2's static
    broadcaster sends them, because a latched topic keeps only its last message.
    """
    msg = TFMessage()
    for cam in rig:
        tf = TransformStamped()
        tf.header.stamp = stamp
        tf.header.frame_id = rig.world_frame
        tf.child_frame_id = cam.frame_id
        x, y, z = (float(v) for v in cam.center)
        tf.transform.translation.x, tf.transform.translation.y, tf.transform.translation.z = x, y, z
        qx, qy, qz, qw = (float(v) for v in Rotation.from_matrix(cam.R.T).as_quat())
        rotation = tf.transform.rotation
        rotation.x, rotation.y, rotation.z, rotation.w = qx, qy, qz, qw
        msg.transforms.append(tf)
    return msg
