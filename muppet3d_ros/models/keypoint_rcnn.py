"""KeypointRCNN (torchvision ResNet-50-FPN, 2 classes, a skeleton's keypoints): the paper's
2D pose module (9 pigeon keypoints there).

Built, fed and read as upstream 3D-MuPPET does it (``Utils/Network_utils.py``
``load_network`` and ``ProcessImage`` of ``Inference/KPRCNN_3DInference.py``,
``Inference/KPRCNN_2DInference.py`` and ``Evaluation/Eval_KPRCNN.py``):

- architecture: ``keypointrcnn_resnet50_fpn(num_classes=2, num_keypoints=9,
  trainable_backbone_layers=0)`` on an ImageNet backbone, which torchvision builds
  with frozen batch norm; nothing is downloaded here, so the same layers are built
  with ``weights_backbone=None`` and their batch norm frozen afterwards;
- weights: upstream saves ``torch.save(net.state_dict(), path)``, a plain
  ``state_dict``, loaded strictly. ``{'model': ...}``/``{'state_dict': ...}`` wrappers
  and DataParallel ``module.`` prefixes are accepted too;
- input: BGR frame -> RGB -> ``ToTensor`` ([0, 1]) -> ``Normalize((0.5,) * 3, (0.5,) * 3)``,
  i.e. [-1, 1], one image per call; torchvision then applies its own ImageNet
  normalisation on top, as in upstream training (``Training/KPRCNN_train.py``);
- keypoints come out in upstream's order
  (:data:`~muppet3d_ros.core.keypoints.UPSTREAM_KEYPOINTRCNN_ORDER`) and are mapped to
  the skeleton's by :class:`~muppet3d_ros.models.base.PoseEstimator`.

Another skeleton (``skeleton``) builds the same network with its number of keypoints;
such a checkpoint's output order is ``keypoint_order``, the skeleton's own by default.

Presets (detection selection and speed):

- ``'upstream'``: torchvision's defaults (score >= 0.05, NMS 0.5, 100 detections,
  1000 RPN proposals), then the ``max_animals`` best scores, with no other score cut,
  as ``Eval_KPRCNN.py`` keeps the top N (N = number of birds in the sequence);
- ``'default'``: torchvision's defaults, then ``score_threshold`` and ``max_animals``;
- ``'tuned'``: torchvision drops boxes under ``score_threshold`` before NMS and sends
  only ``max_animals`` detections through the keypoint head, the dominant cost at low
  resolution. NMS is greedy by descending score, so boxes below the threshold never
  suppress those above it, and the top ``max_animals`` are the same boxes: the result
  equals ``'upstream'`` cut at ``score_threshold``. It also keeps half the RPN
  proposals (500), which halves the box head's work; a top detection could only
  change if it grew from a proposal ranked below 500 by objectness.

``min_size``/``max_size`` set the working resolution for every preset (torchvision's
800/1333 by default, as upstream).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch
from torch import nn
from torchvision.models.detection import keypointrcnn_resnet50_fpn
from torchvision.ops.misc import FrozenBatchNorm2d

from ..core.keypoints import PIGEON, UPSTREAM_KEYPOINTRCNN_ORDER, Skeleton
from .base import (
    PoseEstimator,
    WeightsError,
    as_skeleton,
    load_checkpoint,
    resolve_device,
    to_tensor_rgb,
)

PRESETS = ("upstream", "default", "tuned")
# Upstream's Normalize((0.5, 0.5, 0.5), (0.5, 0.5, 0.5)) after ToTensor: [0, 1] -> [-1, 1].
UPSTREAM_MEAN = 0.5
UPSTREAM_STD = 0.5
# torchvision's KeypointRCNN box_score_thresh: the only score cut upstream applies.
TORCHVISION_SCORE_THRESHOLD = 0.05
# Proposals kept by the tuned preset: torchvision's 1000 before NMS (per level), half
# its 1000 after NMS, which halves the box head's work.
TUNED_RPN_PRE_NMS = 1000
TUNED_RPN_POST_NMS = 500


def _freeze_batch_norm(module: nn.Module) -> nn.Module:
    """Replace every ``BatchNorm2d`` by a ``FrozenBatchNorm2d`` with the same statistics."""
    for name, child in module.named_children():
        if isinstance(child, nn.BatchNorm2d):
            frozen = FrozenBatchNorm2d(child.num_features, eps=child.eps)
            frozen.weight.copy_(child.weight.detach())
            frozen.bias.copy_(child.bias.detach())
            frozen.running_mean.copy_(child.running_mean)
            frozen.running_var.copy_(child.running_var)
            setattr(module, name, frozen)
        else:
            _freeze_batch_norm(child)
    return module


def build_keypoint_rcnn(num_keypoints: int = PIGEON.num_keypoints, **settings: object) -> nn.Module:
    """The upstream architecture with frozen batch norm for ``num_keypoints`` keypoints;
    ``settings`` go to torchvision's ``KeypointRCNN`` (``min_size``,
    ``rpn_post_nms_top_n_test``, ``box_score_thresh`` ...)."""
    model = keypointrcnn_resnet50_fpn(
        weights=None,
        weights_backbone=None,
        num_classes=2,
        num_keypoints=num_keypoints,
        **settings,
    )
    with torch.no_grad():
        return _freeze_batch_norm(model)


def upstream_state_dict(checkpoint: object, path: str | Path) -> dict[str, torch.Tensor]:
    """The model ``state_dict`` of a checkpoint, ``module.`` prefixes removed.

    Upstream's checkpoints are the ``state_dict`` itself; one under ``'model'``,
    ``'state_dict'`` or ``'model_state_dict'`` (other training scripts) is taken too.
    """
    state = checkpoint
    for key in ("model", "state_dict", "model_state_dict"):
        if isinstance(state, dict) and key in state and isinstance(state[key], dict):
            state = state[key]
            break
    if not isinstance(state, dict) or not all(isinstance(v, torch.Tensor) for v in state.values()):
        raise WeightsError(
            f"weights file {str(path)!r} holds no KeypointRCNN state_dict (expected a dict of "
            "tensors, or one under 'model'/'state_dict'); is it a checkpoint of another model?"
        )
    out = {}
    for key, value in state.items():
        key = key.removeprefix("module.")
        # Frozen batch norm has no batch counter; a model saved with trainable BN has one.
        if not key.endswith("num_batches_tracked"):
            out[key] = value
    return out


def save_upstream_checkpoint(model: nn.Module, path: str | Path) -> None:
    """Save ``model`` as upstream's ``Training/KPRCNN_train.py`` does: a plain ``state_dict``."""
    torch.save(model.state_dict(), Path(path))


def preset_settings(
    preset: str, score_threshold: float, max_animals: int
) -> dict[str, int | float]:
    """torchvision ``KeypointRCNN`` keyword settings of ``preset``."""
    if preset in ("upstream", "default"):
        return {}
    if preset == "tuned":
        return {
            "rpn_pre_nms_top_n_test": TUNED_RPN_PRE_NMS,
            "rpn_post_nms_top_n_test": TUNED_RPN_POST_NMS,
            "box_detections_per_img": max_animals,
            "box_score_thresh": score_threshold,
        }
    raise ValueError(f"KeypointRCNN preset must be one of {PRESETS}, not {preset!r}")


class KeypointRCNNEstimator(PoseEstimator):
    """Upstream 3D-MuPPET KeypointRCNN behind the :class:`PoseEstimator` interface.

    All images of one :meth:`predict` call go through one forward pass; torchvision
    pads them to a common size, which changes nothing when they share one size (the
    cameras of a rig), while upstream passes one image per call. With
    ``preset='upstream'`` the score threshold is torchvision's 0.05, whatever
    ``score_threshold`` says, so the selection is upstream's top ``max_animals``.

    ``skeleton`` (a :class:`Skeleton`, a shipped name or a file; the pigeon by
    default) sets the number of keypoints and the order detections come in;
    ``keypoint_order`` is the checkpoint's own output order: upstream's for the
    pigeon, the skeleton's for any other, unless given.
    """

    def __init__(
        self,
        weights: str | Path,
        device: str = "auto",
        score_threshold: float = 0.5,
        max_animals: int = 10,
        flip_test: bool = False,
        preset: str = "tuned",
        min_size: int = 800,
        max_size: int = 1333,
        skeleton: Skeleton | str | Path | None = None,
        keypoint_order: Sequence[str] | None = None,
    ) -> None:
        if preset == "upstream":
            score_threshold = TORCHVISION_SCORE_THRESHOLD
        super().__init__(score_threshold, max_animals, flip_test)
        self.device = resolve_device(device)
        self.preset = preset
        self.skeleton = as_skeleton(skeleton)
        if keypoint_order is None:
            pigeon = self.skeleton == PIGEON
            keypoint_order = UPSTREAM_KEYPOINTRCNN_ORDER if pigeon else self.skeleton.keypoints
        self.keypoint_names = tuple(keypoint_order)
        self.check_keypoint_order(f"KeypointRCNN weights {str(weights)!r}")
        k = self.skeleton.num_keypoints
        settings = preset_settings(preset, self.score_threshold, self.max_animals)
        self.model = build_keypoint_rcnn(k, min_size=min_size, max_size=max_size, **settings)
        state = upstream_state_dict(load_checkpoint(weights), weights)
        try:
            self.model.load_state_dict(state, strict=True)
        except RuntimeError as exc:
            raise WeightsError(
                f"weights file {str(weights)!r} does not fit KeypointRCNN (2 classes, "
                f"{k} keypoints of skeleton {self.skeleton.name!r}, ResNet-50-FPN): "
                f"{str(exc)[:400]}"
            ) from exc
        self.model.eval().to(self.device)

    def _predict_raw(
        self, images: Sequence[np.ndarray]
    ) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
        tensors = [
            t.sub_(UPSTREAM_MEAN).div_(UPSTREAM_STD) for t in to_tensor_rgb(images, self.device)
        ]
        outputs = self.model(tensors)
        result = []
        for out in outputs:
            keep = (out["labels"] == 1) & (out["scores"] >= self.score_threshold)
            scores = out["scores"][keep][: self.max_animals].cpu().numpy()
            boxes = out["boxes"][keep][: self.max_animals].cpu().numpy()
            kps = out["keypoints"][keep][: self.max_animals].cpu().numpy().copy()
            # Keypoint scores are heatmap logits; a sigmoid maps them to [0, 1].
            conf = torch.sigmoid(out["keypoints_scores"][keep][: self.max_animals]).cpu().numpy()
            kps[..., 2] = conf
            result.append((boxes, scores, kps))
        return result
