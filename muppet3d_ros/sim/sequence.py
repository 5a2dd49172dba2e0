"""Generate a simulated multi-camera recording with full ground truth.

>>> from muppet3d_ros.sim.scenario import Scenario
>>> from muppet3d_ros.sim.sequence import generate
>>> seq = generate(Scenario(n_animals=3, duration_s=1.0))
>>> seq.poses3d.shape, seq.keypoints2d.shape
((30, 3, 9, 3), (30, 4, 3, 9, 2))

:class:`SimSequence` fields (T frames, C cameras, A animals, 9 keypoints in the
canonical order of :mod:`muppet3d_ros.core.keypoints`):

- ``rig``: the :class:`~muppet3d_ros.core.camera.Rig` (``cam0..``).
- ``stamps_ns`` ``(T,)`` int64: nominal frame stamps (the instant of the 3D
  ground truth); ``shutter_ns`` ``(T, C)`` int64: the instant each camera
  images, the nominal stamp plus its shutter offset (equal to ``stamps_ns``
  unless ``shutter_offsets_s`` is set); ``camera_stamps_ns`` ``(T, C)`` int64:
  the header stamp each camera puts on its frame, the shutter instant plus
  stamp jitter (``stamp_jitter_s``).
- ``ids`` ``(A,)`` int64 animal ids ``1..A``; ``present`` ``(T, A)`` bool.
- ``poses3d`` ``(T, A, 9, 3)`` metres, world frame, NaN where absent.
- ``keypoints2d`` ``(T, C, A, 9, 2)``: ``rig[c].project`` of the 3D pose at
  camera ``c``'s shutter instant (``poses3d`` where the shutter is on the
  nominal instant), with lens distortion; NaN where absent or behind the
  camera, *not* cut at the image border (use ``visibility``). Visibility,
  boxes, images and simulated detections of a view are of that instant too.
- ``visibility`` ``(T, C, A, 9)`` uint8: 0 outside the image / behind the
  camera / absent, 1 occluded (by another bird or the bird's own body), 2 visible.
- ``boxes`` ``(T, C, A, 4)`` x1, y1, x2, y2 pixels: the box around the
  keypoints inside the image, grown by :data:`BOX_MARGIN` of its size on each
  side (at least 2 px) and clipped to the image (the 3D-POP rule); NaN when no
  keypoint of the animal is inside the image.
- ``camera_active`` ``(T, C)`` bool: false during a camera dropout (that
  camera delivers no image and no detections).
- ``parts``: the birds' ellipsoids (:class:`.body.BirdParts`, leading ``(T, A)``)
  at the nominal instants; ``motion``: the postures they came from;
  ``view_parts``: per camera, the ellipsoids at its shutter instants, which
  :mod:`.render` draws (``parts`` itself for a camera without shutter offset).

:meth:`SimSequence.gt_detections` gives one camera frame's ground truth as
:class:`~muppet3d_ros.core.detections.Detections` (track id = animal id).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from muppet3d_ros.core.camera import Rig
from muppet3d_ros.core.detections import Detections
from muppet3d_ros.sim import body
from muppet3d_ros.sim.motion import Motion, at_frames, simulate
from muppet3d_ros.sim.rig import make_rig
from muppet3d_ros.sim.scenario import Scenario
from muppet3d_ros.sim.visibility import OUTSIDE, VISIBLE, visibility

#: Margin added on each side of a ground-truth box, as a fraction of its width / height.
BOX_MARGIN = 0.1


@dataclass
class SimSequence:
    """A simulated recording; see the module docstring for every field."""

    scenario: Scenario
    rig: Rig
    stamps_ns: np.ndarray
    camera_stamps_ns: np.ndarray
    ids: np.ndarray
    present: np.ndarray
    poses3d: np.ndarray
    keypoints2d: np.ndarray
    visibility: np.ndarray
    boxes: np.ndarray
    camera_active: np.ndarray
    parts: body.BirdParts
    motion: Motion
    shutter_ns: np.ndarray
    view_parts: list[body.BirdParts]

    @property
    def n_frames(self) -> int:
        return len(self.stamps_ns)

    @property
    def times_s(self) -> np.ndarray:
        """``(T,)`` seconds since the first frame."""
        return np.arange(self.n_frames) / self.scenario.fps

    def gt_detections(self, t: int, cam: int) -> Detections:
        """Ground truth of frame ``t`` in camera ``cam``: animals with a box in the view.

        Keypoint confidence is 1 where visible, 0 where occluded; x, y are NaN
        where the keypoint is outside the image. Score 1, confirmed, track id =
        animal id.
        """
        camera = self.rig[cam]
        keep = np.isfinite(self.boxes[t, cam, :, 0])
        vis = self.visibility[t, cam, keep]
        xy = np.where((vis != OUTSIDE)[..., None], self.keypoints2d[t, cam, keep], np.nan)
        kp = np.concatenate([xy, (vis == VISIBLE)[..., None].astype(np.float64)], axis=-1)
        return Detections(
            self.boxes[t, cam, keep],
            np.ones(keep.sum()),
            kp,
            self.ids[keep],
            np.ones(keep.sum(), dtype=bool),
            stamp_ns=int(self.camera_stamps_ns[t, cam]),
            camera=camera.name,
            frame_id=camera.frame_id,
            image_size=(camera.width, camera.height),
        )


def boxes_from_keypoints(
    keypoints2d: np.ndarray, in_view: np.ndarray, width: int, height: int
) -> np.ndarray:
    """3D-POP-style boxes ``(..., 4)`` around the keypoints flagged ``in_view`` (``(..., 9)``)."""
    xy = np.where(in_view[..., None], keypoints2d, np.nan)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN rows: animal not in view
        lo = np.nanmin(xy, axis=-2)
        hi = np.nanmax(xy, axis=-2)
    margin = np.maximum(BOX_MARGIN * (hi - lo), 2.0)
    lo = np.clip(lo - margin, 0, [width, height])
    hi = np.clip(hi + margin, 0, [width, height])
    return np.concatenate([lo, hi], axis=-1)


def _window_mask(times: np.ndarray, t0: float, t1: float) -> np.ndarray:
    return (times >= t0) & (times < t1)


def generate(scenario: Scenario) -> SimSequence:
    """Simulate ``scenario``: motion, 3D and 2D ground truth, visibility, boxes, dropouts.

    Deterministic: the same scenario gives identical arrays.
    """
    sc = scenario
    T, A, C = sc.n_frames, sc.n_animals, sc.n_cameras
    rig = make_rig(C, sc.width, sc.height, sc.seed)
    times = np.arange(T) / sc.fps
    ids = np.arange(1, A + 1, dtype=np.int64)
    present = np.ones((T, A), dtype=bool)
    for k, animal in enumerate(ids):
        t0, t1 = sc.present_window(int(animal))
        present[:, k] = _window_mask(times, t0, t1)
    for animal, t0, t1 in sc.absences:
        present[:, animal - 1] &= ~_window_mask(times, t0, t1)
    camera_active = np.ones((T, C), dtype=bool)
    for cam, t0, t1 in sc.dropouts:
        camera_active[:, rig.index(cam)] &= ~_window_mask(times, t0, t1)

    motion = simulate(A, T, sc.fps, sc.seed, present, sc.crowding)
    parts, poses3d = _posture(motion, present)
    offsets = np.asarray(sc.shutter_offsets_s or [0.0] * C, dtype=np.float64)

    kp2d = np.empty((T, C, A, 9, 2))
    vis = np.empty((T, C, A, 9), dtype=np.uint8)
    view_parts = []
    for c, camera in enumerate(rig):
        # Each view shows the birds where they are when its own shutter opens.
        view, view_poses = (
            (parts, poses3d)
            if offsets[c] == 0
            else _posture(at_frames(motion, np.arange(T) + offsets[c] * sc.fps), present)
        )
        view_parts.append(view)
        kp2d[:, c] = camera.project(view_poses)
        vis[:, c] = visibility(camera, view_poses, kp2d[:, c], view, present)
    boxes = boxes_from_keypoints(kp2d, vis != OUTSIDE, sc.width, sc.height)

    stamps = sc.start_ns + np.round(times * 1e9).astype(np.int64)
    shutter = stamps[:, None] + np.round(offsets * 1e9).astype(np.int64)[None, :]
    cam_stamps = shutter.copy()
    if sc.stamp_jitter_s > 0:
        rng = np.random.default_rng(np.random.SeedSequence([sc.seed, 0x57A3]))
        cam_stamps = cam_stamps + np.round(rng.normal(0, sc.stamp_jitter_s * 1e9, (T, C))).astype(
            np.int64
        )
    return SimSequence(
        sc,
        rig,
        stamps,
        cam_stamps,
        ids,
        present,
        poses3d,
        kp2d,
        vis,
        boxes,
        camera_active,
        parts,
        motion,
        shutter,
        view_parts,
    )


def _posture(motion: Motion, present: np.ndarray) -> tuple[body.BirdParts, np.ndarray]:
    """Ellipsoids and keypoints ``(T, A, 9, 3)`` (NaN where absent) of ``motion``."""
    scale = np.broadcast_to(motion.scale, present.shape)
    parts = body.build_parts(
        motion.position,
        motion.heading,
        motion.head_center,
        motion.head_yaw,
        motion.head_pitch,
        scale,
    )
    poses3d = body.keypoints(parts)
    poses3d[~present] = np.nan
    return parts, poses3d
