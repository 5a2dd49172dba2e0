"""COCO-keypoints annotations: reading them for training, and writing simulator ground truth.

The format labs export from annotation tools: ``images`` (``id``,
``file_name``, ``width``, ``height``), ``annotations`` (``image_id``, ``bbox``
``[x, y, w, h]``, ``keypoints`` ``[x, y, v] * K`` with v = 0 unlabelled,
1 labelled but occluded, 2 visible), one category whose ``keypoints`` list
names the keypoint order (mapped to the canonical order here).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from ..core.keypoints import KEYPOINT_NAMES, NUM_KEYPOINTS, SKELETON, reorder_index


@dataclass
class CocoImage:
    """One annotated image: its path and its animals (canonical keypoint order)."""

    path: Path
    boxes: np.ndarray  # (N, 4) x1, y1, x2, y2 pixels
    keypoints: np.ndarray  # (N, K, 3) x, y, v (COCO visibility)


def find_annotation_file(data: str | Path) -> Path:
    """``data`` if it is a JSON file, else the single ``*.json`` in it or its ``annotations/``."""
    data = Path(data)
    if data.is_file():
        return data
    if not data.is_dir():
        raise FileNotFoundError(
            f"training data {str(data)!r} does not exist; pass a COCO keypoints JSON file "
            "or a folder that holds one (with its images)"
        )
    candidates = sorted(data.glob("*.json")) or sorted((data / "annotations").glob("*.json"))
    if len(candidates) != 1:
        raise FileNotFoundError(
            f"folder {str(data)!r} must hold exactly one COCO JSON (found "
            f"{[c.name for c in candidates]}); pass the JSON file itself"
        )
    return candidates[0]


def load_coco(data: str | Path) -> list[CocoImage]:
    """All images of a COCO-keypoints data set, with boxes and canonical-order keypoints.

    Image paths are resolved relative to the JSON's folder, then its ``images/``.
    Raises ``ValueError`` with the file and field when the JSON does not fit.
    """
    path = find_annotation_file(data)
    with open(path, encoding="utf-8") as f:
        coco = json.load(f)
    for key in ("images", "annotations", "categories"):
        if key not in coco:
            raise ValueError(f"{path}: no {key!r} list; this is not a COCO keypoints file")
    cats = [c for c in coco["categories"] if c.get("keypoints")]
    if len(cats) != 1:
        raise ValueError(f"{path}: expected one category with a 'keypoints' list, got {len(cats)}")
    order = reorder_index(cats[0]["keypoints"])
    cat_id = cats[0]["id"]
    per_image: dict[int, list[dict]] = {im["id"]: [] for im in coco["images"]}
    for ann in coco["annotations"]:
        if ann.get("category_id", cat_id) == cat_id and ann["image_id"] in per_image:
            per_image[ann["image_id"]].append(ann)
    out = []
    for im in coco["images"]:
        p = path.parent / im["file_name"]
        if not p.exists():
            p = path.parent / "images" / im["file_name"]
        anns = per_image[im["id"]]
        boxes = np.array([a["bbox"] for a in anns], np.float64).reshape(-1, 4)
        boxes[:, 2:] += boxes[:, :2]
        kps = np.array([a["keypoints"] for a in anns], np.float64).reshape(-1, NUM_KEYPOINTS, 3)
        out.append(CocoImage(p, boxes, kps[:, order, :]))
    return out


Record = tuple[str, int, int, np.ndarray, np.ndarray]


def write_coco(images: list[Record], path: str | Path) -> None:
    """Write ``(file_name, width, height, boxes (N,4) x1y1x2y2, keypoints (N,K,3) x,y,v)``
    records as a COCO-keypoints JSON in canonical keypoint order."""
    coco_images, anns = [], []
    for image_id, (name, w, h, boxes, kps) in enumerate(images, start=1):
        coco_images.append({"id": image_id, "file_name": name, "width": int(w), "height": int(h)})
        for box, kp in zip(boxes, kps, strict=True):
            kp = np.where(np.isfinite(kp), kp, 0.0)
            kp[kp[:, 2] == 0, :2] = 0.0
            anns.append(
                {
                    "id": len(anns) + 1,
                    "image_id": image_id,
                    "category_id": 1,
                    "bbox": [
                        float(box[0]),
                        float(box[1]),
                        float(box[2] - box[0]),
                        float(box[3] - box[1]),
                    ],
                    "area": float((box[2] - box[0]) * (box[3] - box[1])),
                    "iscrowd": 0,
                    "num_keypoints": int((kp[:, 2] > 0).sum()),
                    "keypoints": [round(float(v), 3) for v in kp.ravel()],
                }
            )
    coco = {
        "images": coco_images,
        "annotations": anns,
        "categories": [
            {
                "id": 1,
                "name": "pigeon",
                "supercategory": "animal",
                "keypoints": list(KEYPOINT_NAMES),
                "skeleton": [[a + 1, b + 1] for a, b in SKELETON],
            }
        ],
    }
    Path(path).write_text(json.dumps(coco), encoding="utf-8")


def read_image(path: Path) -> np.ndarray:
    """A BGR image, or ``ValueError`` naming the file."""
    image = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if image is None:
        raise ValueError(f"image {str(path)!r} is missing or not readable by OpenCV")
    return image
