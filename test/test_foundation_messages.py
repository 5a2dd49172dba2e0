"""Every muppet3d_ros type crosses a process boundary over DDS unchanged."""

from __future__ import annotations

import sys

from message_samples import samples
from ros_process import ROOT, spin_until, start, stop


def test_every_message_type_round_trips_between_processes(node) -> None:
    expected = samples()
    received: dict[str, object] = {}
    for name, msg in expected.items():
        node.create_subscription(
            type(msg), f"/samples/{name}", lambda m, name=name: received.setdefault(name, m), 10
        )
    proc = start(sys.executable, [str(ROOT / "test" / "message_samples.py")])
    try:
        assert spin_until(node, lambda: len(received) == len(expected), timeout=30), (
            f"received only {sorted(received)}"
        )
    finally:
        code, out = stop(proc)
    assert code == 0, out
    for name, msg in expected.items():
        # repr compares every field, NaN included (NaN != NaN, but repr is 'nan' on both sides).
        assert repr(received[name]) == repr(msg), name
