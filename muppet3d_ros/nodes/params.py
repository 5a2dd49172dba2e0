"""Parameters several nodes declare alike: described read-only tables, cameras, skeleton."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node

from ..core.keypoints import Skeleton, SkeletonError, load_skeleton, shipped_skeletons
from .lifecycle import StartupError


def declare_fixed(node: Node, table: Sequence[tuple[str, Any, str]]) -> dict[str, Any]:
    """Declare ``(name, default, description)`` parameters, read-only; their values by name.

    A default of ``Parameter.Type.STRING_ARRAY`` declares a string list without one.
    """
    return {
        name: node.declare_parameter(
            name, default, ParameterDescriptor(description=text, read_only=True)
        ).value
        for name, default, text in table
    }


def served_cameras(node: Node) -> list[str]:
    """The read-only ``cameras`` parameter: camera namespaces a node serves.

    ``['']`` (the default) is the node's own namespace.
    """
    descriptor = ParameterDescriptor(
        read_only=True, description="camera namespaces to serve; [''] = this node's own"
    )
    cameras = node.declare_parameter("cameras", [""], descriptor).value
    return [c.strip("/") for c in cameras if c.strip("/")] or [""]


def skeleton_param(node: Node) -> Skeleton:
    """The read-only ``skeleton`` parameter: a shipped skeleton's name or a skeleton YAML path.

    Every keypoint array the node handles is in this skeleton's order; the
    default is the 3D-POP pigeon.
    """
    descriptor = ParameterDescriptor(
        read_only=True,
        description=f"keypoint layout: one of {shipped_skeletons()} or a skeleton YAML file",
    )
    value = node.declare_parameter("skeleton", "pigeon", descriptor).value
    try:
        skeleton = load_skeleton(value)
    except SkeletonError as exc:
        raise StartupError(
            f"parameter skeleton of node {node.get_fully_qualified_name()}: {exc}"
        ) from exc
    node.get_logger().info(
        f"skeleton {skeleton.name!r} ({skeleton.num_keypoints} keypoints, from {value!r})"
    )
    return skeleton
