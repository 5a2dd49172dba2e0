"""Pose estimators by name: the backends behind :class:`~muppet3d_ros.models.base.PoseEstimator`.

The backends import :mod:`~muppet3d_ros.models.base`; this module imports them,
so that the interface never depends on its implementations.
"""

from __future__ import annotations

from pathlib import Path

from .base import PoseEstimator, WeightsError

KINDS = ("fast", "keypoint_rcnn", "onnx")
#: What runs the network: PyTorch eager mode, or ONNX Runtime (the fast model, exported at
#: start-up from its checkpoint or read from an export's card; kind ``onnx`` always).
BACKENDS = ("torch", "onnxruntime")


def default_weights(kind: str) -> Path | None:
    """The weights shipped with the package for ``kind`` (None where none ship)."""
    if kind == "fast":
        return Path(__file__).with_name("weights") / "fast_pose.pt"
    return None


def load_estimator(
    kind: str,
    weights: str | Path | None = None,
    backend: str = "torch",
    threads: int | None = None,
    **params: object,
) -> PoseEstimator:
    """Build the estimator ``kind`` (one of :data:`KINDS`) from ``weights``, run by ``backend``.

    ``onnx`` is a lab's own export: ``weights`` is its model card, or the ``.onnx``
    with the card beside it (:mod:`.model_card`); the card's layout picks the
    decoder. ``threads`` is an ONNX Runtime session's intra-op pool (default 2;
    PyTorch's is process-wide, ``torch.set_num_threads``). ``params`` go to the
    estimator (``device``, ``score_threshold``, ``max_animals``, ``skeleton``,
    and model-specific settings). Raises :class:`WeightsError` naming the file
    when the weights are missing or do not fit, or when their keypoints are not
    the given skeleton's.
    """
    if backend not in BACKENDS:
        raise ValueError(f"unknown backend {backend!r}; choose one of {list(BACKENDS)}")
    if kind == "onnx":
        backend = "onnxruntime"
    if backend == "onnxruntime":
        params["threads"] = 2 if threads is None else int(threads)
    if weights is None or str(weights) == "":
        weights = default_weights(kind)
        if weights is None:
            raise WeightsError(
                f"model {kind!r} ships no weights; pass a checkpoint path (parameter 'weights')"
            )
    # Each backend is imported only when asked for: keypoint_rcnn pulls in torchvision.
    if kind == "fast" and backend == "onnxruntime":
        from .onnx_backend import OnnxFastPoseEstimator

        return OnnxFastPoseEstimator(weights, **params)  # type: ignore[arg-type]
    if kind == "fast":
        from .fast_pose import FastPoseEstimator

        return FastPoseEstimator(weights, **params)  # type: ignore[arg-type]
    if kind == "keypoint_rcnn":
        if backend != "torch":
            raise ValueError("model 'keypoint_rcnn' runs in PyTorch only; use backend 'torch'")
        from .keypoint_rcnn import KeypointRCNNEstimator

        return KeypointRCNNEstimator(weights, **params)  # type: ignore[arg-type]
    if kind == "onnx":
        return _load_card_estimator(weights, params)
    raise ValueError(f"unknown pose model {kind!r}; choose one of {list(KINDS)}")


def _load_card_estimator(weights: str | Path, params: dict) -> PoseEstimator:
    from .model_card import load_card

    layout = load_card(weights).layout
    if layout == "fast_pose":
        from .onnx_backend import OnnxFastPoseEstimator

        return OnnxFastPoseEstimator(weights, **params)
    if layout == "yolo_pose":
        from .yolo_layout import YoloPoseEstimator

        return YoloPoseEstimator(weights, **params)
    from .top_down import TopDownEstimator

    return TopDownEstimator(weights, **params)
