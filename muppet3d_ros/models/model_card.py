"""Model cards: the small YAML beside an exported ``.onnx`` that says how to run and read it.

A card names its layout (how the outputs decode), the skeleton its keypoints
belong to, the order the network emits them in, and per network its input
size and pixel normalisation::

    format: muppet3d_model_card
    layout: yolo_pose            # fast_pose | yolo_pose | top_down
    skeleton: pigeon             # a shipped skeleton's name, or a file beside the card
    keypoint_names: [beak, ...]  # the network's output order (default: the skeleton's)
    model:                       # fast_pose, yolo_pose: the one network
      onnx: birds-pose.onnx      # relative to the card
      input_size: [640, 384]     # width, height
      channels: rgb              # rgb | bgr
      mean: [0, 0, 0]            # per channel, of pixel / 255
      std: [1, 1, 1]
      letterbox: centre          # centre | corner (padded right and bottom)
      pad_value: 114
      classes: 1                 # YOLO layouts: class-score rows after the box
    detector: {...}              # top_down: a YOLO-layout box detector, keys as model
    crop:                        # top_down: the pose network run on each box
      onnx: birds-crop.onnx
      input_size: [192, 256]
      mean: [0.485, 0.456, 0.406]
      std: [0.229, 0.224, 0.225]
      output: heatmap            # heatmap (N, K, h, w) | simcc (x (N, K, W*r), y (N, K, H*r))
      simcc_split_ratio: 2.0
      box_padding: 1.25          # each box grown by this before it is cropped

Values not given take the defaults above (``box_padding`` 1.25, ``classes`` 1,
``letterbox`` corner with ``pad_value`` 0, mean 0 and std 1).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from ..core.keypoints import Skeleton, SkeletonError, load_skeleton
from .base import WeightsError

CARD_FORMAT = "muppet3d_model_card"
LAYOUTS = ("fast_pose", "yolo_pose", "top_down")
# The networks each layout runs, as the card's keys.
STAGES = {"fast_pose": ("model",), "yolo_pose": ("model",), "top_down": ("detector", "crop")}


@dataclass(frozen=True)
class Stage:
    """One network of a card: its file, input and normalisation, and layout-specific keys."""

    onnx: Path
    input_size: tuple[int, int]
    rgb: bool = True
    mean: np.ndarray = field(default_factory=lambda: np.zeros(3, np.float32))
    std: np.ndarray = field(default_factory=lambda: np.ones(3, np.float32))
    centre: bool = False
    pad_value: int = 0
    options: dict = field(default_factory=dict)

    def normalise(self, batch_bgr: np.ndarray) -> np.ndarray:
        """``(B, H, W, 3)`` BGR uint8 -> ``(B, 3, H, W)`` float32 as this network reads it."""
        x = batch_bgr[..., ::-1] if self.rgb else batch_bgr
        x = (x.astype(np.float32) * np.float32(1 / 255.0) - self.mean) / self.std
        return np.ascontiguousarray(x.transpose(0, 3, 1, 2))


@dataclass(frozen=True)
class ModelCard:
    path: Path
    layout: str
    skeleton: Skeleton
    keypoint_names: tuple[str, ...]
    stages: dict[str, Stage]


def card_path(weights: str | Path) -> Path:
    """The card for ``weights``: the file itself if YAML, else the ``.yaml`` beside it."""
    path = Path(weights)
    return path if path.suffix in (".yaml", ".yml") else path.with_suffix(".yaml")


def load_card(weights: str | Path) -> ModelCard:
    """Read and check the card of ``weights`` (a card or an ``.onnx`` with one beside it)."""
    path = card_path(weights)
    if not path.is_file():
        raise WeightsError(
            f"model card {str(path)!r} does not exist; an exported .onnx needs its card beside "
            "it (same name, .yaml), as `muppet3d export-onnx` writes (see models/model_card.py)"
        )
    try:
        doc = yaml.safe_load(path.read_text(encoding="utf-8"))
    except yaml.YAMLError as exc:
        raise WeightsError(f"model card {str(path)!r} is not valid YAML: {exc}") from exc

    def fail(what: str) -> WeightsError:
        return WeightsError(f"model card {str(path)!r}: {what}")

    if not isinstance(doc, dict) or doc.get("format") != CARD_FORMAT:
        raise fail(f"not a model card (needs 'format: {CARD_FORMAT}')")
    layout = doc.get("layout")
    if layout not in LAYOUTS:
        raise fail(f"layout {layout!r} is not one of {list(LAYOUTS)}")
    skeleton_ref = str(doc.get("skeleton", ""))
    if not skeleton_ref:
        raise fail("no 'skeleton' (a shipped skeleton's name or a skeleton file)")
    beside = path.parent / skeleton_ref
    try:
        skeleton = load_skeleton(str(beside) if beside.is_file() else skeleton_ref)
    except (SkeletonError, OSError) as exc:
        raise fail(f"skeleton {skeleton_ref!r}: {exc}") from exc
    names = tuple(str(n) for n in doc.get("keypoint_names") or skeleton.keypoints)
    stages = {}
    for key in STAGES[layout]:
        if not isinstance(doc.get(key), dict):
            raise fail(f"layout {layout!r} needs a '{key}' section (onnx, input_size, ...)")
        stages[key] = _stage(doc[key], path, fail, key)
    return ModelCard(path, layout, skeleton, names, stages)


_STAGE_KEYS = {"onnx", "input_size", "channels", "mean", "std", "letterbox", "pad_value"}


def _stage(doc: dict, card: Path, fail, key: str) -> Stage:
    onnx = card.parent / str(doc.get("onnx", ""))
    if not doc.get("onnx") or not onnx.is_file():
        raise fail(f"{key}.onnx {str(onnx)!r} does not exist (paths are relative to the card)")
    size = doc.get("input_size")
    if not (isinstance(size, list) and len(size) == 2 and all(int(v) > 0 for v in size)):
        raise fail(f"{key}.input_size must be [width, height], not {size!r}")
    channels = doc.get("channels", "rgb")
    letterbox = doc.get("letterbox", "corner")
    if channels not in ("rgb", "bgr") or letterbox not in ("centre", "corner"):
        raise fail(f"{key}: channels must be rgb|bgr and letterbox centre|corner")
    mean = np.asarray(doc.get("mean", [0, 0, 0]), np.float32)
    std = np.asarray(doc.get("std", [1, 1, 1]), np.float32)
    if mean.shape != (3,) or std.shape != (3,) or (std <= 0).any():
        raise fail(f"{key}: mean and std are three numbers each (std > 0), of pixel / 255")
    return Stage(
        onnx=onnx,
        input_size=(int(size[0]), int(size[1])),
        rgb=channels == "rgb",
        mean=mean,
        std=std,
        centre=letterbox == "centre",
        pad_value=int(doc.get("pad_value", 0)),
        options={k: v for k, v in doc.items() if k not in _STAGE_KEYS},
    )


def write_card(
    path: str | Path,
    layout: str,
    skeleton: str,
    stages: dict[str, dict],
    keypoint_names: list[str] | None = None,
) -> Path:
    """Write a card (``stages``: section name -> its keys, as in the module docstring)."""
    doc: dict = {"format": CARD_FORMAT, "layout": layout, "skeleton": skeleton}
    if keypoint_names:
        doc["keypoint_names"] = list(keypoint_names)
    doc.update(stages)
    path = Path(path)
    path.write_text(yaml.safe_dump(doc, sort_keys=False), encoding="utf-8")
    return path
