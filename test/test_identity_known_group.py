"""A known group (``num_animals``): retired identities come back to their animals."""

from __future__ import annotations

import numpy as np
from bird_shapes import CENTRES, RIG, SHAPE
from test_identity import view

from muppet3d_ros.core.identity import IdentityConfig, IdentityManager
from muppet3d_ros.core.identity_events import IdentityEventKind
from muppet3d_ros.core.keypoints import PIGEON
from muppet3d_ros.core.reidentify import bone_lengths

FPS = 10
STEP_NS = 1_000_000_000 // FPS
# Where a bird that was away comes back: far from where any bird was.
RETURN_CENTRE = np.array([0.45, -0.45, 0.0])
# Frame sets after an identity starts until its bones are learned (the fusion's
# skeleton bank needs several well-seen frames).
LEARN_FRAMES = 5
# Frame sets a bird that comes back "stretched" (first_scales) looks so.
STRETCHED_FRAMES = 3


def run(
    config: IdentityConfig,
    away: dict[int, tuple[float, float]],
    seconds: float,
    scales: tuple[float, ...] = (1.0, 1.0, 1.0),
    bones: bool = False,
    first_scales: dict[int, float] | None = None,
    returns: dict[int, np.ndarray] | None = None,
):
    """Three birds standing still; bird b is out of every camera's sight during ``away[b]``
    (seconds) and comes back at ``returns[b]`` (default :data:`RETURN_CENTRE`) with new
    track IDs.

    Returns which identity showed each bird in each frame set (-1: none) and every event.
    ``bones``: give the manager, before each frame set as the fusion does, each identity's
    bird's bone lengths once it has been shown for :data:`LEARN_FRAMES` frame sets.
    ``first_scales``: bird b's size in its first :data:`STRETCHED_FRAMES` frame sets back
    (its first detections misleading about its bones).
    """
    mgr = IdentityManager(RIG, config)
    bird_of: dict[int, int] = {}
    since: dict[int, int] = {}
    first_scales = first_scales or {}
    returns = returns or {}
    shown = np.full((int(seconds * FPS), len(CENTRES)), -1)
    events = []
    for f in range(len(shown)):
        t = f / FPS
        window = [away.get(b, (np.inf, np.inf)) for b in range(len(CENTRES))]
        present = [b for b, (t0, t1) in enumerate(window) if not t0 <= t < t1]
        back = [t >= t1 for _, t1 in window]
        centres = [returns.get(b, RETURN_CENTRE) if back[b] else CENTRES[b] for b in range(3)]
        size = [
            first_scales.get(b, s) if back[b] and t < window[b][1] + STRETCHED_FRAMES / FPS else s
            for b, s in enumerate(scales)
        ]
        p = np.stack([centres[b] + size[b] * SHAPE for b in range(len(CENTRES))])
        views = {
            name: view(name, p[present], [100 * c + b + 1 + 1000 * back[b] for b in present])
            for c, name in enumerate(RIG.names)
        }
        if bones and len(mgr.ids):
            learned = [
                bone_lengths(scales[bird_of[i]] * SHAPE, PIGEON.bones)
                if f - since[i] >= LEARN_FRAMES
                else np.full(len(PIGEON.bones), np.nan)
                for i in mgr.ids.tolist()
            ]
            mgr.remember_bones(mgr.ids, np.stack(learned))
        predicted = np.stack([p[bird_of[int(i)]] for i in mgr.ids]) if len(mgr.ids) else None
        a = mgr.associate(f * STEP_NS, views, predicted)
        for i in a.new_ids:  # cam0 lists the present birds in order
            bird_of[i] = present[int(a.det_index[0, list(a.ids).index(i)])]
            since[i] = f
        seen = (a.det_index >= 0).any(axis=0)
        mgr.observe(a.ids, seen, f * STEP_NS, np.stack([p[bird_of[int(i)]] for i in a.ids]))
        for m, i in enumerate(a.ids.tolist()):
            if seen[m]:
                shown[f, bird_of[i]] = i
        events += a.events
    return shown, events


def test_a_bird_away_15_s_comes_back_under_its_old_id_only_in_a_known_group():
    away = {2: (2.0, 17.0)}
    shown, events = run(IdentityConfig(num_animals=3), away, 19.0)
    before, after = shown[int(1.9 * FPS), 2], shown[-1, 2]
    assert before > 0 and after == before
    assert set(np.unique(shown[shown > 0])) == {1, 2, 3}
    restored = [e for e in events if e.kind is IdentityEventKind.RESTORED]
    assert [e.ids for e in restored] == [(before,)]
    assert not any(e.kind is IdentityEventKind.AMBIGUOUS for e in events)

    shown, events = run(IdentityConfig(), away, 19.0)
    assert shown[-1, 2] not in (-1, shown[int(1.9 * FPS), 2])
    assert set(np.unique(shown[shown > 0])) == {1, 2, 3, 4}
    assert not any(e.kind is IdentityEventKind.RESTORED for e in events)


def test_two_birds_away_at_once_the_one_back_is_reported_ambiguous():
    away = {1: (2.0, 30.0), 2: (2.0, 17.0)}
    shown, events = run(IdentityConfig(num_animals=3), away, 19.0)
    gone = {int(shown[int(1.9 * FPS), b]) for b in (1, 2)}
    back = int(shown[-1, 2])
    assert back in gone and set(np.unique(shown[shown > 0])) == {1, 2, 3}
    ambiguous = [e for e in events if e.kind is IdentityEventKind.AMBIGUOUS]
    assert len(ambiguous) == 1
    assert ambiguous[0].ids[0] == back and set(ambiguous[0].ids) == gone


def test_bone_lengths_tell_two_birds_away_at_once_apart():
    away = {1: (2.0, 30.0), 2: (2.0, 17.0)}
    shown, events = run(
        IdentityConfig(num_animals=3), away, 19.0, scales=(1.0, 0.85, 1.0), bones=True
    )
    assert shown[-1, 2] == shown[int(1.9 * FPS), 2]
    assert any(e.kind is IdentityEventKind.RESTORED for e in events)
    assert not any(e.kind is IdentityEventKind.AMBIGUOUS for e in events)


def test_a_known_group_founds_no_more_identities_than_animals():
    # Four birds in sight, three announced: the fourth gets no identity.
    p = np.concatenate([CENTRES, [RETURN_CENTRE]])[:, None] + SHAPE
    views = {name: view(name, p, 100 * c + np.arange(1, 5)) for c, name in enumerate(RIG.names)}
    a = IdentityManager(RIG, IdentityConfig(num_animals=3)).associate(0, views)
    assert a.ids.tolist() == [1, 2, 3]
    assert IdentityManager(RIG, IdentityConfig()).associate(0, views).ids.tolist() == [1, 2, 3, 4]


def test_an_ambiguous_return_is_decided_again_once_its_bones_are_learned():
    # Bird 2 comes back looking as small as bird 1 (away too) for its first frame sets.
    away = {1: (2.0, 30.0), 2: (2.0, 17.0)}
    config = IdentityConfig(num_animals=3)
    shown, events = run(
        config, away, 19.0, scales=(1.0, 0.85, 1.0), bones=True, first_scales={2: 0.85}
    )
    own, other = int(shown[int(1.9 * FPS), 2]), int(shown[int(1.9 * FPS), 1])
    first = int(17.0 * FPS)
    # An id at once, the wrong one on the first frames' evidence; its own once learned.
    assert shown[first, 2] == other
    assert (shown[first + LEARN_FRAMES + 1 :, 2] == own).all()
    restored = [e.ids for e in events if e.kind is IdentityEventKind.RESTORED]
    assert restored == [(other,), (own, other)]
    assert set(np.unique(shown[shown > 0])) == {1, 2, 3}

    # Without the bones learned again the first choice stays.
    shown, events = run(config, away, 19.0, scales=(1.0, 0.85, 1.0), first_scales={2: 0.85})
    assert shown[-1, 2] == other


def test_returns_that_share_candidates_are_decided_together():
    # Bird 2 back looking like bird 1 takes its id; bird 1, back just after elsewhere,
    # gets the one left; both are put right together once their bones are learned.
    away = {1: (2.0, 17.2), 2: (2.0, 17.0)}
    shown, events = run(
        IdentityConfig(num_animals=3),
        away,
        19.0,
        scales=(1.0, 0.85, 1.0),
        bones=True,
        first_scales={2: 0.85},
        returns={1: np.array([-0.1, -0.05, 0.0])},
    )
    before = shown[int(1.9 * FPS)]
    assert shown[int(17.2 * FPS), 1] == before[2] and shown[int(17.2 * FPS), 2] == before[1]
    assert (shown[-1] == before).all()
    swaps = {e.ids for e in events if e.kind is IdentityEventKind.RESTORED and len(e.ids) == 2}
    assert swaps == {(before[1], before[2]), (before[2], before[1])}
