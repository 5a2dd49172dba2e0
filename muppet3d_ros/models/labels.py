"""Labelled images for training and scoring, from either format labs bring: SLEAP or COCO.

``.slp`` files are read by :mod:`.sleap_labels` (sleap-io), anything else as
COCO keypoints by :mod:`.coco`. Either way the result is a list of
:class:`LabeledImage` in the order the labels give (video frame order for
SLEAP), keypoints in the skeleton's order.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Protocol

import numpy as np

from ..core.keypoints import Skeleton, load_skeleton, shipped_skeletons


class LabeledImage(Protocol):
    """An image that can be read, with its animals' boxes and keypoints."""

    boxes: np.ndarray  # (N, 4) x1, y1, x2, y2 pixels
    keypoints: np.ndarray  # (N, K, 3) x, y, v (COCO visibility), the skeleton's order

    def read(self) -> np.ndarray:
        """The image, BGR ``uint8``."""
        ...


def is_slp(path: str | Path) -> bool:
    return Path(path).suffix.lower() == ".slp"


def skeleton_from_labels(path: str | Path) -> Skeleton:
    """The skeleton the labels at ``path`` declare (SLEAP's nodes, edges and symmetries, or
    the COCO category's keypoints and edges)."""
    if is_slp(path):
        from .sleap_labels import load_slp, slp_skeleton

        return slp_skeleton(load_slp(path), str(path))
    from .coco import coco_skeleton

    return coco_skeleton(path)


def default_skeleton(path: str | Path) -> Skeleton:
    """The shipped skeleton of the labels' skeleton name where it has the same keypoints
    (the simulator's COCO files name ``pigeon``), else :func:`skeleton_from_labels`.

    A shipped file carries what label formats do not: left/right pairs (COCO), parts,
    head and size.
    """
    declared = skeleton_from_labels(path)
    if declared.name in shipped_skeletons():
        shipped = load_skeleton(declared.name)
        if set(shipped.keypoints) == set(declared.keypoints):
            return shipped
    return declared


def load_labels(
    path: str | Path, skeleton: Skeleton | None = None
) -> tuple[Sequence[LabeledImage], Skeleton]:
    """The labelled images at ``path`` and the skeleton their keypoints are in: ``skeleton``
    (its names must be the labels' in any order), else :func:`default_skeleton`."""
    skeleton = skeleton or default_skeleton(path)
    if is_slp(path):
        from .sleap_labels import read_slp

        return read_slp(path, skeleton).frames, skeleton
    from .coco import load_coco

    return load_coco(path, skeleton), skeleton


def split_held_out(
    images: Sequence[LabeledImage], test_fraction: float
) -> tuple[Sequence[LabeledImage], Sequence[LabeledImage]]:
    """The first ``1 - test_fraction`` of the images for training, the rest held out.

    By order, not at random: neighbouring video frames are near copies, so a random
    split would score the model on frames it has practically seen.
    """
    if not 0 <= test_fraction < 1:
        raise ValueError(f"test fraction {test_fraction} must be in [0, 1)")
    n_test = round(len(images) * test_fraction)
    return images[: len(images) - n_test], images[len(images) - n_test :]


def scored_part(images: Sequence[LabeledImage], test_fraction: float) -> Sequence[LabeledImage]:
    """The images a model is scored on: the held-out last ``test_fraction`` (see
    :func:`split_held_out`), or all of them where it is 0 (labels not trained on at all)."""
    return split_held_out(images, test_fraction)[1] if test_fraction else images
