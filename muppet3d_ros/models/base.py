"""The pose-estimator interface: BGR images in, per-image detections in the skeleton's order out."""

from __future__ import annotations

import abc
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch

from ..core import flip_test
from ..core.detections import Detections
from ..core.keypoints import PIGEON, Skeleton, load_skeleton


class WeightsError(RuntimeError):
    """A weights file is missing, unreadable or does not fit the model."""


def resolve_device(device: str = "auto") -> torch.device:
    """``'auto'`` picks CUDA when present, else CPU; ``'cpu'``/``'cuda'`` force one."""
    if device == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if device.startswith("cuda") and not torch.cuda.is_available():
        raise RuntimeError(
            f"device {device!r} requested but CUDA is not available here; use 'auto' or 'cpu'"
        )
    if device != "cpu" and not device.startswith("cuda"):
        raise ValueError(f"device must be 'auto', 'cpu' or 'cuda[:N]', not {device!r}")
    return torch.device(device)


def load_checkpoint(path: str | Path) -> object:
    """``torch.load`` on CPU with a message that says which file failed and how to fix it."""
    path = Path(path)
    if not path.is_file():
        raise WeightsError(
            f"weights file {str(path)!r} does not exist; pass the path of a checkpoint "
            "(parameter 'weights'), or train one with `muppet3d train`"
        )
    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:
        raise WeightsError(
            f"weights file {str(path)!r} is corrupt or not a torch checkpoint "
            f"({str(exc).splitlines()[0][:120]}); re-copy or re-train it"
        ) from exc


def as_skeleton(skeleton: Skeleton | str | Path | None, default: Skeleton = PIGEON) -> Skeleton:
    """``skeleton`` itself, a shipped skeleton by name or a skeleton file by path, else
    ``default``."""
    if skeleton is None or str(skeleton) == "":
        return default
    return skeleton if isinstance(skeleton, Skeleton) else load_skeleton(str(skeleton))


class PoseEstimator(abc.ABC):
    """A multi-animal 2D pose model.

    Subclasses set :attr:`keypoint_names` (the model's own output order),
    :attr:`skeleton` (the order it is delivered in, and the left/right pairs of
    the flip test; the pigeon unless set) and :attr:`device`, and implement :meth:`_predict_raw`;
    :meth:`predict` maps their keypoints to the skeleton's order and packs
    :class:`Detections` that carry the skeleton's keypoint names.
    With ``flip_test``, each image's mirror joins the batch and the two results
    are merged (:mod:`muppet3d_ros.core.flip_test`): more accurate keypoints for
    twice the model's work.
    """

    keypoint_names: tuple[str, ...]
    skeleton: Skeleton = PIGEON
    device: torch.device

    def __init__(
        self, score_threshold: float = 0.5, max_animals: int = 10, flip_test: bool = False
    ) -> None:
        self.score_threshold = float(score_threshold)
        self.max_animals = int(max_animals)
        self.flip_test = bool(flip_test)

    def check_keypoint_order(self, what: str) -> None:
        """Raise :class:`WeightsError` naming ``what`` unless the model's keypoint names are
        a permutation of the skeleton's (called once the subclass has set both)."""
        try:
            self.skeleton.reorder_index(self.keypoint_names)
        except ValueError as exc:
            raise WeightsError(f"{what}: {exc}") from exc

    @abc.abstractmethod
    def _predict_raw(
        self, images: Sequence[np.ndarray]
    ) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """Per image ``(boxes (N,4), scores (N,), keypoints (N,K,3))`` in the model's order,
        sorted by descending score, at most ``max_animals``, scores >= ``score_threshold``."""

    def predict(self, images: Sequence[np.ndarray]) -> list[Detections]:
        """Detect animals and their keypoints in a batch of BGR ``uint8`` images."""
        for i, image in enumerate(images):
            check_image(image, f"image {i}")
        if not images:
            return []
        batch = list(images)
        if self.flip_test:
            batch += [flip_test.mirror(image) for image in images]
        index = self.skeleton.reorder_index(self.keypoint_names)
        names = self.skeleton.keypoints
        out = []
        with torch.inference_mode():
            raw = self._predict_raw(batch)
        for image, (boxes, scores, keypoints) in zip(batch, raw, strict=True):
            keypoints = np.asarray(keypoints, dtype=np.float64).reshape(-1, len(index), 3)
            keypoints = keypoints[:, index, :]
            h, w = image.shape[:2]
            out.append(
                Detections(boxes, scores, keypoints, image_size=(w, h), keypoint_names=names)
            )
        if self.flip_test:
            n = len(images)
            out = [
                flip_test.merge(det, flip_test.unmirror(mirrored, det.image_size[0], self.skeleton))
                for det, mirrored in zip(out[:n], out[n:], strict=True)
            ]
        return out


def check_image(image: np.ndarray, what: str = "image") -> None:
    """Raise ``ValueError`` unless ``image`` is a non-empty ``(H, W, 3)`` ``uint8`` BGR array."""
    if not isinstance(image, np.ndarray) or image.dtype != np.uint8:
        raise ValueError(
            f"{what}: expected a uint8 numpy array, got {type(image).__name__} "
            f"{getattr(image, 'dtype', '')}"
        )
    if image.ndim != 3 or image.shape[2] != 3 or image.shape[0] == 0 or image.shape[1] == 0:
        raise ValueError(f"{what}: expected shape (H, W, 3) BGR, got {image.shape}")


def to_tensor_rgb(images: Sequence[np.ndarray], device: torch.device) -> list[torch.Tensor]:
    """BGR ``uint8`` HWC arrays -> RGB float CHW tensors in [0, 1] on ``device``."""
    return [
        torch.from_numpy(np.ascontiguousarray(im[:, :, ::-1].transpose(2, 0, 1)))
        .to(device)
        .float()
        .div_(255.0)
        for im in images
    ]
