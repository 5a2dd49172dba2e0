"""Export to ONNX: the fast model as it is, or re-headed into the other labs' layouts.

Each export writes the ``.onnx`` file(s) and the model card beside them
(:mod:`.model_card`), which the ``onnx`` model kind reads. The batch axis is
dynamic (one run for every camera's image, or every animal's crop); the image
size is fixed by the card. Exports use torch's TorchScript-based exporter,
which needs no package beyond ``onnx``.
"""

from __future__ import annotations

import io
import warnings
from pathlib import Path

import torch
import yaml
from torch import nn

from ..core.keypoints import load_skeleton, shipped_skeletons
from .fast_pose import PIXEL_MEAN, PIXEL_STD, load_fast_pose
from .fast_pose_net import for_inference
from .model_card import write_card
from .reference_layouts import CropHeatmaps, YoloLayout

OPSET = 17
EXPORT_LAYOUTS = ("fast_pose", "yolo_pose", "top_down")
#: Crop input of the re-headed top-down pose model: a padded box, as the fast model's
#: input scale sees birds in 640x360 frames.
CROP_SIZE = (96, 96)


def to_onnx(module: nn.Module, input_size: tuple[int, int], outputs: list[str]) -> bytes:
    """``module`` (input ``(B, 3, h, w)``) serialised as ONNX, batch axis dynamic."""
    w, h = input_size
    buffer = io.BytesIO()
    axes = {name: {0: "batch"} for name in ["images", *outputs]}
    with warnings.catch_warnings(), torch.no_grad():
        # The TorchScript exporter is deprecated in favour of torch.export's, which
        # needs onnxscript; its graphs load in ONNX Runtime as they always have.
        warnings.simplefilter("ignore", DeprecationWarning)
        torch.onnx.export(
            module.eval(),
            (torch.zeros(1, 3, h, w),),
            buffer,
            input_names=["images"],
            output_names=outputs,
            dynamic_axes=axes,
            opset_version=OPSET,
            dynamo=False,
        )
    return buffer.getvalue()


class _HeadOutput(nn.Module):
    def __init__(self, net: nn.Module) -> None:
        super().__init__()
        self.net = net

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net.head_output(x)


def export_fast_pose(net: nn.Module, input_size: tuple[int, int]) -> bytes:
    """The fast network's head output ``(B, C, h/4, w/4)`` for input ``input_size``, as ONNX."""
    return to_onnx(_HeadOutput(net), input_size, ["maps"])


def export_layout(
    weights: str | Path, layout: str, out: str | Path, crop_output: str = "heatmap"
) -> Path:
    """Export the fast checkpoint ``weights`` in ``layout`` as ``out``'s ``.onnx`` file(s)
    and card (``out`` with suffix ``.yaml``); returns the card's path.

    ``fast_pose`` is the network itself; ``yolo_pose`` and ``top_down`` re-head it
    (:mod:`.reference_layouts`), the crop model's output ``crop_output`` being
    ``heatmap`` or ``simcc``.
    """
    if layout not in EXPORT_LAYOUTS:
        raise ValueError(f"layout {layout!r} is not one of {list(EXPORT_LAYOUTS)}")
    if crop_output not in ("heatmap", "simcc"):
        raise ValueError(f"crop output {crop_output!r} is not 'heatmap' or 'simcc'")
    net, ckpt = load_fast_pose(weights)
    net = for_inference(net)
    size = tuple(int(v) for v in ckpt["input_size"])
    skeleton = ckpt["skeleton"]
    out = Path(out).with_suffix("")
    out.parent.mkdir(parents=True, exist_ok=True)
    fast_norm = {"mean": [PIXEL_MEAN] * 3, "std": [PIXEL_STD] * 3}

    def write(name: str, model: bytes) -> str:
        path = out.parent / f"{out.name}{name}.onnx"
        path.write_bytes(model)
        return path.name

    stages: dict[str, dict] = {}
    if layout == "fast_pose":
        stages["model"] = {"onnx": write("", export_fast_pose(net, size)), "input_size": list(size)}
        stages["model"].update(fast_norm)
    elif layout == "yolo_pose":
        model = to_onnx(YoloLayout(net, size, keypoints=True), size, ["output0"])
        stages["model"] = {"onnx": write("", model), "input_size": list(size), **fast_norm}
        stages["model"].update(letterbox="centre", pad_value=0, classes=1)
    else:
        detector = to_onnx(YoloLayout(net, size, keypoints=False), size, ["output0"])
        stages["detector"] = {"onnx": write("-detector", detector), "input_size": list(size)}
        stages["detector"].update(fast_norm, letterbox="centre", pad_value=0, classes=1)
        ratio = 2.0 if crop_output == "simcc" else None
        names = ["simcc_x", "simcc_y"] if ratio else ["heatmaps"]
        crop = to_onnx(CropHeatmaps(net, ratio), CROP_SIZE, names)
        stages["crop"] = {"onnx": write("-crop", crop), "input_size": list(CROP_SIZE)}
        stages["crop"].update(fast_norm, output=crop_output, box_padding=1.25)
        # The fast network's heatmap cell j holds keypoints in [4j, 4j + 4): its centre.
        stages["crop"].update({"simcc_split_ratio": ratio} if ratio else {"heatmap_offset": 0.5})
    skeleton_ref = skeleton.name
    if skeleton_ref not in shipped_skeletons() or load_skeleton(skeleton_ref) != skeleton:
        # A skeleton not shipped goes beside the card.
        skeleton_file = out.parent / f"{out.name}-skeleton.yaml"
        skeleton_file.write_text(yaml.safe_dump(skeleton.to_dict(), sort_keys=False))
        skeleton_ref = skeleton_file.name
    return write_card(out.with_suffix(".yaml"), layout, skeleton_ref, stages)
