"""A detector noise model: turns ground truth into realistic 2D pose-detector output.

>>> rng = np.random.default_rng(0)
>>> det = noisy_detections(seq, t=0, cam=0, rng=rng)            # one frame
>>> dets = noisy_sequence(seq, DetectionNoise(), seed=0)         # dets[t][c]

What it does to each ground-truth animal in a view (see :class:`DetectionNoise`):

- misses it with probability ``miss_rate`` plus ``occluded_miss_rate`` times
  the fraction of its in-image keypoints that are occluded;
- jitters every keypoint with Gaussian noise whose median error is
  ``median_error_4k_px`` at 3840 px width, scaled to the image width (the
  paper's 2D error), ``occluded_error_factor`` times larger where occluded;
- replaces a keypoint by a gross outlier (anywhere in the box) with
  probability ``outlier_rate``;
- swaps left/right eyes and shoulders with probability ``swap_rate``;
- keypoints outside the image are NaN with confidence 0;
- ``confidence="visibility"`` (default; a pose model's habit): confidence
  falls with the error (``exp(-e^2 / 2 s^2)`` with ``s`` =
  ``confidence_scale`` x the jitter sigma) and is lower where occluded, plus a
  little noise, so a hidden keypoint gets a low confidence but stays placed
  close to the truth;
- ``confidence="error"`` (other detectors): each keypoint draws a quality,
  lower where occluded, that sets both its confidence and its jitter (up to
  ``0.6 + error_mode_spread`` times the sigma at quality 0), and gross outliers
  get a low confidence: a low confidence means a wrong point;
- box corners jitter by ``box_noise`` of the box size; score is high for
  well-visible animals, lower for occluded ones;
- adds Poisson(``false_positives``) spurious detections per image with low
  scores and random keypoints.

Track ids are ``TRACK_ID_NONE`` (detector output, before tracking). Animals
come out in random order. Deterministic from the generator.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from muppet3d_ros.core.detections import Detections
from muppet3d_ros.core.keypoints import FLIP_PAIRS, NUM_KEYPOINTS
from muppet3d_ros.sim.sequence import SimSequence
from muppet3d_ros.sim.visibility import OCCLUDED, OUTSIDE

_RAYLEIGH_MEDIAN = np.sqrt(2 * np.log(2))  # median radius of a unit 2D Gaussian
#: What a detection's keypoint confidence follows (see the module docstring).
CONFIDENCE_MODES = ("visibility", "error")


@dataclass
class DetectionNoise:
    """Parameters of the detector noise model (defaults resemble a trained KeypointRCNN)."""

    median_error_4k_px: float = 5.0
    occluded_error_factor: float = 2.5
    outlier_rate: float = 0.02
    miss_rate: float = 0.01
    occluded_miss_rate: float = 0.3
    false_positives: float = 0.05
    swap_rate: float = 0.01
    box_noise: float = 0.03
    confidence_scale: float = 3.0
    confidence: str = "visibility"
    error_mode_spread: float = 6.0

    def __post_init__(self) -> None:
        if self.confidence not in CONFIDENCE_MODES:
            raise ValueError(
                f"confidence mode {self.confidence!r}; expected one of {CONFIDENCE_MODES}"
            )

    def sigma_px(self, width: int) -> float:
        """Per-axis keypoint jitter sigma at image width ``width``."""
        return self.median_error_4k_px * width / 3840.0 / _RAYLEIGH_MEDIAN


def noisy_detections(
    seq: SimSequence,
    t: int,
    cam: int,
    rng: np.random.Generator,
    noise: DetectionNoise | None = None,
) -> Detections:
    """Simulated detector output for frame ``t`` of camera ``cam`` (empty during a dropout)."""
    noise = DetectionNoise() if noise is None else noise
    camera = seq.rig[cam]
    W, H = camera.width, camera.height
    meta = {
        "stamp_ns": int(seq.camera_stamps_ns[t, cam]),
        "camera": camera.name,
        "frame_id": camera.frame_id,
        "image_size": (W, H),
    }
    if not seq.camera_active[t, cam]:
        return Detections.empty(**meta)

    in_view = np.isfinite(seq.boxes[t, cam, :, 0])
    vis = seq.visibility[t, cam, in_view]  # (N, 9)
    xy = seq.keypoints2d[t, cam, in_view].copy()
    box = seq.boxes[t, cam, in_view].copy()
    n = len(vis)
    inside = vis != OUTSIDE
    occ_frac = (vis == OCCLUDED).sum(1) / np.maximum(inside.sum(1), 1)
    detected = rng.random(n) >= noise.miss_rate + noise.occluded_miss_rate * occ_frac

    if noise.confidence == "error":
        xy_noisy, conf = _error_following(xy, vis, box, rng, noise, W)
    else:
        xy_noisy, conf = _visibility_following(xy, vis, box, rng, noise, W)
    xy_noisy[~inside] = np.nan
    conf[~inside] = 0.0

    size = box[:, 2:] - box[:, :2]
    box_noisy = box + rng.normal(size=box.shape) * noise.box_noise * np.tile(size, 2)
    box_noisy = np.clip(box_noisy, 0, [W, H, W, H])
    score = np.clip(0.97 - 0.4 * occ_frac + rng.normal(0, 0.02, n), 0.05, 1.0)
    kp = np.concatenate([xy_noisy, conf[..., None]], axis=-1)

    n_fp = rng.poisson(noise.false_positives)
    fp_size = rng.uniform(0.03, 0.08, (n_fp, 1)) * W
    fp_lo = rng.uniform(0, 1, (n_fp, 2)) * ([W, H] - fp_size)
    fp_box = np.concatenate([fp_lo, fp_lo + fp_size], axis=1)
    fp_xy = fp_lo[:, None, :] + rng.random((n_fp, NUM_KEYPOINTS, 2)) * fp_size[:, None, :]
    fp_kp = np.concatenate([fp_xy, rng.uniform(0.05, 0.4, (n_fp, NUM_KEYPOINTS, 1))], axis=-1)
    fp_score = rng.uniform(0.1, 0.5, n_fp)

    boxes = np.concatenate([box_noisy[detected], fp_box])
    scores = np.concatenate([score[detected], fp_score])
    kps = np.concatenate([kp[detected], fp_kp])
    order = rng.permutation(len(boxes))
    return Detections(boxes[order], scores[order], kps[order], **meta)


def _jitter_and_swap(
    xy: np.ndarray,
    offset: np.ndarray,
    box: np.ndarray,
    outlier: np.ndarray,
    rng: np.random.Generator,
    noise: DetectionNoise,
) -> np.ndarray:
    """``xy`` moved by ``offset``, gross outliers anywhere in the box, left/right swaps."""
    size = (box[:, 2:] - box[:, :2])[:, None, :]
    gross = box[:, None, :2] + rng.random((len(xy), NUM_KEYPOINTS, 2)) * size - xy
    offset = np.where(outlier[..., None], gross, offset)
    xy_noisy = xy + offset
    swap = rng.random(len(xy)) < noise.swap_rate
    for a, b in FLIP_PAIRS:
        xy_noisy[swap, a], xy_noisy[swap, b] = xy_noisy[swap, b].copy(), xy_noisy[swap, a].copy()
    return xy_noisy


def _visibility_following(
    xy: np.ndarray,
    vis: np.ndarray,
    box: np.ndarray,
    rng: np.random.Generator,
    noise: DetectionNoise,
    W: int,
) -> tuple[np.ndarray, np.ndarray]:
    """Noisy keypoints and confidences that mostly say whether a keypoint is hidden."""
    n = len(xy)
    sigma = noise.sigma_px(W) * np.where(vis == OCCLUDED, noise.occluded_error_factor, 1.0)
    offset = rng.normal(size=(n, NUM_KEYPOINTS, 2)) * sigma[..., None]
    outlier = rng.random((n, NUM_KEYPOINTS)) < noise.outlier_rate
    xy_noisy = _jitter_and_swap(xy, offset, box, outlier, rng, noise)
    err = np.linalg.norm(xy_noisy - xy, axis=-1)
    conf_sigma = noise.confidence_scale * noise.sigma_px(W)
    conf = np.exp(-0.5 * (err / conf_sigma) ** 2) * np.where(vis == OCCLUDED, 0.6, 1.0)
    conf = np.clip(conf + rng.normal(0, 0.05, conf.shape), 0.01, 1.0)
    return xy_noisy, conf


def _error_following(
    xy: np.ndarray,
    vis: np.ndarray,
    box: np.ndarray,
    rng: np.random.Generator,
    noise: DetectionNoise,
    W: int,
) -> tuple[np.ndarray, np.ndarray]:
    """Noisy keypoints and confidences where a low confidence means a large error.

    A quality ``q`` per keypoint (Beta, mean 0.8 visible, 0.44 occluded) is the
    confidence and widens the jitter to ``0.6 + spread (1 - q)^2`` sigmas, so a
    hidden keypoint is both low-confidence and badly placed; gross outliers keep
    only a fraction of their quality.
    """
    n = len(xy)
    occluded = vis == OCCLUDED
    q = np.where(occluded, rng.beta(2.0, 2.5, occluded.shape), rng.beta(6.0, 1.5, vis.shape))
    sigma = noise.sigma_px(W) * (0.6 + noise.error_mode_spread * (1.0 - q) ** 2)
    offset = rng.normal(size=(n, NUM_KEYPOINTS, 2)) * sigma[..., None]
    outlier = rng.random((n, NUM_KEYPOINTS)) < noise.outlier_rate
    q = np.where(outlier, q * rng.uniform(0.05, 0.5, q.shape), q)
    xy_noisy = _jitter_and_swap(xy, offset, box, outlier, rng, noise)
    conf = np.clip(q + rng.normal(0, 0.05, q.shape), 0.01, 1.0)
    return xy_noisy, conf


def frame_rng(seed: int, t: int, cam: int) -> np.random.Generator:
    """The generator :func:`noisy_sequence` uses for frame ``t`` of camera ``cam``."""
    return np.random.default_rng(np.random.SeedSequence([seed, 0xD37, t, cam]))


def noisy_sequence(
    seq: SimSequence, noise: DetectionNoise | None = None, seed: int | None = None
) -> list[list[Detections]]:
    """Detector output for every frame and camera, ``[t][cam]``.

    Each frame has its own generator (:func:`frame_rng`), so any single frame
    can be regenerated alone. ``seed`` defaults to the scenario's seed.
    """
    seed = seq.scenario.seed if seed is None else seed
    return [
        [noisy_detections(seq, t, c, frame_rng(seed, t, c), noise) for c in range(len(seq.rig))]
        for t in range(seq.n_frames)
    ]
