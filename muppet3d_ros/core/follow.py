"""Which animal a stimulus follows, and from which stream: the logic of ``pose_follower``.

A closed-loop stimulus follows one identity (``follow_id``; -1: the lowest
confirmed one, kept until it is gone). :class:`Follower` decides, message by
message, whether an animal may drive the stimulus (:meth:`Follower.usable`:
confirmed by enough views, or coasting only briefly; its head estimated from
keypoints confident enough) and reacts to the identity table's events by
their codes (:class:`~muppet3d_ros.core.identity_events.IdentityEventKind`):

- RESET: every identity ended; what was followed is dropped.
- RETIRED / DISSOLVED of the followed id: it is gone for now; a fixed
  ``follow_id`` waits for it, -1 moves on to another.
- RESTORED of the wanted id: it is back (an animal that reappeared was given
  its retired id); following resumes.
- AMBIGUOUS naming the followed id: the id may now be on another animal; the
  follower stops following it (a stimulus on the wrong animal is worse than
  none) until a later RESTORED of it without ambiguity, or a new ``follow_id``.

:meth:`Follower.prefer_predicted` says whether the predicted stream (the
fusion's poses moved to "now") is fresh enough to use, else the newest pose.
Times are the follower's clock in nanoseconds.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .identity_events import IdentityEventKind

CONFIRMED, TENTATIVE, COASTING = 1, 0, 2  # AnimalPose3D.STATE_*


@dataclass(frozen=True)
class FollowConfig:
    """Limits of :class:`Follower` (SI units).

    Attributes:
        follow_id: identity to follow; -1: the lowest usable one.
        min_views: views a confirmed animal's head keypoints need (the most of theirs).
        min_confidence: mean confidence the head keypoints need.
        max_age_s: longest time since the animal was last triangulated (a coasting
            animal's, or a prediction's age) that still drives the stimulus.
        prediction_timeout_s: a predicted message older than this on arrival of the
            next decision is stale (the stream stopped); the newest pose is used.
    """

    follow_id: int = -1
    min_views: int = 2
    min_confidence: float = 0.3
    max_age_s: float = 0.5
    prediction_timeout_s: float = 0.1

    def __post_init__(self) -> None:
        if self.follow_id < -1:
            raise ValueError(f"follow_id must be >= -1 (-1: any), got {self.follow_id}")
        if self.min_views < 1 or not 0 <= self.min_confidence <= 1:
            raise ValueError(
                f"min_views must be >= 1 and min_confidence in [0, 1]; got {self.min_views} "
                f"and {self.min_confidence}"
            )
        if not (self.max_age_s > 0 and self.prediction_timeout_s > 0):
            raise ValueError(
                f"max_age_s ({self.max_age_s}) and prediction_timeout_s "
                f"({self.prediction_timeout_s}) must be > 0"
            )


@dataclass(frozen=True)
class Candidate:
    """One animal of a poses or predicted message, as far as following it goes."""

    id: int
    state: int
    has_head: bool
    head_views: int  # the most views among the head's keypoints
    head_confidence: float  # mean confidence of the head's keypoints
    age_s: float


class Follower:
    """The followed identity and the decisions around it (see the module docstring)."""

    def __init__(self, config: FollowConfig | None = None) -> None:
        self.config = config or FollowConfig()
        self.current: int | None = None if self.config.follow_id < 0 else self.config.follow_id
        self.ambiguous: set[int] = set()
        self.waiting = False  # the followed id retired: nothing to follow until it is back
        self._predicted_at_ns: int | None = None
        self._predicted_source_ns: int | None = None

    def follow(self, follow_id: int) -> None:
        """A new ``follow_id`` (-1: any); an ambiguity the user resolved is forgotten."""
        self.config = FollowConfig(**{**self.config.__dict__, "follow_id": int(follow_id)})
        self.current = None if follow_id < 0 else int(follow_id)
        self.ambiguous.discard(int(follow_id))
        self.waiting = False

    def usable(self, animal: Candidate) -> bool:
        """Whether ``animal`` may drive the stimulus (its state, views, confidence, age)."""
        cfg = self.config
        if not animal.has_head or animal.id in self.ambiguous or animal.state == TENTATIVE:
            return False
        if animal.state == CONFIRMED and animal.head_views < cfg.min_views:
            return False
        return animal.head_confidence >= cfg.min_confidence and animal.age_s <= cfg.max_age_s

    def choose(self, animals: Sequence[Candidate]) -> Candidate | None:
        """The followed animal among ``animals`` if usable; with -1 a new one if it is gone."""
        by_id = {a.id: a for a in animals}
        if self.current is not None and not self.waiting:
            chosen = by_id.get(self.current)
            if chosen is not None and self.usable(chosen):
                return chosen
            if self.config.follow_id >= 0 or (
                self.current in by_id and self.current not in self.ambiguous
            ):
                return None  # a fixed id, or -1's animal still there but not usable now
        if self.config.follow_id >= 0:
            return None
        usable = sorted(i for i, a in by_id.items() if self.usable(a) and a.state == CONFIRMED)
        self.current, self.waiting = (usable[0], False) if usable else (None, False)
        return by_id[self.current] if usable else None

    def on_event(self, code: int, ids: Sequence[int]) -> str | None:
        """React to one identity-table event; returns what to tell the user, if anything."""
        kind = int(code)
        ids = [int(i) for i in ids]
        wanted = self.current if self.current is not None else self.config.follow_id
        if kind == IdentityEventKind.RESET:
            was, self.current = self.current, None
            self.ambiguous.clear()
            self.waiting = False
            if self.config.follow_id >= 0:
                self.current = self.config.follow_id
            return f"identities reset: stopped following id {was}" if was is not None else None
        if wanted is None or wanted < 0 or wanted not in ids:
            return None
        if kind in (IdentityEventKind.RETIRED, IdentityEventKind.DISSOLVED):
            if self.config.follow_id < 0:
                self.current = None
                return f"id {wanted} retired: following another"
            self.waiting = True
            return f"id {wanted} retired: waiting for it to come back"
        if kind == IdentityEventKind.AMBIGUOUS:
            self.ambiguous.update(ids)
            return (
                f"id {wanted} is ambiguous (it fits as well as ids "
                f"{[i for i in ids if i != wanted]}): not following it until it is restored "
                "unambiguously or follow_id is set again"
            )
        if kind == IdentityEventKind.RESTORED:
            self.ambiguous.discard(wanted)
            self.waiting = False
            self.current = wanted
            return f"id {wanted} is back: following it again"
        return None

    def predicted_arrived(self, now_ns: int, source_stamp_ns: int) -> None:
        """A predicted message arrived at ``now_ns``, predicted from the frame set of its source."""
        self._predicted_at_ns, self._predicted_source_ns = int(now_ns), int(source_stamp_ns)

    def prefer_predicted(self, now_ns: int, newest_pose_ns: int | None) -> bool:
        """Whether the newest predicted message is fresh: recent, and from the newest poses."""
        if self._predicted_at_ns is None or self._predicted_source_ns is None:
            return False
        if now_ns - self._predicted_at_ns > self.config.prediction_timeout_s * 1e9:
            return False
        return newest_pose_ns is None or self._predicted_source_ns >= newest_pose_ns


def head_candidate(
    ident: int,
    state: int,
    has_head: bool,
    head_views: np.ndarray,
    head_confidence: np.ndarray,
    age_s: float,
) -> Candidate:
    """A :class:`Candidate` from the head keypoints' views and confidences."""
    views = int(np.max(head_views, initial=0))
    conf = float(np.mean(head_confidence)) if len(head_confidence) else 0.0
    return Candidate(int(ident), int(state), bool(has_head), views, conf, float(age_s))
