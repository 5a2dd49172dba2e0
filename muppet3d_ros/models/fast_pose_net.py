"""FastPoseNet: a compact bottom-up multi-animal keypoint network (CenterNet-style).

One stride-4 feature map predicts, per cell:

- ``center`` (1): heatmap of animal centres (box centres), focal-loss trained;
- ``center_offset`` (2): sub-cell position of the centre;
- ``size`` (2): box width, height (in output cells, log-encoded);
- ``kp_offset`` (2K): each keypoint relative to the centre (in cells);
- ``kp_heat`` (K): heatmaps of every keypoint of every animal;
- ``kp_sub`` (2K): sub-cell position of each keypoint's heatmap peaks.

Decoding takes the centre peaks (3x3 max-pool NMS), regresses the keypoints
from them, then snaps each regressed keypoint to the nearest keypoint-heatmap
peak inside the animal's box, which gives the precision of a heatmap with the
grouping of a regression (as CenterNet's multi-pose head).
"""

from __future__ import annotations

import itertools

import torch
import torch.nn.functional as F
from torch import nn
from torch.nn.utils.fusion import fuse_conv_bn_eval

from ..core.keypoints import PIGEON

STRIDE = 4


def _conv(cin: int, cout: int, stride: int = 1) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv2d(cin, cout, 3, stride, 1, bias=False), nn.BatchNorm2d(cout), nn.ReLU(inplace=True)
    )


class _Residual(nn.Module):
    def __init__(self, ch: int) -> None:
        super().__init__()
        self.body = nn.Sequential(
            nn.Conv2d(ch, ch, 3, 1, 1, bias=False),
            nn.BatchNorm2d(ch),
            nn.ReLU(inplace=True),
            nn.Conv2d(ch, ch, 3, 1, 1, bias=False),
            nn.BatchNorm2d(ch),
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return F.relu(x + self.body(x))


class FastPoseNet(nn.Module):
    """Strided residual encoder, FPN-style top-down decoder to stride 4, one shared head.

    Built for ``num_keypoints`` (a skeleton's ``num_keypoints``; the pigeon's by default).
    """

    def __init__(self, num_keypoints: int = PIGEON.num_keypoints, width: int = 32) -> None:
        super().__init__()
        w = width
        self.num_keypoints = num_keypoints
        self.width = width
        self.stem = nn.Sequential(_conv(3, w // 2, 2), _conv(w // 2, w, 2))  # stride 4
        self.c3 = nn.Sequential(_conv(w, 2 * w, 2), _Residual(2 * w))  # stride 8
        self.c4 = nn.Sequential(_conv(2 * w, 3 * w, 2), _Residual(3 * w))  # stride 16
        self.c5 = nn.Sequential(_conv(3 * w, 4 * w, 2), _Residual(4 * w))  # stride 32
        self.lat4 = nn.Conv2d(3 * w, 2 * w, 1)
        self.lat3 = nn.Conv2d(2 * w, 2 * w, 1)
        self.lat2 = nn.Conv2d(w, 2 * w, 1)
        self.top = nn.Conv2d(4 * w, 2 * w, 1)
        self.smooth = _conv(2 * w, 2 * w)
        self.head = nn.Sequential(_conv(2 * w, 2 * w), nn.Conv2d(2 * w, self.out_channels, 1))
        # Start the heatmaps near the background prior (focal-loss practice).
        with torch.no_grad():
            bias = self.head[-1].bias
            bias.zero_()
            bias[0] = -2.19
            bias[self.kp_heat_slice] = -2.19

    @property
    def out_channels(self) -> int:
        return 1 + 2 + 2 + 2 * self.num_keypoints + self.num_keypoints + 2 * self.num_keypoints

    @property
    def kp_heat_slice(self) -> slice:
        k = self.num_keypoints
        return slice(5 + 2 * k, 5 + 3 * k)

    def forward(self, x: torch.Tensor) -> dict[str, torch.Tensor]:
        """``x``: ``(B, 3, H, W)`` normalised RGB, H and W multiples of 32."""
        return split_head(self.head_output(x), self.num_keypoints)

    def head_output(self, x: torch.Tensor) -> torch.Tensor:
        """The head's ``(B, out_channels, H/4, W/4)`` maps in one tensor (what an ONNX
        export returns; :func:`split_head` names its parts)."""
        c2 = self.stem(x)
        c3 = self.c3(c2)
        c4 = self.c4(c3)
        c5 = self.c5(c4)
        p = self.top(c5)
        p = F.interpolate(p, size=c4.shape[-2:], mode="nearest") + self.lat4(c4)
        p = F.interpolate(p, size=c3.shape[-2:], mode="nearest") + self.lat3(c3)
        p = F.interpolate(p, size=c2.shape[-2:], mode="nearest") + self.lat2(c2)
        return self.head(self.smooth(p))


def split_head(out: torch.Tensor, k: int) -> dict[str, torch.Tensor]:
    """:meth:`FastPoseNet.head_output` of a ``k``-keypoint network, by part."""
    return {
        "center": out[:, 0:1],
        "center_offset": out[:, 1:3],
        "size": out[:, 3:5],
        "kp_offset": out[:, 5 : 5 + 2 * k],
        "kp_heat": out[:, 5 + 2 * k : 5 + 3 * k],
        "kp_sub": out[:, 5 + 3 * k : 5 + 5 * k],
    }


def for_inference(net: FastPoseNet) -> FastPoseNet:
    """``net`` in eval mode with every batch norm folded into its convolution, channels-last.

    The same function up to float rounding (1e-5 in the logits), and on CPU
    about 10 % less time a batch of 640x360 images: a batch norm at inference
    is one more pass over each feature map, and oneDNN's convolutions read
    channels-last input (what an NHWC image batch permuted to NCHW already is)
    without reordering.
    Only for inference: the folded network cannot be trained on.
    """
    net.eval()
    for module in list(net.modules()):
        if not isinstance(module, nn.Sequential):
            continue
        layers = list(module)
        for i, (a, b) in enumerate(itertools.pairwise(layers)):
            if isinstance(a, nn.Conv2d) and isinstance(b, nn.BatchNorm2d):
                module[i] = fuse_conv_bn_eval(a, b)
                module[i + 1] = nn.Identity()
    return net.to(memory_format=torch.channels_last)
