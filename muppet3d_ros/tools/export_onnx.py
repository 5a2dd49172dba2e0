"""Export the fast pose model to ONNX, with the model card the ``onnx`` model kind reads.

``muppet3d export-onnx [--weights CKPT.pt] [--layout fast_pose|yolo_pose|top_down] --out DIR/NAME``

``fast_pose`` (default) is the network itself, for ``model: fast, backend:
onnxruntime`` or ``model: onnx``. ``yolo_pose`` and ``top_down`` re-head the same
network into Ultralytics' YOLO-pose layout, or a YOLO box detector plus a crop
pose model (``--crop-output heatmap|simcc``): the layouts a lab's own exports
come in, for trying the pipeline before one is at hand. Writes NAME*.onnx and
NAME.yaml; prints the card's path.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from muppet3d_ros.models.onnx_export import EXPORT_LAYOUTS

    parser.add_argument(
        "--weights", type=Path, default=None, help="fast pose checkpoint (default: shipped)"
    )
    parser.add_argument("--layout", choices=EXPORT_LAYOUTS, default="fast_pose")
    parser.add_argument("--crop-output", choices=("heatmap", "simcc"), default="heatmap")
    parser.add_argument("--out", type=Path, required=True, help="output path, without suffix")


def run(args: argparse.Namespace) -> int:
    from muppet3d_ros.models.base import WeightsError
    from muppet3d_ros.models.factory import default_weights
    from muppet3d_ros.models.onnx_export import export_layout

    try:
        card = export_layout(
            args.weights or default_weights("fast"), args.layout, args.out, args.crop_output
        )
    except WeightsError as exc:
        print(f"export-onnx: {exc}", file=sys.stderr)
        return 2
    print(card)
    return 0
