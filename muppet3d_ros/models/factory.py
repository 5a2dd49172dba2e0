"""Pose estimators by name: the backends behind :class:`~muppet3d_ros.models.base.PoseEstimator`.

The backends import :mod:`~muppet3d_ros.models.base`; this module imports them,
so that the interface never depends on its implementations.
"""

from __future__ import annotations

from pathlib import Path

from .base import PoseEstimator, WeightsError

KINDS = ("fast", "keypoint_rcnn")


def default_weights(kind: str) -> Path | None:
    """The weights shipped with the package for ``kind`` (None where none ship)."""
    if kind == "fast":
        return Path(__file__).with_name("weights") / "fast_pose.pt"
    return None


def load_estimator(kind: str, weights: str | Path | None = None, **params: object) -> PoseEstimator:
    """Build the estimator ``kind`` (``'fast'`` or ``'keypoint_rcnn'``) from ``weights``.

    ``params`` go to the estimator (``device``, ``score_threshold``,
    ``max_animals``, ``skeleton``, and model-specific settings). Raises
    :class:`WeightsError` naming the file when the weights are missing or do not
    fit, or when their keypoints are not the given skeleton's.
    """
    if weights is None or str(weights) == "":
        weights = default_weights(kind)
        if weights is None:
            raise WeightsError(
                f"model {kind!r} ships no weights; pass a checkpoint path (parameter 'weights')"
            )
    # Each backend is imported only when asked for: keypoint_rcnn pulls in torchvision.
    if kind == "fast":
        from .fast_pose import FastPoseEstimator

        return FastPoseEstimator(weights, **params)  # type: ignore[arg-type]
    if kind == "keypoint_rcnn":
        from .keypoint_rcnn import KeypointRCNNEstimator

        return KeypointRCNNEstimator(weights, **params)  # type: ignore[arg-type]
    raise ValueError(f"unknown pose model {kind!r}; choose one of {list(KINDS)}")
