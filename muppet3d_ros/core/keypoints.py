"""Skeletons as data: keypoint names and order, edges, mirror pairs, anchors, head and size.

A :class:`Skeleton` is read from a YAML file (:func:`load_skeleton`), so a lab
brings a new species without a code change. The files shipped with the package
(``muppet3d_ros/skeletons/*.yaml``: ``pigeon``, ``mouse``, ``fly``, ``human``)
are found by name; any other path is read as it is. The schema::

    name: mouse
    description: free text, with the source of the layout
    keypoints: [nose, ear_left, ...]       # the declared order of every array
    edges: [[nose, ear_left], ...]         # drawing, and the default bones
    flip_pairs: [[ear_left, ear_right]]    # swapped when an image is mirrored
    rigid_parts: [[nose, ear_left, ear_right]]  # keypoint sets of near-constant shape
    anchor: spine_mid                      # the keypoint that stands for the animal
    head:                                  # optional; a head pose needs front and back
      front: nose                          # the head's forward axis is back -> front
      back: head_centre                    # a name, or a list whose mean is the back point
      left: ear_left                       # optional pair that fixes the roll
      right: ear_right
    size:
      body_length_m: 0.1                   # typical largest distance between keypoints
      min_body_m: 0.03                     # an animal is never smaller than this ...
      max_body_m: 0.25                     # ... nor larger (wrong cross-view pairings are)
    motion:                                # optional
      accel_std: 10.0                      # keypoints' typical acceleration (m/s^2) for the
                                           # 3D filter; default: a pigeon's 30 times the scale

:data:`PIGEON` (3D-POP's 9 keypoints) is the default skeleton. The module-level
names (:data:`KEYPOINT_NAMES`, :data:`BOTTOM_KEEL`, ...) are the pigeon's, for
the pigeon simulator and 3D-POP readers, which are pigeon-specific by nature.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import cache
from itertools import combinations
from pathlib import Path
from typing import Any

import numpy as np
import yaml

#: Body length (beak to tail) of a pigeon, the animal the distance gates of
#: the fusion were tuned on; :attr:`Skeleton.scale` is relative to it.
REFERENCE_BODY_LENGTH_M = 0.3


class SkeletonError(ValueError):
    """A skeleton file or a keypoint order that does not fit; the text says what and where."""


@dataclass(frozen=True)
class HeadKeypoints:
    """Indices of the keypoints that define a head pose (``left``/``right`` may be None).

    ``back`` holds one or more keypoints; their mean is the back of the head.
    """

    front: int
    back: tuple[int, ...]
    left: int | None = None
    right: int | None = None

    @property
    def indices(self) -> tuple[int, ...]:
        """Every head keypoint, each once, front first."""
        out = [self.front, *self.back, self.left, self.right]
        return tuple(dict.fromkeys(i for i in out if i is not None))


@dataclass(frozen=True)
class Skeleton:
    """The keypoint layout of one kind of animal (see the module docstring for the file)."""

    name: str
    keypoints: tuple[str, ...]
    edges: tuple[tuple[int, int], ...] = ()
    flip_pairs: tuple[tuple[int, int], ...] = ()
    rigid_parts: tuple[tuple[int, ...], ...] = ()
    anchor: int = 0
    head: HeadKeypoints | None = None
    body_length_m: float = REFERENCE_BODY_LENGTH_M
    min_body_m: float = 0.08
    max_body_m: float = 0.6
    accel_std: float | None = None
    description: str = ""
    source: str = field(default="", compare=False)

    def __post_init__(self) -> None:
        where = self.source or self.name
        if not self.keypoints:
            raise SkeletonError(f"skeleton {where}: 'keypoints' is empty; list the keypoint names")
        dupes = sorted({n for n in self.keypoints if self.keypoints.count(n) > 1})
        if dupes:
            raise SkeletonError(f"skeleton {where}: keypoint names {dupes} appear twice")
        k = len(self.keypoints)
        used = [i for pair in (*self.edges, *self.flip_pairs) for i in pair]
        used += [i for part in self.rigid_parts for i in part] + [self.anchor]
        used += list(self.head.indices) if self.head else []
        if any(not 0 <= i < k for i in used):
            raise SkeletonError(f"skeleton {where}: an index lies outside its {k} keypoints")
        if self.accel_std is not None and not self.accel_std > 0:
            raise SkeletonError(f"skeleton {where}: motion.accel_std must be > 0")
        if not 0 < self.min_body_m <= self.body_length_m <= self.max_body_m:
            raise SkeletonError(
                f"skeleton {where}: size must satisfy 0 < min_body_m <= body_length_m <= "
                f"max_body_m, got {self.min_body_m}, {self.body_length_m}, {self.max_body_m}"
            )

    @property
    def num_keypoints(self) -> int:
        return len(self.keypoints)

    @property
    def index(self) -> dict[str, int]:
        return {n: i for i, n in enumerate(self.keypoints)}

    @property
    def scale(self) -> float:
        """Body length relative to a pigeon's: the factor on the fusion's distance gates."""
        return self.body_length_m / REFERENCE_BODY_LENGTH_M

    @property
    def flip_index(self) -> tuple[int, ...]:
        """``keypoints[:, flip_index]`` relabels an animal seen in a mirrored image."""
        index = list(range(self.num_keypoints))
        for a, b in self.flip_pairs:
            index[a], index[b] = b, a
        return tuple(index)

    @property
    def bones(self) -> np.ndarray:
        """``(B, 2)``: every pair of keypoints of one rigid part (empty without parts)."""
        pairs = [pair for part in self.rigid_parts for pair in combinations(part, 2)]
        return np.array(pairs, dtype=np.intp).reshape(-1, 2)

    def require(self, name: str, what: str) -> int:
        """The index of keypoint ``name``, or a :class:`SkeletonError` saying ``what`` needs it."""
        if name not in self.keypoints:
            raise SkeletonError(
                f"{what}: keypoint {name!r} is not in skeleton {self.name!r} "
                f"({list(self.keypoints)})"
            )
        return self.keypoints.index(name)

    def reorder_index(self, source_order: Sequence[str]) -> np.ndarray:
        """Indices ``idx`` such that ``source[..., idx, :]`` is in this skeleton's order.

        Raises :class:`SkeletonError` naming the missing or unknown keypoints when
        ``source_order`` is not a permutation of :attr:`keypoints`.
        """
        source = list(source_order)
        missing = [n for n in self.keypoints if n not in source]
        unknown = [n for n in source if n not in self.keypoints]
        if missing or unknown or len(source) != self.num_keypoints:
            raise SkeletonError(
                f"keypoint order {source} is not a permutation of skeleton {self.name!r} "
                f"{list(self.keypoints)} (missing: {missing}, unknown: {unknown}); give the "
                "nodes the skeleton file the model was trained with (parameter 'skeleton')"
            )
        return np.array([source.index(n) for n in self.keypoints], dtype=np.intp)

    def reorder(self, keypoints: np.ndarray, source_order: Sequence[str]) -> np.ndarray:
        """``keypoints`` (``(..., K, D)``) reordered from ``source_order`` to this skeleton's."""
        return keypoints[..., self.reorder_index(source_order), :]

    def to_dict(self) -> dict[str, Any]:
        """The file form (names, not indices); :func:`skeleton_from_dict` reads it back."""
        n = self.keypoints
        out: dict[str, Any] = {
            "name": self.name,
            "description": self.description,
            "keypoints": list(n),
            "edges": [[n[a], n[b]] for a, b in self.edges],
            "flip_pairs": [[n[a], n[b]] for a, b in self.flip_pairs],
            "rigid_parts": [[n[i] for i in part] for part in self.rigid_parts],
            "anchor": n[self.anchor],
            "size": {
                "body_length_m": self.body_length_m,
                "min_body_m": self.min_body_m,
                "max_body_m": self.max_body_m,
            },
        }
        if self.accel_std is not None:
            out["motion"] = {"accel_std": self.accel_std}
        if self.head is not None:
            h = self.head
            head: dict[str, Any] = {"front": n[h.front], "back": [n[i] for i in h.back]}
            sides = (("left", h.left), ("right", h.right))
            head.update({k: n[i] for k, i in sides if i is not None})
            out["head"] = head
        return out


def skeleton_from_dict(data: Mapping[str, Any], source: str = "") -> Skeleton:
    """A :class:`Skeleton` from the file form; errors name ``source`` and the field."""
    where = source or str(data.get("name", "?"))
    if not isinstance(data, Mapping) or "keypoints" not in data:
        raise SkeletonError(f"skeleton {where}: no 'keypoints' list (see muppet3d_ros/skeletons/)")
    names = tuple(str(x) for x in data["keypoints"])
    index = {n: i for i, n in enumerate(names)}

    def idx(name: Any, field_name: str) -> int:
        if str(name) not in index:
            raise SkeletonError(
                f"skeleton {where}: {field_name} names {name!r}, which is not one of its keypoints"
            )
        return index[str(name)]

    def pairs(key: str) -> tuple[tuple[int, int], ...]:
        out = []
        for pair in data.get(key) or ():
            if len(pair) != 2:
                raise SkeletonError(f"skeleton {where}: {key} entry {pair!r} is not a pair")
            out.append((idx(pair[0], key), idx(pair[1], key)))
        return tuple(out)

    head = None
    if data.get("head"):
        h = data["head"]
        back = h["back"] if isinstance(h["back"], list) else [h["back"]]
        head = HeadKeypoints(
            idx(h["front"], "head.front"),
            tuple(idx(b, "head.back") for b in back),
            idx(h["left"], "head.left") if h.get("left") else None,
            idx(h["right"], "head.right") if h.get("right") else None,
        )
    size = data.get("size") or {}
    motion = data.get("motion") or {}
    return Skeleton(
        name=str(data.get("name", Path(source).stem if source else "custom")),
        keypoints=names,
        edges=pairs("edges"),
        flip_pairs=pairs("flip_pairs"),
        rigid_parts=tuple(
            tuple(idx(n, "rigid_parts") for n in part) for part in data.get("rigid_parts") or ()
        ),
        anchor=idx(data["anchor"], "anchor") if "anchor" in data else 0,
        head=head,
        body_length_m=float(size.get("body_length_m", REFERENCE_BODY_LENGTH_M)),
        min_body_m=float(size.get("min_body_m", 0.08)),
        max_body_m=float(size.get("max_body_m", 0.6)),
        accel_std=float(motion["accel_std"]) if "accel_std" in motion else None,
        description=str(data.get("description", "")),
        source=source,
    )


# Beside this package's modules, not through importlib.resources: the package
# spans two directories (the generated interfaces live in another), and
# resources would look in the first one only.
SKELETON_DIR = Path(__file__).resolve().parents[1] / "skeletons"


def shipped_skeletons() -> list[str]:
    """Names of the skeleton files shipped with the package."""
    return sorted(p.stem for p in SKELETON_DIR.glob("*.yaml"))


def shipped_skeleton_with(names: Sequence[str]) -> Skeleton | None:
    """The shipped skeleton whose keypoints are exactly ``names`` (in any order), or None."""
    for name in shipped_skeletons():
        if sorted(load_skeleton(name).keypoints) == sorted(names):
            return load_skeleton(name)
    return None


@cache
def load_skeleton(name_or_path: str | Path = "pigeon") -> Skeleton:
    """A shipped skeleton by name (``"mouse"``) or a skeleton YAML file by path."""
    text = str(name_or_path)
    if text in shipped_skeletons():
        path = SKELETON_DIR / f"{text}.yaml"
        return skeleton_from_dict(yaml.safe_load(path.read_text()), f"{text}.yaml")
    file = Path(text).expanduser()
    if not file.is_file():
        raise SkeletonError(
            f"skeleton {text!r} is neither a shipped one ({shipped_skeletons()}) nor a file; "
            "give a name or the path of a skeleton YAML (see muppet3d_ros/skeletons/pigeon.yaml)"
        )
    try:
        data = yaml.safe_load(file.read_text())
    except yaml.YAMLError as exc:
        raise SkeletonError(f"skeleton file {file}: not valid YAML ({exc})") from exc
    return skeleton_from_dict(data or {}, str(file))


#: The default skeleton: the 3D-POP pigeon.
PIGEON = load_skeleton("pigeon")

KEYPOINT_NAMES: tuple[str, ...] = PIGEON.keypoints
NUM_KEYPOINTS = PIGEON.num_keypoints
INDEX = PIGEON.index
BEAK = INDEX["hd_beak"]
NOSE = INDEX["hd_nose"]
LEFT_EYE = INDEX["hd_leftEye"]
RIGHT_EYE = INDEX["hd_rightEye"]
BOTTOM_KEEL = INDEX["bp_bottomKeel"]
TAIL = INDEX["bp_tail"]
FLIP_PAIRS = PIGEON.flip_pairs
FLIP_INDEX = PIGEON.flip_index
SKELETON = PIGEON.edges

# Order used by the upstream 3D-MuPPET KeypointRCNN checkpoints.
UPSTREAM_KEYPOINTRCNN_ORDER: tuple[str, ...] = (
    "hd_beak",
    "hd_leftEye",
    "hd_rightEye",
    "hd_nose",
    "bp_leftShoulder",
    "bp_rightShoulder",
    "bp_topKeel",
    "bp_bottomKeel",
    "bp_tail",
)


def reorder_index(source_order: Sequence[str], skeleton: Skeleton = PIGEON) -> np.ndarray:
    """:meth:`Skeleton.reorder_index` of ``skeleton`` (the pigeon by default)."""
    return skeleton.reorder_index(source_order)


def reorder(
    keypoints: np.ndarray, source_order: Sequence[str], skeleton: Skeleton = PIGEON
) -> np.ndarray:
    """:meth:`Skeleton.reorder` of ``skeleton`` (the pigeon by default)."""
    return skeleton.reorder(keypoints, source_order)
