"""The world frame's up axis and floor: given, declared by the calibration, or estimated.

Nothing here assumes that z is up or that the floor lies at 0. A rig's
:class:`WorldFrame` comes, in order, from the fusion's parameters
(:class:`WorldConfig`), from its calibration (a file that declares ``up`` and
``floor_m``, or 3D-POP's Vicon world), or from where the animals walk
(:class:`FloorEstimator`): the lowest keypoint of every animal, over many frame
sets, spans the floor, whose normal is the up axis (pointing to the side of the
cameras) and whose low percentile is the floor height. Until one of these is
known, the height gates that need it are off, and :meth:`WorldFrame.describe`
says so.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class WorldFrame:
    """Up axis (unit vector, world coordinates) and floor height along it (m).

    Either may be None: not known. ``source`` says where they came from.
    """

    up: np.ndarray | None = None
    floor_m: float | None = None
    source: str = "unknown"

    def __post_init__(self) -> None:
        if self.up is not None:
            up = np.asarray(self.up, dtype=np.float64).reshape(3)
            norm = float(np.linalg.norm(up))
            if not np.isfinite(norm) or norm < 1e-9:
                raise ValueError(f"world up axis {self.up!r} is not a direction; give 3 numbers")
            object.__setattr__(self, "up", up / norm)

    @property
    def known(self) -> bool:
        """Whether heights above the floor can be measured."""
        return self.up is not None and self.floor_m is not None

    def heights(self, points: np.ndarray) -> np.ndarray:
        """Height of ``(..., 3)`` points above the floor (m); raises where not :attr:`known`."""
        if not self.known:
            raise ValueError("the world's up axis or floor is unknown")
        return np.asarray(points) @ self.up - self.floor_m

    def describe(self) -> str:
        """One line for logs and reports."""
        up = "unknown" if self.up is None else "[" + ", ".join(f"{v:.3f}" for v in self.up) + "]"
        floor = "unknown" if self.floor_m is None else f"{self.floor_m:.4f} m"
        return f"up {up}, floor {floor} ({self.source})"


@dataclass
class WorldConfig:
    """Parameters of the world frame (``algorithm.world.*``).

    Attributes:
        up: the up axis in world coordinates (3 numbers); empty: from the
            calibration, else estimated.
        floor_m: the floor's height along ``up`` (m); NaN: from the
            calibration, else estimated.
        estimate: estimate what neither gives from where the animals walk.
        estimate_samples: animal poses (one per animal and frame set) the
            estimate waits for.
        max_flatness: the floor is accepted only where the positions' spread
            across it is at most this fraction of their spread along it.
    """

    up: list[float] = field(default_factory=list)
    floor_m: float = math.nan
    estimate: bool = True
    estimate_samples: int = 60
    max_flatness: float = 0.25

    def __post_init__(self) -> None:
        self.up = [float(v) for v in self.up]
        if self.up and len(self.up) != 3:
            raise ValueError(f"WorldConfig.up must be empty or 3 numbers, got {self.up}")
        if self.estimate_samples < 10:
            raise ValueError("WorldConfig.estimate_samples must be >= 10")
        if not 0 < self.max_flatness < 1:
            raise ValueError("WorldConfig.max_flatness must lie in (0, 1)")


def resolve_world(config: WorldConfig, declared: WorldFrame) -> WorldFrame:
    """The parameters where given, else what the calibration declared."""
    given_up, given_floor = bool(config.up), not math.isnan(config.floor_m)
    up = np.array(config.up) if given_up else declared.up
    floor = float(config.floor_m) if given_floor else declared.floor_m
    if given_up and given_floor:
        source = "parameters"
    elif given_up or given_floor:
        source = f"parameters and {declared.source}"
    else:
        source = declared.source
    return WorldFrame(up, floor, source)


class FloorEstimator:
    """Up axis and floor from the lowest keypoints of the animals (see the module docstring).

    Memory is bounded: the most recent ``4 * estimate_samples`` poses.
    """

    _PERCENTILE = 5.0

    def __init__(self, config: WorldConfig, camera_centres: np.ndarray, body_length_m: float):
        self.config = config
        self._centres = np.asarray(camera_centres, dtype=np.float64).reshape(-1, 3)
        self._body = body_length_m
        self._poses: deque[np.ndarray] = deque(maxlen=4 * config.estimate_samples)

    def add(self, poses: np.ndarray) -> None:
        """Remember ``(N, K, 3)`` poses (NaN where missing) of animals seen in one frame set."""
        for pose in np.asarray(poses, dtype=np.float64):
            if np.isfinite(pose).all(axis=-1).sum() >= 2:
                self._poses.append(pose)

    def estimate(self, up: np.ndarray | None) -> WorldFrame | None:
        """The floor (and, where ``up`` is None, the up axis) once enough is seen, else None."""
        if len(self._poses) < self.config.estimate_samples:
            return None
        poses = np.array(self._poses)
        how = "floor estimated"
        if up is None:
            # The animals' centres span a plane parallel to the floor, if they
            # walked over an area rather than along a line or on the spot.
            centres = np.nanmean(poses, axis=1)
            centred = centres - centres.mean(axis=0)
            evals, evecs = np.linalg.eigh(centred.T @ centred / len(centres))
            spread = np.sqrt(np.maximum(evals, 0.0))
            if spread[1] < 0.5 * self._body or spread[0] > self.config.max_flatness * spread[1]:
                return None
            up = evecs[:, 0]
            if float((self._centres.mean(axis=0) - centres.mean(axis=0)) @ up) < 0:
                up = -up
            how = "up axis and floor estimated"
        lowest = np.nanmin(poses @ up, axis=1)
        floor = float(np.percentile(lowest, self._PERCENTILE))
        return WorldFrame(up, floor, f"{how} from {len(poses)} animal poses")
