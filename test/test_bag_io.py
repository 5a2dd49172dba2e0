"""rosbag2 MCAP writing and reading without DDS: formats, QoS, order, splitting, errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.reader import read_ros2_messages
from ruamel.yaml import YAML

from muppet3d_ros.bag.playback import Timeline, latched_before, parse_remaps
from muppet3d_ros.bag.reader import BagError, BagReader
from muppet3d_ros.bag.split_writer import SplitBagWriter
from muppet3d_ros.bag.typestore import make_typestore
from muppet3d_ros.bag.writer import BagWriter
from muppet3d_ros.core.keypoints import PIGEON

TS = make_typestore()
String = TS.types["std_msgs/msg/String"]
Header = TS.types["std_msgs/msg/Header"]
Time = TS.types["builtin_interfaces/msg/Time"]
RIG = "muppet3d_ros/msg/RigCalibration"


def _rig():
    cam = TS.types["muppet3d_ros/msg/CameraCalibration"](
        name="cam0",
        frame_id="cam0_optical",
        width=640,
        height=480,
        k=np.eye(3).ravel(),
        d=np.zeros(5),
        r=np.eye(3).ravel(),
        t=np.array([0.1, 0.2, 3.0]),
    )
    return TS.types[RIG](
        header=Header(stamp=Time(sec=1, nanosec=2), frame_id="world"), cameras=[cam]
    )


@pytest.fixture
def bag(tmp_path: Path) -> Path:
    """Bag with a stream written out of order, a header topic and a latched calibration."""
    path = tmp_path / "bag"
    with BagWriter(path) as w:
        w.add_topic("/text", "std_msgs/msg/String")
        w.add_topic("/hdr", "std_msgs/msg/Header")
        w.add_topic("/calib", RIG, latched=True)
        w.write("/calib", 1_000, _rig())
        for i in (3, 1, 2, 0):
            w.write("/text", 2_000 + 10 * i, String(data=f"m{i}"))
            w.write("/hdr", 2_005 + 10 * i, Header(stamp=Time(sec=i, nanosec=9), frame_id="c"))
    return path


def test_metadata_is_version_9_with_latched_qos(bag: Path) -> None:
    meta = YAML(typ="safe").load(bag / "metadata.yaml")["rosbag2_bagfile_information"]
    assert meta["version"] == 9
    assert meta["storage_identifier"] == "mcap"
    assert meta["message_count"] == 9
    topics = {t["topic_metadata"]["name"]: t for t in meta["topics_with_message_count"]}
    calib = topics["/calib"]["topic_metadata"]["offered_qos_profiles"]
    assert isinstance(calib, list)
    assert calib[0]["durability"] == "transient_local"
    assert calib[0]["reliability"] == "reliable"
    text = topics["/text"]["topic_metadata"]["offered_qos_profiles"]
    assert (text[0]["durability"], text[0]["reliability"]) == ("volatile", "reliable")
    assert topics["/text"]["message_count"] == 4
    assert topics["/calib"]["topic_metadata"]["type_description_hash"].startswith("RIHS01_")


def test_independent_mcap_decoder_reads_schemas_and_messages(bag: Path) -> None:
    mcap_file = bag / "bag.mcap"
    with mcap_file.open("rb") as f:
        summary = make_reader(f).get_summary()
    schemas = {s.name: s for s in summary.schemas.values()}
    assert {"std_msgs/msg/String", "std_msgs/msg/Header", RIG} <= set(schemas)
    assert all(s.encoding == "ros2msg" for s in schemas.values())
    assert "CameraCalibration" in schemas[RIG].data.decode()
    channels = {c.topic: c for c in summary.channels.values()}
    assert all(c.message_encoding == "cdr" for c in channels.values())
    assert b"transient_local" in channels["/calib"].metadata["offered_qos_profiles"].encode()
    got = [(m.channel.topic, m.log_time_ns, m.ros_msg) for m in read_ros2_messages(str(mcap_file))]
    texts = [(t, m.data) for topic, t, m in got if topic == "/text"]
    assert sorted(texts) == [(2000, "m0"), (2010, "m1"), (2020, "m2"), (2030, "m3")]
    rig = next(m for topic, _, m in got if topic == "/calib")
    assert rig.cameras[0].name == "cam0" and list(rig.cameras[0].t) == [0.1, 0.2, 3.0]


def test_reader_orders_filters_and_exposes_topics(bag: Path) -> None:
    with BagReader(bag) as r:
        stamps = [m.stamp_ns for m in r.messages()]
        assert stamps == sorted(stamps) and len(stamps) == 9
        assert [r.decode(m).data for m in r.messages(["/text"])] == ["m0", "m1", "m2", "m3"]
        assert {m.topic for m in r.messages(exclude=["/text"])} == {"/hdr", "/calib"}
        assert [m.stamp_ns for m in r.messages(["/hdr"], start_ns=2015, stop_ns=2035)] == [
            2015,
            2025,
        ]
        info = r.topics["/calib"]
        assert info.msgtype == RIG and info.message_count == 1
        assert info.qos[0].durability.name == "TRANSIENT_LOCAL"
        assert info.msgdef_format == "ros2msg" and "CameraCalibration" in info.msgdef
        assert all(len(m.data) % 4 == 0 for m in r.messages())
        assert (r.start_ns, r.end_ns) == (1000, 2035)
        with pytest.raises(BagError, match="not in bag"):
            r.select(["/nope"])


def test_split_writer_makes_one_bag_of_several_files(tmp_path: Path) -> None:
    path = tmp_path / "split"
    w = SplitBagWriter(path, max_bytes=64)
    w.add_topic("/text", "std_msgs/msg/String")
    w.add_topic("/calib", "std_msgs/msg/String", latched=True)
    w.write_raw("/calib", 5, TS.serialize_cdr(String(data="c"), "std_msgs/msg/String"))
    payloads = [TS.serialize_cdr(String(data=f"{i:030d}"), "std_msgs/msg/String") for i in range(6)]
    for i, data in enumerate(payloads):
        w.write_raw("/text", 10 + i, data)
    w.close()
    assert len(w.files) >= 3 and all((path / f).exists() for f in w.files)
    assert not list(path.glob(".part_*"))
    with BagReader(path) as r:
        assert [m.data for m in r.messages(["/text"])] == [bytes(p) for p in payloads]
        assert r.topics["/text"].message_count == 6 and r.message_count == 7
        assert r.topics["/calib"].qos[0].durability.name == "TRANSIENT_LOCAL"
    meta = YAML(typ="safe").load(path / "metadata.yaml")["rosbag2_bagfile_information"]
    assert meta["relative_file_paths"] == w.files and meta["version"] == 9
    assert meta["starting_time"]["nanoseconds_since_epoch"] == 5
    assert sum(f["message_count"] for f in meta["files"]) == 7


def test_split_by_duration(tmp_path: Path) -> None:
    w = SplitBagWriter(tmp_path / "d", max_duration_ns=100)
    w.add_topic("/t", "std_msgs/msg/String")
    for stamp in (0, 50, 99, 100, 150, 250):
        w.write_raw("/t", stamp, TS.serialize_cdr(String(data="x"), "std_msgs/msg/String"))
    w.close()
    assert len(w.files) == 3


def test_bad_input_is_reported(tmp_path: Path, bag: Path) -> None:
    with pytest.raises(BagError, match="does not exist"):
        BagReader(tmp_path / "missing")
    (tmp_path / "junk").mkdir()
    with pytest.raises(BagError, match="cannot read bag"):
        BagReader(tmp_path / "junk")
    with BagWriter(tmp_path / "w") as w:
        with pytest.raises(ValueError, match="unknown message type"):
            w.add_topic("/x", "no_pkg/msg/Nothing")
        w.add_topic("/x", "std_msgs/msg/String")
        with pytest.raises(ValueError, match="already added"):
            w.add_topic("/x", "std_msgs/msg/Header")
        with pytest.raises(KeyError, match="add_topic first"):
            w.write_raw("/y", 1, b"")


def test_timeline_and_remaps(bag: Path) -> None:
    assert parse_remaps(["/a:=/b", " /c := /d "]) == {"/a": "/b", "/c": "/d"}
    with pytest.raises(ValueError, match="from:=to"):
        parse_remaps(["/a=/b"])
    with BagReader(bag) as r:
        tl = Timeline.for_bag(r, start_offset_s=0.0, rate=2.0)
        assert tl.due_s(1000 + 2_000_000_000) == pytest.approx(1.0)
        assert tl.bag_time_ns(1.0) == 1000 + 2_000_000_000
        with pytest.raises(ValueError, match="rate"):
            Timeline.for_bag(r, 0.0, 0.0)
        with pytest.raises(ValueError, match="past the bag"):
            Timeline.for_bag(r, 1.0, 1.0)
        restored = list(latched_before(r, ["/calib"], 2000))
        assert [m.topic for m in restored] == ["/calib"]


def test_bags_of_the_earlier_package_name_and_field_set_still_decode(tmp_path: Path) -> None:
    # Recorded when the messages were muppet3d_msgs/msg/... and AnimalPose3DArray
    # had no frame_sets_shed: the bag's own definitions decode them.
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    from muppet3d_ros.bag.typestore import find_msg_dir

    old = get_typestore(Stores.ROS2_JAZZY)
    for path in sorted(find_msg_dir().glob("*.msg")):
        text = path.read_text().replace("muppet3d_ros/", "muppet3d_msgs/")
        if path.stem == "AnimalPose3DArray":
            text = text[: text.index("uint32 frame_sets_shed")]
        old.register(get_types_from_msg(text, f"muppet3d_msgs/msg/{path.stem}"))
    T = old.types
    msg = T["muppet3d_msgs/msg/AnimalPose3DArray"](
        header=T["std_msgs/msg/Header"](
            stamp=T["builtin_interfaces/msg/Time"](sec=7, nanosec=5), frame_id="world"
        ),
        keypoint_names=["a"],
        cameras=["cam0"],
        animals=[],
    )
    with BagWriter(tmp_path / "old", old) as writer:
        writer.add_topic("/muppet3d/poses", "muppet3d_msgs/msg/AnimalPose3DArray")
        writer.write("/muppet3d/poses", 1, msg)
    with BagReader(tmp_path / "old") as reader:
        decoded = reader.decode(next(reader.messages()))
    assert decoded.header.stamp.sec == 7 and list(decoded.cameras) == ["cam0"]


# AnimalPose3D as recorded before the masks, velocities and head: NaN marks what is missing.
_MASKLESS_ANIMAL = """int64 id
uint8 state
geometry_msgs/Point[] keypoints
float32[] confidence
uint8[] num_views
float32 reprojection_error
"""


def test_poses_recorded_before_the_masks_read_with_nan(tmp_path: Path) -> None:
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    from muppet3d_ros.bag.typestore import find_msg_dir
    from muppet3d_ros.eval.recorded import read_recorded_poses

    old = get_typestore(Stores.ROS2_JAZZY)
    old.register(get_types_from_msg(_MASKLESS_ANIMAL, "muppet3d_ros/msg/AnimalPose3D"))
    array = (find_msg_dir() / "AnimalPose3DArray.msg").read_text()
    old.register(get_types_from_msg(array, "muppet3d_ros/msg/AnimalPose3DArray"))
    T = old.types
    keypoints = [T["geometry_msgs/msg/Point"](x=0.1 * i, y=0.0, z=0.2) for i in range(9)]
    keypoints[4] = T["geometry_msgs/msg/Point"](x=np.nan, y=np.nan, z=np.nan)
    animal = T["muppet3d_ros/msg/AnimalPose3D"](
        id=3,
        state=1,
        keypoints=keypoints,
        confidence=np.full(9, 0.5, np.float32),
        num_views=np.array([3, 2, 2, 3, 0, 4, 4, 2, 2], np.uint8),
        reprojection_error=np.float32("nan"),
    )
    msg = T["muppet3d_ros/msg/AnimalPose3DArray"](
        header=T["std_msgs/msg/Header"](
            stamp=T["builtin_interfaces/msg/Time"](sec=7, nanosec=5), frame_id="world"
        ),
        keypoint_names=list(PIGEON.keypoints),
        cameras=["cam0"],
        animals=[animal],
        frame_sets_shed=0,
    )
    with BagWriter(tmp_path / "old", old) as writer:
        writer.add_topic("/muppet3d/poses", "muppet3d_ros/msg/AnimalPose3DArray")
        writer.write("/muppet3d/poses", 1, msg)
    (poses,) = read_recorded_poses(tmp_path / "old")
    assert poses.ids.tolist() == [3] and poses.num_views[0].tolist() == [3, 2, 2, 3, 0, 4, 4, 2, 2]
    assert np.isnan(poses.keypoints[0, 4]).all() and np.isfinite(poses.keypoints[0, 5]).all()
    assert poses.keypoints[0, 5, 0] == pytest.approx(0.5) and np.isnan(poses.reproj_error[0])
