"""One identity's pose filter: a :class:`~muppet3d_ros.core.smoothing.PoseFilterBank` of one.

The fusion runs every identity in one bank; this single-identity view is the
per-identity baseline that ``muppet3d bench smoothing`` times against filterpy,
and the reference the bank's row-by-row tests compare with.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.keypoints import NUM_KEYPOINTS
from ..core.smoothing import FilterState, PoseFilterBank, SmoothingConfig


@dataclass
class FilterOutput:
    """Result of one :meth:`PoseFilter.step`.

    Attributes:
        keypoints: ``(K, 3)`` filtered positions (m), NaN where unknown or lost.
        velocity: ``(K, 3)`` filtered velocities (m/s), NaN like ``keypoints``.
        position_std: ``(K,)`` std of each position along one axis (m), NaN likewise.
        updated: ``(K,)`` measurement accepted (or started the keypoint) this step.
        gated: ``(K,)`` measurement rejected by the gate this step.
        state: the identity's :class:`FilterState` after this step.
    """

    keypoints: np.ndarray
    velocity: np.ndarray
    position_std: np.ndarray
    updated: np.ndarray
    gated: np.ndarray
    state: FilterState


class PoseFilter:
    """Kalman filter of one identity's K keypoints (see the module docstring): a bank of one."""

    def __init__(self, config: SmoothingConfig | None = None, num_keypoints: int = NUM_KEYPOINTS):
        self.config = config or SmoothingConfig()
        self.num_keypoints = num_keypoints
        self._bank = PoseFilterBank(self.config, num_keypoints)
        self._bank.add([0])
        self.last: FilterOutput | None = None

    def reset(self) -> None:
        """Forget everything (state EMPTY)."""
        self._bank.reset()
        self.last = None

    @property
    def state(self) -> FilterState:
        """The filter's :class:`FilterState`."""
        return FilterState(int(self._bank.state[0]))

    @property
    def stamp_ns(self) -> int | None:
        """Stamp the filter was last advanced to; ``None`` when EMPTY since a reset."""
        return int(self._bank.stamp_ns[0]) if self._bank.has_stamp[0] else None

    @property
    def x(self) -> np.ndarray:
        """``(K, 3)`` positions (m), NaN where unknown."""
        return self._bank.x[0]

    @property
    def v(self) -> np.ndarray:
        """``(K, 3)`` velocities (m/s), NaN where unknown."""
        return self._bank.v[0]

    def predict(self, stamp_ns: int) -> np.ndarray:
        """Advance the filter to ``stamp_ns`` without a measurement (filterpy's ``predict``).

        Returns the ``(K, 3)`` predicted keypoints, NaN where unknown. Calling it
        again, or :meth:`update`, at the same stamp does not predict twice, so
        ``predict(t)`` (to reproject the expected pose) then ``update(z, t)`` is
        the intended use. A stamp earlier than the filter's means the source
        restarted: the filter resets. Keypoints unmeasured for longer than
        ``max_coast_s`` are forgotten (NaN); the state becomes COASTING, or LOST
        when no keypoint is left.
        """
        if self.stamp_ns is not None and int(stamp_ns) < self.stamp_ns:
            self.last = None  # the source restarted: the bank resets the filter
        return self._bank.predict(stamp_ns)[0]

    def update(
        self, measurement: np.ndarray, stamp_ns: int, confidence: np.ndarray | None = None
    ) -> np.ndarray:
        """Predict to ``stamp_ns`` and fuse ``measurement``; the ``(K, 3)`` filtered keypoints.

        Same as :meth:`step` but returns the keypoints only (the rest stays in
        :attr:`last`).
        """
        return self.step(stamp_ns, measurement, confidence).keypoints

    def step(
        self,
        stamp_ns: int,
        measurement: np.ndarray | None = None,
        confidence: np.ndarray | None = None,
    ) -> FilterOutput:
        """Advance to ``stamp_ns`` (see :meth:`predict`) and fuse a measurement.

        Args:
            stamp_ns: time of the measurement (frame-set stamp); dt comes from the
                previous stamp, so irregular frame intervals are handled.
            measurement: ``(K, 3)`` triangulated keypoints in metres, NaN rows
                where missing; ``None`` to predict only (coasting).
            confidence: ``(K,)`` triangulation confidence in [0, 1] scaling the
                measurement std by ``1 / max(confidence, min_confidence)``; ``None``
                for confidence 1.
        """
        k = self.num_keypoints
        z = None if measurement is None else np.asarray(measurement, np.float64).reshape(1, k, 3)
        c = None if confidence is None else np.asarray(confidence, np.float64).reshape(1, k)
        bank = self._bank
        keypoints = bank.step(stamp_ns, z, c)[0]
        self.last = FilterOutput(
            keypoints=keypoints,
            velocity=bank.v[0].copy(),
            position_std=np.sqrt(bank.P00[0]),
            updated=bank.updated[0],
            gated=bank.gated[0],
            state=self.state,
        )
        return self.last
