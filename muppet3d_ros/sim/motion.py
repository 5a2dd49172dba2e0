"""Pigeon locomotion on the arena floor: walking, turning, standing, pecking, head bobbing.

Each bird runs a small behaviour machine (walk, stand, peck, turn) with random
dwell times; walking birds bob their heads (thrust-hold cycle locked to the
step rate), pecking birds dip their heads to the floor, heads yaw and pitch a
little all the time. Birds steer away from walls and from neighbours ahead,
and after every step overlapping footprints (:func:`.body.footprint_discs`) are
pushed apart and kept inside the usable floor, so bodies never interpenetrate
and never leave the arena. Absent birds (see :class:`.scenario.Scenario`
``entries``) keep moving but are ignored by the others.

:func:`simulate` returns a :class:`Motion`, the posture of every bird at every
frame; :func:`.body.build_parts` turns it into ellipsoids and keypoints.
Deterministic from the seed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from muppet3d_ros.sim.body import HEAD_REST, footprint_discs, rot_z
from muppet3d_ros.sim.rig import ARENA_HALF

WALK, STAND, PECK, TURN = range(4)
_MEAN_DWELL_S = np.array([2.0, 1.5, 1.5, 0.8])
_NEXT_P = np.array([0.4, 0.25, 0.2, 0.15])
#: Gap kept between footprints and from the walls, metres.
SEPARATION_MARGIN = 0.004
_PECK_HEAD = np.array([0.15, 0.0, 0.045])
_PECK_PITCH = np.deg2rad(-65.0)


@dataclass
class Motion:
    """Posture of ``A`` birds over ``T`` frames (body-frame quantities at scale 1).

    Attributes:
        position: ``(T, A, 2)`` floor position of each body origin, metres.
        heading: ``(T, A)`` body yaw, radians.
        head_center: ``(T, A, 3)`` head centre in the body frame.
        head_yaw, head_pitch: ``(T, A)`` head orientation relative to the body.
        behaviour: ``(T, A)`` int: WALK, STAND, PECK or TURN.
        scale: ``(A,)`` size factor of each bird.
    """

    position: np.ndarray
    heading: np.ndarray
    head_center: np.ndarray
    head_yaw: np.ndarray
    head_pitch: np.ndarray
    behaviour: np.ndarray
    scale: np.ndarray


def _discs(pos, heading, head_center, scale):
    """Footprint discs of the current posture."""
    head_world = (
        pos
        + np.einsum("aij,aj->ai", rot_z(heading)[:, :2, :2], head_center[:, :2]) * (scale[:, None])
    )
    return footprint_discs(pos, heading, head_world, scale)


def overlap_depth(centers: np.ndarray, radii: np.ndarray, active: np.ndarray) -> np.ndarray:
    """``(A, A, D, D)`` overlap of discs of distinct active birds (> 0: interpenetrating)."""
    diff = centers[:, None, :, None, :] - centers[None, :, None, :, :]
    dist = np.linalg.norm(diff, axis=-1)
    depth = radii[:, None, :, None] + radii[None, :, None, :] - dist
    pair = active[:, None] & active[None, :] & ~np.eye(len(active), dtype=bool)
    return np.where(pair[:, :, None, None], depth, -np.inf)


def resolve_overlaps(
    pos: np.ndarray,
    heading: np.ndarray,
    head_center: np.ndarray,
    scale: np.ndarray,
    active: np.ndarray,
    half: np.ndarray,
    iterations: int = 200,
) -> np.ndarray:
    """Positions moved apart so no footprints overlap and all stay inside ``|xy| <= half``."""
    pos = pos.copy()
    for _ in range(iterations):
        centers, radii = _discs(pos, heading, head_center, scale)
        depth = overlap_depth(centers, radii, active) + SEPARATION_MARGIN
        diff = centers[:, None, :, None, :] - centers[None, :, None, :, :]
        dist = np.maximum(np.linalg.norm(diff, axis=-1), 1e-9)
        push = np.where(depth > 0, depth, 0.0)[..., None] * diff / dist[..., None]
        shift = 0.5 * push.sum(axis=(1, 2, 3))
        lo = centers - radii[..., None] - SEPARATION_MARGIN + half
        hi = centers + radii[..., None] + SEPARATION_MARGIN - half
        shift += np.maximum(0.0, -lo).max(axis=1) - np.maximum(0.0, hi).max(axis=1)
        if not np.any(depth > 0) and np.all(lo >= 0) and np.all(hi <= 0):
            break
        pos += shift
    return pos


def _initial_positions(rng: np.random.Generator, n: int, half: np.ndarray, scale: np.ndarray):
    """Random non-overlapping starting postures (rejection sampling)."""
    pos = np.zeros((n, 2))
    heading = rng.uniform(-np.pi, np.pi, n)
    head = np.tile(HEAD_REST, (n, 1))
    placed = np.zeros(n, dtype=bool)
    for i in range(n):
        for _ in range(2000):
            pos[i] = rng.uniform(-half + 0.2, half - 0.2)
            placed[i] = True
            centers, radii = _discs(pos, heading, head, scale)
            if np.all(overlap_depth(centers, radii, placed) + 3 * SEPARATION_MARGIN <= 0):
                break
        else:
            raise ValueError(
                f"cannot place {n} birds without overlap on a {2 * half[0]:.2f} x "
                f"{2 * half[1]:.2f} m floor; lower the crowding or the number of animals"
            )
    return pos, heading


def simulate(
    n_animals: int,
    n_frames: int,
    fps: float,
    seed: int,
    present: np.ndarray | None = None,
    crowding: float = 1.0,
) -> Motion:
    """Simulate ``n_animals`` birds for ``n_frames`` frames at ``fps``.

    ``present`` (``(T, A)`` bool, default all true) says which birds take part
    in collision avoidance at each frame. ``crowding`` shrinks the usable floor
    area by that factor.
    """
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0x30710]))
    A, T, dt = n_animals, n_frames, 1.0 / fps
    present = np.ones((T, A), dtype=bool) if present is None else present
    half = ARENA_HALF / np.sqrt(crowding)
    scale = rng.uniform(0.92, 1.06, A)
    pos, heading = _initial_positions(rng, A, half, scale)
    speed = np.zeros(A)
    behaviour = rng.choice(4, size=A, p=_NEXT_P)
    timer = rng.exponential(_MEAN_DWELL_S[behaviour])
    turn_rate = np.zeros(A)
    cruise = rng.uniform(0.15, 0.3, A)
    bob_phase = rng.uniform(0, 1, A)
    peck_phase = rng.uniform(0, 1, A)
    peck_amount = np.zeros(A)
    head_yaw = np.zeros(A)
    head_pitch_noise = np.zeros(A)

    out = {
        k: np.zeros((T, A, *s))
        for k, s in [
            ("position", (2,)),
            ("heading", ()),
            ("head_center", (3,)),
            ("head_yaw", ()),
            ("head_pitch", ()),
            ("behaviour", ()),
        ]
    }
    for t in range(T):
        # Behaviour switches.
        timer -= dt
        switch = timer <= 0
        if switch.any():
            behaviour[switch] = rng.choice(4, size=switch.sum(), p=_NEXT_P)
            timer[switch] = rng.exponential(_MEAN_DWELL_S[behaviour[switch]])
            turn_rate[switch] = np.where(
                behaviour[switch] == TURN,
                rng.choice([-1.0, 1.0], switch.sum()) * rng.uniform(1.0, 2.0, switch.sum()),
                rng.normal(0, 0.3, switch.sum()),
            )
        target_speed = np.select(
            [behaviour == WALK, behaviour == TURN, behaviour == PECK], [cruise, 0.05, 0.02], 0.0
        )
        speed += (target_speed - speed) * min(1.0, dt / 0.3)

        # Steering: away from walls and from neighbours ahead.
        fwd = np.stack([np.cos(heading), np.sin(heading)], axis=1)
        wall_margin = 0.3
        away = np.clip((np.abs(pos) - (half - wall_margin)) / wall_margin, 0, None) * -np.sign(pos)
        rel = pos[None, :, :] - pos[:, None, :]  # (A, A, 2): from i to j
        d = np.linalg.norm(rel, axis=-1) + np.eye(A) * 1e9
        ahead = np.einsum("ijk,ik->ij", rel, fwd) > 0
        close = (d < 0.4) & ahead & present[t][None, :]
        repel = -(rel / d[..., None] * ((0.4 - d) / 0.4 * close)[..., None]).sum(axis=1)
        desired = fwd + 2.0 * away + 1.5 * repel
        want = np.arctan2(desired[:, 1], desired[:, 0])
        err = (want - heading + np.pi) % (2 * np.pi) - np.pi
        heading = heading + turn_rate * dt + np.clip(err, -2.5 * dt, 2.5 * dt)
        pos = pos + speed[:, None] * np.stack([np.cos(heading), np.sin(heading)], axis=1) * dt

        # Head: thrust-hold bob while walking, dips while pecking, drifting yaw.
        bob_phase = (bob_phase + dt * speed / 0.1) % 1.0
        amp = np.minimum(0.025, 0.12 * speed)
        hold = 0.7
        bob = np.where(
            bob_phase < hold,
            amp * (1 - 2 * bob_phase / hold),
            amp * (-1 + 2 * (bob_phase - hold) / (1 - hold)),
        )
        peck_phase = (peck_phase + dt / 0.6) % 1.0
        peck_amount += ((behaviour == PECK) - peck_amount) * min(1.0, dt / 0.15)
        dip = peck_amount * 0.5 * (1 - np.cos(2 * np.pi * peck_phase))
        head_yaw_sd = np.where(behaviour == STAND, 0.5, 0.25)
        head_yaw += -head_yaw * dt / 0.5 + head_yaw_sd * np.sqrt(2 * dt / 0.5) * rng.normal(size=A)
        head_pitch_noise += -head_pitch_noise * dt / 0.4 + 0.1 * np.sqrt(2 * dt / 0.4) * rng.normal(
            size=A
        )
        head_center = HEAD_REST + (_PECK_HEAD - HEAD_REST) * dip[:, None]
        head_center[:, 0] += bob
        pitch = _PECK_PITCH * dip + head_pitch_noise

        pos = resolve_overlaps(pos, heading, head_center, scale, present[t], half)
        out["position"][t] = pos
        out["heading"][t] = heading
        out["head_center"][t] = head_center
        out["head_yaw"][t] = head_yaw * (1 - dip)
        out["head_pitch"][t] = pitch
        out["behaviour"][t] = behaviour
    return Motion(
        out["position"],
        out["heading"],
        out["head_center"],
        out["head_yaw"],
        out["head_pitch"],
        out["behaviour"].astype(np.int8),
        scale,
    )


def at_frames(motion: Motion, frames: np.ndarray) -> Motion:
    """The postures at fractional frame indices ``frames`` (``(T,)``).

    Linear between neighbouring frames and continued linearly past the first and
    last ones (a shutter a few ms before the first frame); headings are unwrapped
    first, so a bird turning through +-pi does not spin the other way. A
    one-frame motion is returned as it is.
    """
    n = len(motion.position)
    if n < 2:
        return motion
    lo = np.clip(np.floor(frames).astype(np.int64), 0, n - 2)
    w = frames - lo

    def lerp(a: np.ndarray) -> np.ndarray:
        wa = w.reshape(-1, *([1] * (a.ndim - 1)))
        return a[lo] + wa * (a[lo + 1] - a[lo])

    nearest = np.clip(np.rint(frames).astype(np.int64), 0, n - 1)
    return Motion(
        lerp(motion.position),
        lerp(np.unwrap(motion.heading, axis=0)),
        lerp(motion.head_center),
        lerp(motion.head_yaw),
        lerp(motion.head_pitch),
        motion.behaviour[nearest],
        motion.scale,
    )
