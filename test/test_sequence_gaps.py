"""Counting messages a subscription never got, from DDS publication sequence numbers."""

from __future__ import annotations

from muppet3d_ros.nodes.topics import SequenceGaps


def test_gaps_are_counted_and_a_restarted_publisher_starts_afresh() -> None:
    gaps = SequenceGaps()
    assert [gaps.missed(n) for n in (5, 6, 7, 10, 11)] == [0, 0, 0, 2, 0]
    # A restarted publisher numbers from 1 again: no gap, counting goes on from there.
    assert [gaps.missed(n) for n in (1, 2, 4)] == [0, 0, 1]


def test_a_middleware_without_sequence_numbers_counts_nothing() -> None:
    gaps = SequenceGaps()
    assert [gaps.missed(n) for n in (None, 0, None, 0)] == [0, 0, 0, 0]
