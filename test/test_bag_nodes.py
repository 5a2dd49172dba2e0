"""bag_player -> DDS -> bag_recorder round trips in real processes on loopback DDS."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from muppet3d_ros.bag.reader import BagReader
from muppet3d_ros.bag.typestore import make_typestore
from muppet3d_ros.bag.writer import BagWriter

TS = make_typestore()
String = TS.types["std_msgs/msg/String"]
Header = TS.types["std_msgs/msg/Header"]
Time = TS.types["builtin_interfaces/msg/Time"]
ENV = dict(os.environ)  # the session's own DDS domain (conftest.py)
N = 40
PERIOD_NS = 25_000_000  # 1 s of bag


_STARTED: list[subprocess.Popen] = []


def _node(module: str, *params: str) -> subprocess.Popen:
    args = [sys.executable, "-m", f"muppet3d_ros.nodes.{module}", "--ros-args"]
    for p in params:
        args += ["-p", p]
    proc = subprocess.Popen(
        args, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    _STARTED.append(proc)
    return proc


@pytest.fixture(autouse=True)
def _no_leftover_nodes():
    """A failed test must not leave nodes running: they would match the next test's topics."""
    yield
    while _STARTED:
        proc = _STARTED.pop()
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)


@pytest.fixture(scope="module")
def source(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("src") / "bag"
    with BagWriter(path) as w:
        w.add_topic("/text", "std_msgs/msg/String")
        w.add_topic("/hdr", "std_msgs/msg/Header")
        w.add_topic("/calib", "std_msgs/msg/String", latched=True)
        t0 = 1_700_000_000_000_000_000
        w.write("/calib", t0, String(data="rig"))
        for i in range(N):
            w.write("/text", t0 + i * PERIOD_NS, String(data=f"m{i}" + "x" * (i % 5)))
            w.write(
                "/hdr", t0 + i * PERIOD_NS + 1, Header(stamp=Time(sec=i, nanosec=i), frame_id="c")
            )
    return path


def _record(out: Path, topics: str, *params: str) -> subprocess.Popen:
    """A recorder; it subscribes once the player's publishers appear, the player waits for it."""
    return _node(
        "bag_recorder", f"output:={out}", f"topics:={topics}", "discovery_period:=0.2", *params
    )


def test_round_trip_is_byte_identical_and_sigint_loses_nothing(
    source: Path, tmp_path: Path
) -> None:
    out = tmp_path / "rec"
    rec = _record(out, "[/text,/hdr,/calib]", "max_bag_size:=400")
    player = _node("bag_player", f"bag:={source}", "wait_for_subscribers:=1", "rate:=2.0")
    _, perr = player.communicate(timeout=30)
    assert player.returncode == 0, perr
    assert "100.0%" in perr and f"{2 * N + 1} msgs" in perr
    rec.send_signal(signal.SIGINT)
    _, rerr = rec.communicate(timeout=15)
    assert rec.returncode == 0, rerr
    counts = json.loads((out / "counts.json").read_text())
    assert counts["topics"] == {"/calib": 1, "/hdr": N, "/text": N}
    assert len(counts["files"]) > 2, "max_bag_size splits the bag into several files"
    with BagReader(source) as a, BagReader(out) as b:
        for topic in a.topics:
            assert [m.data for m in b.messages([topic])] == [m.data for m in a.messages([topic])]
        assert b.topics["/calib"].qos[0].durability.name == "TRANSIENT_LOCAL"
        assert b.topics["/text"].qos[0].durability.name == "VOLATILE"
        assert "builtin_interfaces/Time" in b.topics["/hdr"].msgdef
        stamps = [b.decode(m).stamp.sec for m in b.messages(["/hdr"])]
        assert stamps == list(range(N))
        # Log time is the receive time: a 1 s bag played at rate 2 spans about 0.5 s.
        log = [m.stamp_ns for m in b.messages(["/text"])]
        assert 0.3e9 < log[-1] - log[0] < 0.9e9


def test_loop_sigterm_and_remap(source: Path, tmp_path: Path) -> None:
    out = tmp_path / "loop"
    rec = _record(out, "[/again]")
    player = _node(
        "bag_player",
        f"bag:={source}",
        "loop:=true",
        "rate:=4.0",
        "topics:=[/text]",
        "remap:=['/text:=/again']",
        "wait_for_subscribers:=1",
    )
    time.sleep(6.0)
    assert player.poll() is None, "a looping player must keep running"
    player.send_signal(signal.SIGTERM)
    _, perr = player.communicate(timeout=15)
    assert player.returncode == 0, perr
    rec.send_signal(signal.SIGTERM)
    _, rerr = rec.communicate(timeout=15)
    assert rec.returncode == 0, rerr
    counts = json.loads((out / "counts.json").read_text())["topics"]
    assert counts["/again"] > N, counts
    with BagReader(out) as b:
        data = [m.data for m in b.messages(["/again"])]
    with BagReader(source) as a:
        one_pass = [m.data for m in a.messages(["/text"])]
    first = data.index(one_pass[0])
    assert data[first : first + N] == one_pass


def test_missing_bag_fails_fast(tmp_path: Path) -> None:
    player = _node("bag_player", f"bag:={tmp_path / 'nope'}")
    _, err = player.communicate(timeout=20)
    assert player.returncode == 2
    assert "does not exist" in err
