"""Messages of the fusion node: 3D poses, the identity table and RViz/Foxglove markers.

The inputs are the fusion core's numpy outputs (``FusionOutput`` of
``core/fusion.py``: ``ids``, ``keypoints`` (M, K, 3) metres with NaN where
missing, ``confidence``, ``num_views``, ``reproj_error``, ``state``; and the
identity table ``{id: {"tracks": {camera: track}, "costs": {camera: px},
"confidence": c}}``). Missing values stay NaN in the messages, never zeros.
"""

from __future__ import annotations

import colorsys
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from builtin_interfaces.msg import Duration
from geometry_msgs.msg import Point, Pose, Quaternion, Vector3
from std_msgs.msg import ColorRGBA, Header
from visualization_msgs.msg import Marker, MarkerArray

from muppet3d_ros.msg import (
    AnimalPose3D,
    AnimalPose3DArray,
    IdentityBinding,
    IdentityEvent,
    IdentityTable,
    PredictedPose3DArray,
)

from ..core.keypoints import PIGEON, Skeleton
from ..core.predict import Prediction, predict_to
from ..messages import AnimalPoses, PoseTypes, animal_pose_msgs
from .topics import ns_to_stamp

TRACK_UNBOUND = -1
# Marker sizes for a pigeon (m); other animals' scale with their body length.
SPHERE_M = 0.02
LINE_M = 0.006
LABEL_M = 0.05


def make_header(stamp_ns: int, frame_id: str) -> Header:
    """A header with the frame-set stamp and the world frame."""
    return Header(stamp=ns_to_stamp(stamp_ns), frame_id=frame_id)


_POSE_TYPES = PoseTypes(AnimalPose3D, Point, Vector3, Pose, Quaternion)


def _animal_poses(output: Any, at: Prediction | None) -> AnimalPoses:
    """The output's animals; velocities, stds and ages from its filters, or from ``at``."""
    m = len(np.asarray(output.ids))
    keypoints = np.asarray(output.keypoints, dtype=np.float64)
    motion = getattr(output, "motion", None)  # outputs of other sources carry no filters
    if at is None and motion is not None:
        at = predict_to(motion, output.stamp_ns)
    if at is None:  # an output that carries no filters: no motion to report
        velocity = np.full_like(keypoints, np.nan)
        std = np.full(keypoints.shape[:2], np.nan)
        age = np.full(m, np.nan)
    else:
        velocity, std, age = at.velocity, at.position_std, at.age_s
        if at.stamp_ns != output.stamp_ns:
            keypoints = at.keypoints
    return AnimalPoses(
        ids=np.asarray(output.ids),
        state=np.asarray(output.state),
        keypoints=keypoints,
        confidence=output.confidence,
        num_views=output.num_views,
        reproj_error=output.reproj_error,
        velocity=velocity,
        position_std=std,
        age_s=age,
    )


def _up(output: Any) -> np.ndarray | None:
    world = getattr(output, "world", None)
    return None if world is None else world.up


def poses_to_msg(
    output: Any,
    frame_id: str,
    cameras: Sequence[str],
    skeleton: Skeleton = PIGEON,
) -> AnimalPose3DArray:
    """The fused animals of one frame set as an ``AnimalPose3DArray``.

    Args:
        output: a ``FusionOutput`` (``stamp_ns``, ``ids``, ``keypoints``,
            ``confidence``, ``num_views``, ``reproj_error``, ``state``; ``motion``
            gives the velocities and stds, ``world`` the up axis of the head pose).
        frame_id: the world frame.
        cameras: cameras whose views were in the frame set.
        skeleton: the fusion's skeleton: keypoint order and head.
    """
    msg = AnimalPose3DArray()
    msg.header = make_header(output.stamp_ns, frame_id)
    msg.keypoint_names = list(skeleton.keypoints)
    msg.cameras = list(cameras)
    msg.animals = animal_pose_msgs(_animal_poses(output, None), _POSE_TYPES, skeleton, _up(output))
    return msg


def predicted_to_msg(
    output: Any,
    at: Prediction,
    horizon_s: float,
    frame_id: str,
    skeleton: Skeleton = PIGEON,
) -> PredictedPose3DArray:
    """The animals of ``output`` (a ``FusionOutput``) as ``at`` predicts them, rows as its ids."""
    msg = PredictedPose3DArray()
    msg.header = make_header(at.stamp_ns, frame_id)
    msg.horizon_s = float(horizon_s)
    msg.source_stamp = ns_to_stamp(output.stamp_ns)
    msg.keypoint_names = list(skeleton.keypoints)
    msg.animals = animal_pose_msgs(_animal_poses(output, at), _POSE_TYPES, skeleton, _up(output))
    return msg


def identity_table_to_msg(
    table: Mapping[int, Mapping[str, Any]],
    stamp_ns: int,
    frame_id: str,
    camera_names: Sequence[str],
    events: Sequence[str] = (),
) -> IdentityTable:
    """The identity table as an ``IdentityTable``.

    Unbound cameras: track -1, cost 0 with ``cost_valid`` false. Each event's
    kind and identities go beside its text where it is an
    :class:`~muppet3d_ros.core.identity_events.IdentityEvent` (OTHER, none, for plain text).
    """
    msg = IdentityTable()
    msg.header = make_header(stamp_ns, frame_id)
    msg.camera_names = list(camera_names)
    msg.events = [str(e) for e in events]
    msg.event_codes = [
        IdentityEvent(
            code=int(getattr(e, "kind", IdentityEvent.OTHER)),
            ids=[int(i) for i in getattr(e, "ids", ())],
        )
        for e in events
    ]
    for ident, entry in sorted(table.items()):
        tracks = entry.get("tracks", {})
        costs = entry.get("costs", {})
        cost = np.array(
            [float(costs.get(c, np.nan)) if c in tracks else np.nan for c in camera_names]
        )
        known = np.isfinite(cost)
        msg.identities.append(
            IdentityBinding(
                global_id=int(ident),
                track_ids=[int(tracks.get(c, TRACK_UNBOUND)) for c in camera_names],
                costs=np.where(known, cost, 0.0).astype(np.float32),
                cost_valid=known.tolist(),
                confidence=float(np.nan_to_num(np.clip(entry.get("confidence", 0.0), 0.0, 1.0))),
            )
        )
    return msg


def identity_color(ident: int, alpha: float = 1.0) -> ColorRGBA:
    """A distinct, stable colour per identity (golden-ratio hue steps)."""
    hue = (int(ident) * 0.618033988749895) % 1.0
    r, g, b = colorsys.hsv_to_rgb(hue, 0.85, 0.95)
    return ColorRGBA(r=r, g=g, b=b, a=float(alpha))


def markers_to_msg(
    output: Any,
    frame_id: str,
    lifetime_s: float = 0.5,
    skeleton: Skeleton = PIGEON,
    coasting_state: int = AnimalPose3D.STATE_COASTING,
) -> MarkerArray:
    """Keypoint spheres, lines along the skeleton's edges and an id label per animal.

    The array starts with a DELETEALL, so animals that are gone vanish at once;
    each marker also has a ``lifetime`` so a display that stops receiving clears
    itself. Coasting animals are drawn translucent. Sizes follow the animal's
    (:attr:`Skeleton.scale`): a pigeon's spheres are 2 cm, a fly's a quarter millimetre.
    Labels float above the animal along the output's world up axis, z where unknown.
    """
    header = make_header(output.stamp_ns, frame_id)
    life = Duration(sec=int(lifetime_s), nanosec=int((lifetime_s % 1.0) * 1e9))
    markers = [Marker(header=header, action=Marker.DELETEALL)]
    edges = np.asarray(skeleton.edges, dtype=np.intp).reshape(-1, 2)
    sphere_m, line_m, label_m = (v * skeleton.scale for v in (SPHERE_M, LINE_M, LABEL_M))
    world = getattr(output, "world", None)
    up = world.up if world is not None and world.up is not None else np.array([0.0, 0.0, 1.0])
    for ident, state, kp in zip(
        np.asarray(output.ids).tolist(),
        np.asarray(output.state).tolist(),
        np.asarray(output.keypoints, dtype=np.float64),
        strict=True,
    ):
        finite = np.isfinite(kp).all(axis=1)
        if not finite.any():
            continue
        color = identity_color(ident, 0.4 if state == coasting_state else 1.0)
        common = {"header": header, "id": int(ident), "action": Marker.ADD, "lifetime": life}
        spheres = Marker(ns="keypoints", type=Marker.SPHERE_LIST, color=color, **common)
        spheres.scale.x = spheres.scale.y = spheres.scale.z = sphere_m
        spheres.pose.orientation.w = 1.0
        spheres.points = [Point(x=p[0], y=p[1], z=p[2]) for p in kp[finite].tolist()]
        markers.append(spheres)
        drawn = edges[finite[edges].all(axis=1)]
        if len(drawn):
            lines = Marker(ns="skeleton", type=Marker.LINE_LIST, color=color, **common)
            lines.scale.x = line_m
            lines.pose.orientation.w = 1.0
            lines.points = [Point(x=p[0], y=p[1], z=p[2]) for p in kp[drawn.ravel()].tolist()]
            markers.append(lines)
        label = Marker(ns="label", type=Marker.TEXT_VIEW_FACING, color=color, **common)
        seen = kp[finite]
        centre = seen.mean(axis=0)
        # Above the animal along the world's up axis where known (z otherwise).
        rise = float((seen @ up).max() - centre @ up) + label_m
        label.pose.position.x, label.pose.position.y, label.pose.position.z = (
            centre + rise * up
        ).tolist()
        label.pose.orientation.w = 1.0
        label.scale.z = label_m
        label.text = str(ident)
        markers.append(label)
    return MarkerArray(markers=markers)
