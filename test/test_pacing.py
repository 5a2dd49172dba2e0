"""Paced replay: header stamps from CDR bytes, frame sets in flight, acknowledgements."""

from __future__ import annotations

import pytest
from rclpy.serialization import serialize_message
from sensor_msgs.msg import CompressedImage

from muppet3d_ros.bag.pacing import Pacer, header_stamp_ns
from muppet3d_ros.nodes.topics import ns_to_stamp

MS = 1_000_000
S = 1_000_000_000


def test_header_stamp_read_from_the_serialised_message():
    msg = CompressedImage(format="jpeg", data=b"\x01\x02")
    msg.header.stamp = ns_to_stamp(1_700_000_123 * S + 456_789)
    assert header_stamp_ns(serialize_message(msg)) == 1_700_000_123 * S + 456_789
    with pytest.raises(ValueError, match="Header"):
        header_stamp_ns(b"\x00\x01\x00\x00")


def send_set(p: Pacer, stamp: int, now: int) -> None:
    for offset in (0, 2 * MS, 9 * MS):  # cameras of one capture, free-running
        assert p.starts_set(stamp + offset) == (offset == 0)
        p.sent(stamp + offset, now)


def test_at_most_max_in_flight_sets_ahead_of_the_output():
    p = Pacer(max_in_flight=2, timeout_ns=5 * S)
    send_set(p, 100 * MS, 0)
    assert not p.blocked(1)
    send_set(p, 133 * MS, 1)
    assert p.blocked(2) and p.in_flight == 2
    p.acknowledged(100 * MS + 2 * MS, 3)  # the output's stamp is a view's stamp
    assert not p.blocked(3) and p.in_flight == 1 and p.sets == 2


def test_an_output_acknowledges_every_older_set_dropped_on_the_way():
    p = Pacer(max_in_flight=3, timeout_ns=5 * S)
    for f in range(3):
        send_set(p, (100 + 33 * f) * MS, f)
    p.acknowledged(166 * MS, 10)
    assert p.in_flight == 0 and not p.draining(11)


def test_a_set_nothing_acknowledges_is_given_up_after_the_timeout():
    p = Pacer(max_in_flight=1, timeout_ns=5 * S)
    send_set(p, 100 * MS, 0)
    assert p.blocked(4 * S)
    assert not p.blocked(5 * S) and p.timeouts == 1
    send_set(p, 133 * MS, 5 * S)
    assert p.draining(6 * S) and not p.draining(10 * S) and p.timeouts == 2


def test_bad_arguments():
    with pytest.raises(ValueError, match="max_in_flight"):
        Pacer(0, S)
