"""ONNX Runtime sessions, and the fast model run by one.

ONNX Runtime runs the same network as PyTorch eager mode in about a third of the
time on CPU (``muppet3d bench pose``): it fuses each convolution with its
activation and plans memory once for the graph. The decoding stays the fast
model's own (:func:`~muppet3d_ros.models.fast_pose.decode`), so the two
backends differ only by float rounding in the network.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from ..core.keypoints import Skeleton
from .base import PoseEstimator, WeightsError, as_skeleton, resolve_device
from .fast_pose import PIXEL_MEAN, PIXEL_STD, FastPoseEstimator, load_fast_pose
from .fast_pose_net import for_inference, split_head
from .model_card import Stage, load_card

DEFAULT_THREADS = 2


def make_session(model: Path | bytes, threads: int = DEFAULT_THREADS, device: str = "auto"):
    """An ``onnxruntime.InferenceSession`` for ``model`` (a file or serialised bytes).

    ``threads`` is the intra-op pool (0: one per core, ONNX Runtime's default);
    operators run one after another, as a batch of camera images is one graph
    run. ``device`` ``'cuda'`` asks for the CUDA provider, ``'auto'`` takes it where present.
    """
    try:
        import onnxruntime as ort
    except ImportError as exc:
        raise RuntimeError(
            "backend 'onnxruntime' needs the onnxruntime package; install it from "
            "requirements.txt (pip install -r requirements.txt -c constraints.txt)"
        ) from exc
    options = ort.SessionOptions()
    options.intra_op_num_threads = int(threads)
    options.inter_op_num_threads = 1
    options.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    options.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    options.log_severity_level = 3
    # Idle pool threads sleep rather than spin: the cores are shared with the trackers,
    # fusion and the image decoding.
    options.add_session_config_entry("session.intra_op.allow_spinning", "0")
    available = ort.get_available_providers()
    wants_cuda = device.startswith("cuda") or (
        device == "auto" and "CUDAExecutionProvider" in available
    )
    if device.startswith("cuda") and "CUDAExecutionProvider" not in available:
        raise RuntimeError(
            f"device {device!r} requested but this onnxruntime has no CUDA provider "
            f"(providers {available}); use device 'cpu' or install onnxruntime-gpu"
        )
    providers = ["CUDAExecutionProvider"] if wants_cuda else []
    try:
        return ort.InferenceSession(
            model if isinstance(model, bytes) else str(model),
            options,
            providers=[*providers, "CPUExecutionProvider"],
        )
    except Exception as exc:
        where = "the exported network" if isinstance(model, bytes) else repr(str(model))
        raise WeightsError(
            f"ONNX model {where} does not load ({str(exc).splitlines()[0][:160]}); "
            "re-export it with `muppet3d export-onnx`"
        ) from exc


def run_session(session, x: np.ndarray) -> list[np.ndarray]:
    """All outputs of ``session`` for its one input ``x``."""
    return session.run(None, {session.get_inputs()[0].name: x})


class OnnxFastPoseEstimator(FastPoseEstimator):
    """The fast model in ONNX Runtime: from its checkpoint (``.pt``, exported in memory
    at start-up, so the two never disagree) or from an export's model card
    (``layout: fast_pose``). Decoding and scaling as :class:`FastPoseEstimator`.
    """

    def __init__(
        self,
        weights: str | Path,
        device: str = "auto",
        score_threshold: float = 0.3,
        max_animals: int = 10,
        flip_test: bool = False,
        skeleton: Skeleton | str | Path | None = None,
        threads: int = DEFAULT_THREADS,
    ) -> None:
        PoseEstimator.__init__(self, score_threshold, max_animals, flip_test)
        from .onnx_export import export_fast_pose

        self.device = resolve_device(device)
        if Path(weights).suffix == ".pt":
            net, ckpt = load_fast_pose(weights)
            self.input_size = tuple(int(v) for v in ckpt["input_size"])
            model = export_fast_pose(for_inference(net), self.input_size)
            self.keypoint_names = tuple(ckpt["keypoint_names"])
            own = ckpt["skeleton"]
            self.meta = ckpt.get("meta", {})
            self.stage = Stage(
                Path(weights), self.input_size, mean=_fill(PIXEL_MEAN), std=_fill(PIXEL_STD)
            )
        else:
            card = load_card(weights)
            if card.layout != "fast_pose":
                raise WeightsError(
                    f"model card {str(card.path)!r} has layout {card.layout!r}; the fast model "
                    "reads 'fast_pose' cards (use model 'onnx' for the others)"
                )
            self.stage = card.stages["model"]
            self.input_size = self.stage.input_size
            model = self.stage.onnx
            self.keypoint_names, own, self.meta = card.keypoint_names, card.skeleton, {}
        self.skeleton = as_skeleton(skeleton, own)
        self.check_keypoint_order(f"weights {str(weights)!r}")
        self.session = make_session(model, threads, str(self.device))

    def _maps(self, batch_bgr: np.ndarray) -> dict[str, torch.Tensor]:
        (out,) = run_session(self.session, self.stage.normalise(batch_bgr))
        return split_head(torch.from_numpy(out), len(self.keypoint_names))


def _fill(value: float) -> np.ndarray:
    return np.full(3, value, np.float32)
