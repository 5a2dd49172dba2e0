"""A small tf buffer: rigid transforms between named frames, composed along their tree.

What ``/tf`` and ``/tf_static`` carry (``parent -> child``: the child frame's
pose in its parent) is kept here, the newest transform of each child, so a
node can map points from one frame into another without tf2 (not in every
installation). Transforms are not interpolated in time: a display frame is
fixed or moves slowly next to the stimulus rate; the newest is used.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation


@dataclass(frozen=True)
class RigidTransform:
    """``x_parent = R x_child + t`` (rotation as a scipy ``Rotation``)."""

    rotation: Rotation
    translation: np.ndarray  # (3,)

    @staticmethod
    def identity() -> RigidTransform:
        return RigidTransform(Rotation.identity(), np.zeros(3))

    def __matmul__(self, other: RigidTransform) -> RigidTransform:
        """``self`` after ``other``: maps ``other``'s child frame into ``self``'s parent."""
        moved = self.rotation.apply(other.translation) + self.translation
        return RigidTransform(self.rotation * other.rotation, moved)

    def inverse(self) -> RigidTransform:
        inv = self.rotation.inv()
        return RigidTransform(inv, -inv.apply(self.translation))

    def apply(self, points: np.ndarray) -> np.ndarray:
        return self.rotation.apply(points) + self.translation


class TransformBuffer:
    """The newest ``parent -> child`` transform of every child frame, looked up by pair."""

    def __init__(self) -> None:
        self._parents: dict[str, tuple[str, RigidTransform]] = {}

    def set(
        self, parent: str, child: str, translation: np.ndarray, quaternion_xyzw: np.ndarray
    ) -> None:
        """Child frame ``child``'s pose in ``parent`` (a quaternion x, y, z, w)."""
        if not parent or not child or parent == child:
            raise ValueError(f"a transform needs two distinct frames, got {parent!r} -> {child!r}")
        q = np.asarray(quaternion_xyzw, dtype=np.float64)
        if not np.isfinite(q).all() or np.linalg.norm(q) < 1e-9:
            raise ValueError(f"transform {parent} -> {child}: quaternion {q.tolist()} is not one")
        self._parents[child] = (
            parent,
            RigidTransform(Rotation.from_quat(q), np.asarray(translation, dtype=np.float64)),
        )

    def _to_root(self, frame: str) -> tuple[str, RigidTransform]:
        """The root of ``frame``'s tree and the transform from ``frame`` into it."""
        total, seen = RigidTransform.identity(), {frame}
        while frame in self._parents:
            parent, tf = self._parents[frame]
            if parent in seen:
                raise ValueError(f"the transforms loop through frame {parent!r}")
            total, frame = tf @ total, parent
            seen.add(frame)
        return frame, total

    def lookup(self, target: str, source: str) -> RigidTransform | None:
        """The transform mapping points in ``source`` into ``target``; None if not connected."""
        if target == source:
            return RigidTransform.identity()
        root_s, s_to_root = self._to_root(source)
        root_t, t_to_root = self._to_root(target)
        if root_s != root_t:
            return None
        return t_to_root.inverse() @ s_to_root
