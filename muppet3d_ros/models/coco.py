"""COCO-keypoints annotations: reading them for training; writing simulator and 3D-POP truth.

The format labs export from annotation tools: ``images`` (``id``,
``file_name``, ``width``, ``height``), ``annotations`` (``image_id``, ``bbox``
``[x, y, w, h]``, ``keypoints`` ``[x, y, v] * K`` with v = 0 unlabelled,
1 labelled but occluded, 2 visible), one category whose ``keypoints`` list
names the keypoint order (mapped to the skeleton's order here) and whose
``skeleton`` lists its edges (1-based keypoint numbers).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import cv2
import numpy as np

from ..core.keypoints import PIGEON, Skeleton, SkeletonError, skeleton_from_dict

if TYPE_CHECKING:
    from ..eval.pop3d import Pop3DSequence


@dataclass
class CocoImage:
    """One annotated image: its path and its animals (keypoints in the skeleton's order)."""

    path: Path
    boxes: np.ndarray  # (N, 4) x1, y1, x2, y2 pixels
    keypoints: np.ndarray  # (N, K, 3) x, y, v (COCO visibility)

    def read(self) -> np.ndarray:
        """The image, BGR (``ValueError`` naming the file where it cannot be read)."""
        return read_image(self.path)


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


def _read_coco(data: str | Path) -> tuple[Path, dict, dict]:
    """The annotation file, its JSON and its keypoint category; ``ValueError`` where it
    is not a COCO keypoints file."""
    path = find_annotation_file(data)
    with open(path, encoding="utf-8") as f:
        coco = json.load(f)
    for key in ("images", "annotations", "categories"):
        if key not in coco:
            raise ValueError(f"{path}: no {key!r} list; this is not a COCO keypoints file")
    cats = [c for c in coco["categories"] if c.get("keypoints")]
    if len(cats) != 1:
        raise ValueError(f"{path}: expected one category with a 'keypoints' list, got {len(cats)}")
    return path, coco, cats[0]


def coco_skeleton(data: str | Path) -> Skeleton:
    """The skeleton a COCO file declares: its category's name, keypoints and edges.

    Left/right pairs, parts and sizes are not part of COCO; the result has no
    ``flip_pairs`` (give a skeleton file for a flip-augmented training).
    """
    path, _, cat = _read_coco(data)
    names = [str(n) for n in cat["keypoints"]]
    try:
        edges = [[names[a - 1], names[b - 1]] for a, b in cat.get("skeleton") or ()]
    except (IndexError, TypeError, ValueError) as exc:
        raise ValueError(
            f"{path}: category 'skeleton' {cat.get('skeleton')!r} is not a list of 1-based "
            f"pairs of its {len(names)} keypoints"
        ) from exc
    name = str(cat.get("name") or path.stem)
    return skeleton_from_dict({"name": name, "keypoints": names, "edges": edges}, str(path))


def load_coco(data: str | Path, skeleton: Skeleton = PIGEON) -> list[CocoImage]:
    """All images of a COCO-keypoints data set, with boxes and keypoints in ``skeleton``'s
    order.

    Image paths are resolved relative to the JSON's folder, then its ``images/``.
    Raises ``ValueError`` with the file and field when the JSON does not fit, and
    :class:`~muppet3d_ros.core.keypoints.SkeletonError` when its keypoint names are
    not the skeleton's.
    """
    path, coco, cat = _read_coco(data)
    try:
        order = skeleton.reorder_index(cat["keypoints"])
    except SkeletonError as exc:
        raise SkeletonError(f"{path}: {exc}") from exc
    k = len(cat["keypoints"])
    cat_id = cat["id"]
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
        kps = np.array([a["keypoints"] for a in anns], np.float64).reshape(-1, k, 3)
        out.append(CocoImage(p, boxes, kps[:, order, :]))
    return out


Record = tuple[str, int, int, np.ndarray, np.ndarray]


def write_coco(images: list[Record], path: str | Path, skeleton: Skeleton = PIGEON) -> None:
    """Write ``(file_name, width, height, boxes (N,4) x1y1x2y2, keypoints (N,K,3) x,y,v)``
    records, keypoints in ``skeleton``'s order, as a COCO-keypoints JSON whose one category
    is the skeleton (its name, keypoint names and edges)."""
    coco_images, anns = [], []
    for image_id, (name, w, h, boxes, kps) in enumerate(images, start=1):
        coco_images.append({"id": image_id, "file_name": name, "width": int(w), "height": int(h)})
        for box, kp in zip(boxes, kps, strict=True):
            if len(kp) != skeleton.num_keypoints:
                raise SkeletonError(
                    f"{name}: an animal with {len(kp)} keypoints, but skeleton "
                    f"{skeleton.name!r} has {skeleton.num_keypoints}"
                )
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
                "name": skeleton.name,
                "supercategory": "animal",
                "keypoints": list(skeleton.keypoints),
                "skeleton": [[a + 1, b + 1] for a, b in skeleton.edges],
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


def export_coco(seq: object, out_dir: str | Path, every: int = 1, prefix: str = "") -> list[Record]:
    """Render every ``every``-th frame of a simulated sequence into ``out_dir/images``.

    Returns the COCO records (see :func:`write_coco`) with the simulator's
    visibility as COCO v (0 outside the image, 1 occluded, 2 visible); frames
    of a camera in dropout are skipped.
    """
    from ..sim.render import Renderer

    images_dir = Path(out_dir) / "images"
    images_dir.mkdir(parents=True, exist_ok=True)
    renderer = Renderer(seq.rig, len(seq.ids), seed=seq.scenario.seed)
    records: list[Record] = []
    for t in range(0, seq.n_frames, every):
        for cam, camera in enumerate(seq.rig):
            if not seq.camera_active[t, cam]:
                continue
            keep = np.isfinite(seq.boxes[t, cam, :, 0])
            kp = np.concatenate(
                [seq.keypoints2d[t, cam, keep], seq.visibility[t, cam, keep, :, None]], axis=-1
            )
            name = f"{prefix}{camera.name}_{t:05d}.jpg"
            cv2.imwrite(
                str(images_dir / name), renderer.render(seq, t, cam), [cv2.IMWRITE_JPEG_QUALITY, 92]
            )
            records.append((name, camera.width, camera.height, seq.boxes[t, cam, keep], kp))
    return records


def export_pop3d(seq: Pop3DSequence, out_dir: str | Path, every: int = 1) -> list[Record]:
    """Write every ``every``-th annotated frame of a 3D-POP sequence or split, every camera,
    into ``out_dir/images`` (JPEG, quality 95); returns the COCO records.

    Animals are those with a box, keypoints visible (v = 2) wherever annotated.
    """
    images_dir = Path(out_dir) / "images"
    images_dir.mkdir(parents=True, exist_ok=True)
    records: list[Record] = []
    for camera, frame, image, boxes, keypoints in seq.iter_annotated(every):
        name = f"{seq.trial}_{camera}_{frame:06d}.jpg"
        cv2.imwrite(str(images_dir / name), image, [cv2.IMWRITE_JPEG_QUALITY, 95])
        records.append((name, image.shape[1], image.shape[0], boxes, keypoints))
    return records


def export_sim(
    out_dir: str | Path,
    seeds: range,
    animals: range,
    duration_s: float = 2.0,
    every: int = 5,
    log: object = print,
) -> int:
    """Simulate one scene per seed (birds cycling through ``animals``), render and write
    ``out_dir/annotations.json``; returns the number of images."""
    from ..sim.scenario import Scenario
    from ..sim.sequence import generate

    records: list[Record] = []
    for seed in seeds:
        n = animals[seed % len(animals)]
        seq = generate(Scenario(n_animals=n, duration_s=duration_s, seed=seed))
        records += export_coco(seq, out_dir, every, prefix=f"s{seed:03d}_")
        log(f"seed {seed}: {n} birds, {len(records)} images so far")  # type: ignore[operator]
    write_coco(records, Path(out_dir) / "annotations.json")
    return len(records)
