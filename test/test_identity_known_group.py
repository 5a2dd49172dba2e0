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


def run(
    config: IdentityConfig,
    away: dict[int, tuple[float, float]],
    seconds: float,
    scales: tuple[float, ...] = (1.0, 1.0, 1.0),
    bones: bool = False,
):
    """Three birds standing still; bird b is out of every camera's sight during ``away[b]``
    (seconds) and comes back at :data:`RETURN_CENTRE` with new track IDs.

    Returns which identity showed each bird in each frame set (-1: none) and every event.
    ``bones``: give the manager each bird's exact bone lengths as the fusion would.
    """
    mgr = IdentityManager(RIG, config)
    bird_of: dict[int, int] = {}
    shown = np.full((int(seconds * FPS), len(CENTRES)), -1)
    events = []
    for f in range(len(shown)):
        t = f / FPS
        window = [away.get(b, (np.inf, np.inf)) for b in range(len(CENTRES))]
        present = [b for b, (t0, t1) in enumerate(window) if not t0 <= t < t1]
        back = [t >= t1 for _, t1 in window]
        centres = [RETURN_CENTRE if back[b] else CENTRES[b] for b in range(len(CENTRES))]
        p = np.stack([centres[b] + scales[b] * SHAPE for b in range(len(CENTRES))])
        views = {
            name: view(name, p[present], [100 * c + b + 1 + 1000 * back[b] for b in present])
            for c, name in enumerate(RIG.names)
        }
        predicted = np.stack([p[bird_of[int(i)]] for i in mgr.ids]) if len(mgr.ids) else None
        a = mgr.associate(f * STEP_NS, views, predicted)
        for i in a.new_ids:  # cam0 lists the present birds in order
            bird_of[i] = present[int(a.det_index[0, list(a.ids).index(i)])]
        if bones and a.retired_ids:
            mgr.remember_bones(
                a.retired_ids,
                np.stack([bone_lengths(p[bird_of[i]], PIGEON.bones) for i in a.retired_ids]),
            )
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
