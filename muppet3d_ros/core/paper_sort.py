"""The per-camera tracking of 3D-MuPPET's public code, as its ``paper`` mode is fed.

Upstream (``Evaluation/Eval_KPRCNN.py``, ``Tracking/TrackingInference.py``,
with Bewley's ``sort.py``) keeps the ``N`` best-scored boxes of the detector's
raw output (``N``: the known number of animals; KeypointRCNN's own 0.05 score
floor, no other cut) and gives only those to SORT. :class:`PaperSort` does the
same with these rules of that SORT, which differ from
:class:`~muppet3d_ros.core.sort.Sort`:

- A track is reported only in frames where it was matched (or born) and its
  ``hit_streak`` (consecutive matches) has reached ``min_hits``, or during the
  first ``min_hits`` updates. A miss resets the streak, so a track is withheld
  again for ``min_hits`` frames after every miss.
- A frame without detections is not an update at all (TrackingInference skips
  ``update`` there): tracks neither age nor predict through it.
- The assignment: where every detection and every prediction has at most one
  partner with IoU above the threshold, those pairs; otherwise the
  maximum-total-IoU assignment over all pairs, whose pairs under the threshold
  are then dropped (not excluded beforehand, as ours does).

The output is the top ``N`` detections (the matching uses all of them), each
with its track's ID where upstream's SORT reports that track in this frame,
and in :attr:`~muppet3d_ros.core.detections.Detections.track_boxes` the box
SORT reports for it (the filter's state after this frame's update, what
upstream's ``update`` returns); the matching ties tracks and detections
through those boxes as upstream does (``paper_link`` in
:class:`~muppet3d_ros.core.paper.PaperMatcher`). Detections whose track is
withheld carry :data:`~muppet3d_ros.core.detections.TRACK_ID_NONE` and NaN.
Upstream lists the reported tracks newest first; their IDs increase with
their birth here too, so that order is the descending ID.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment

from .detections import TRACK_ID_NONE, Detections
from .keypoints import PIGEON, Skeleton
from .paper import top_detections
from .sort import CameraTracker, Sort, SortConfig, x_to_boxes

#: torchvision KeypointRCNN's own ``box_score_thresh``: upstream's only score cut.
RAW_SCORE_FLOOR = 0.05


def associate_paper(ious: np.ndarray, threshold: float) -> np.ndarray:
    """SORT's reference assignment: ``(P, 2)`` pairs ``(detection, prediction)``."""
    if min(ious.shape, default=0) == 0:
        return np.zeros((0, 2), dtype=np.intp)
    above = ious > threshold
    if above.sum(1).max() == 1 and above.sum(0).max() == 1:
        return np.argwhere(above)
    rows, cols = linear_sum_assignment(-ious)
    keep = ious[rows, cols] >= threshold
    return np.stack([rows[keep], cols[keep]], axis=1)


class PaperSort(Sort):
    """Upstream's SORT on the top ``num_animals`` detections of each frame (module docstring).

    A :class:`~muppet3d_ros.core.sort.Sort` with upstream's pairing and reporting,
    so a :class:`PaperCameraTracker` runs it behind the same validation and stamp
    checks.
    """

    def __init__(self, num_animals: int, config: SortConfig | None = None) -> None:
        if num_animals < 1:
            raise ValueError(
                f"the paper's tracking keeps the top N detections: N >= 1, not {num_animals}"
            )
        super().__init__(config)
        self.num_animals = num_animals

    def update(self, det: Detections) -> Detections:
        """One frame: the top ``num_animals`` of ``det``, in input order, with track IDs
        and filtered boxes set where upstream's SORT reports the track in this frame
        (``confirmed`` there)."""
        out = det.select(top_detections(det, self.num_animals))
        out.track_ids = np.full(len(out), TRACK_ID_NONE, dtype=np.int64)
        out.confirmed = np.zeros(len(out), dtype=bool)
        out.track_boxes = np.full((len(out), 4), np.nan)
        if not len(out):
            return out
        cfg = self.config
        track_of = self._step(out.boxes, associate_paper)
        warm_up = self.frame_count <= cfg.min_hits
        for d, t in enumerate(track_of):
            track = self._tracks[t]
            if warm_up or track.hit_streak >= cfg.min_hits:
                out.track_ids[d] = track.id
                out.confirmed[d] = True
                out.track_boxes[d] = x_to_boxes(track.kf.x.T)[0]
        self._tracks = [t for t in self._tracks if t.time_since_update <= cfg.max_age]
        return out


class PaperCameraTracker(CameraTracker):
    """:class:`~muppet3d_ros.core.sort.CameraTracker` running :class:`PaperSort`."""

    def __init__(
        self, num_animals: int, config: SortConfig | None = None, skeleton: Skeleton = PIGEON
    ) -> None:
        super().__init__(config, skeleton)
        self.sort = PaperSort(num_animals, config)  # type: ignore[assignment]
