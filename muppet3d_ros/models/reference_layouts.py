"""The fast network re-headed into the layouts other labs export, to run their decoders on.

No YOLO-pose, DLC, RTMPose or ViTPose weights can be fetched here, so the
decoders of :mod:`.yolo_layout` and :mod:`.top_down` are tested and measured on
the shipped fast network with its outputs rearranged into exactly those
layouts (all in the ONNX graph, so the decoders see only the layout):

- :class:`YoloLayout`: Ultralytics' YOLO detect / pose export, ``(B, 4 + 1 [+ 3K], A)``
  with one anchor per output cell: box centre x, y, width, height in input pixels,
  the class score (sigmoid), then per keypoint x, y in input pixels and its
  visibility (sigmoid), as ``yolo export format=onnx`` of a one-class model;
- :class:`CropHeatmaps`: a top-down crop model's ``(N, K, h, w)`` heatmaps
  (sigmoid of the keypoint heatmaps), or its SimCC pair ``(N, K, W*r)``,
  ``(N, K, H*r)`` (each heatmap's maximum along the other axis, upsampled by r).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from .fast_pose_net import STRIDE, FastPoseNet, split_head


class YoloLayout(nn.Module):
    """``net`` as a one-class YOLO export for input ``input_size`` (w, h); boxes only
    unless ``keypoints`` (the detect layout, a top-down pipeline's first stage)."""

    def __init__(self, net: FastPoseNet, input_size: tuple[int, int], keypoints: bool) -> None:
        super().__init__()
        self.net, self.keypoints = net, keypoints
        w, h = input_size[0] // STRIDE, input_size[1] // STRIDE
        ys, xs = torch.meshgrid(torch.arange(h), torch.arange(w), indexing="ij")
        self.register_buffer("grid", torch.stack([xs, ys]).float()[None])  # (1, 2, h, w)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        k = self.net.num_keypoints
        m = split_head(self.net.head_output(x), k)
        b, _, h, w = m["center"].shape
        centre = (self.grid + m["center_offset"]) * STRIDE
        size = m["size"].clamp(max=8.0).exp() * STRIDE
        parts = [centre, size, torch.sigmoid(m["center"])]
        if self.keypoints:
            kx = self.grid[:, :1] + m["kp_offset"][:, 0::2]  # (B, K, h, w), in cells
            ky = self.grid[:, 1:] + m["kp_offset"][:, 1::2]
            # Visibility: the keypoint heatmap where the keypoint is regressed to; in
            # grid_sample's coordinates a position p in cells is 2p/size - 1.
            where = torch.stack([2 * kx / w - 1, 2 * ky / h - 1], -1)  # (B, K, h, w, 2)
            where = where.permute(0, 2, 3, 1, 4).reshape(b, h * w, k, 2)
            heat = F.grid_sample(
                torch.sigmoid(m["kp_heat"]), where, mode="nearest", align_corners=False
            )  # (B, K channels, h*w, K points): each channel at its own points, the diagonal
            vis = (heat * torch.eye(k, device=x.device)[None, :, None, :]).sum(-1)
            kp = torch.stack([kx * STRIDE, ky * STRIDE, vis.view(b, k, h, w)], 2)
            parts.append(kp.reshape(b, 3 * k, h, w))
        return torch.cat(parts, 1).flatten(2)


class CropHeatmaps(nn.Module):
    """``net`` as a crop pose model: heatmaps at stride 4, or their SimCC form."""

    def __init__(self, net: FastPoseNet, simcc_split_ratio: float | None = None) -> None:
        super().__init__()
        self.net, self.ratio = net, simcc_split_ratio

    def forward(self, x: torch.Tensor) -> torch.Tensor | tuple[torch.Tensor, torch.Tensor]:
        heat = torch.sigmoid(split_head(self.net.head_output(x), self.net.num_keypoints)["kp_heat"])
        if self.ratio is None:
            return heat
        scale = STRIDE * self.ratio
        simcc_x = F.interpolate(heat.amax(2), scale_factor=scale, mode="linear")
        simcc_y = F.interpolate(heat.amax(3), scale_factor=scale, mode="linear")
        return simcc_x, simcc_y
