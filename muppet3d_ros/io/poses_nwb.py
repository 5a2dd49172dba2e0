"""Fused 3D poses as an NWB file with ndx-pose (pynwb).

Layout, in the processing module ``behavior``:

- ``Skeletons`` holding one ``Skeleton`` named after the skeleton: its
  keypoint names (``nodes``) and ``edges`` (pairs of node indices);
- per identity a ``PoseEstimation`` ``animal_<id>`` linked to that skeleton,
  holding one ``PoseEstimationSeries`` per keypoint (named after it): ``data``
  ``(T, 3)`` in metres in the rig calibration's world frame (NaN where
  missing), ``confidence`` ``(T,)`` (0 where missing), and ``timestamps`` in
  seconds since the session start (the series of one animal share the first
  one's timestamps).

The session starts at the first pose's stamp, rounded down to the second (NWB
keeps the start time to the microsecond, the offsets keep every stamp to the
nanosecond).
"""

from __future__ import annotations

import uuid
from datetime import UTC, datetime
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

import numpy as np

from muppet3d_ros.core.keypoints import Skeleton
from muppet3d_ros.io.errors import InputError
from muppet3d_ros.io.poses import PoseRows

MODULE = "behavior"
CONFIDENCE_DEFINITION = (
    "mean confidence of the 2D keypoints the 3D point was triangulated from, 0 where missing"
)


def _software_version() -> str:
    try:
        return version("muppet3d_ros")
    except PackageNotFoundError:
        return "unknown"


def write_poses_nwb(
    rows: PoseRows,
    skeleton: Skeleton,
    path: str | Path,
    session_description: str = "3D poses of animals tracked by muppet3d_ros",
) -> None:
    """Write ``rows`` (in ``skeleton``'s order) as the NWB file described above."""
    from ndx_pose import PoseEstimation, PoseEstimationSeries, Skeletons
    from ndx_pose import Skeleton as NwbSkeleton
    from pynwb import NWBHDF5IO, NWBFile

    if rows.keypoint_names != skeleton.keypoints:
        raise InputError(
            f"poses name keypoints {list(rows.keypoint_names)}, skeleton {skeleton.name!r} "
            f"{list(skeleton.keypoints)}; read the poses with this skeleton"
        )
    if not len(rows):
        raise InputError("no poses to write: the input holds no animal in any frame")
    if skeleton.num_keypoints > np.iinfo(np.uint8).max + 1:
        raise InputError(
            f"skeleton {skeleton.name!r} has {skeleton.num_keypoints} keypoints; ndx-pose stores "
            "edges as uint8 node indices, so at most 256"
        )
    start_s = int(rows.stamps_ns.min() // 1_000_000_000)
    nwb = NWBFile(
        session_description=session_description,
        identifier=str(uuid.uuid4()),
        session_start_time=datetime.fromtimestamp(start_s, tz=UTC),
    )
    module = nwb.create_processing_module(name=MODULE, description="fused 3D poses")
    nwb_skeleton = NwbSkeleton(
        name=skeleton.name,
        nodes=list(skeleton.keypoints),
        edges=np.array(skeleton.edges, dtype=np.uint8).reshape(-1, 2),
    )
    module.add(Skeletons(skeletons=[nwb_skeleton]))
    for animal in np.unique(rows.ids):
        mine = rows.ids == animal
        times = (rows.stamps_ns[mine] - start_s * 1_000_000_000) / 1e9
        series: list = []
        for k, name in enumerate(skeleton.keypoints):
            series.append(
                PoseEstimationSeries(
                    name=name,
                    description=f"{name} of animal {animal}",
                    data=rows.keypoints[mine, k],
                    unit="m",
                    reference_frame="the rig calibration's world frame (origin and axes), metres",
                    timestamps=series[0] if series else times,
                    confidence=rows.confidence[mine, k],
                    confidence_definition=CONFIDENCE_DEFINITION,
                )
            )
        module.add(
            PoseEstimation(
                name=f"animal_{animal}",
                pose_estimation_series=series,
                description=f"3D pose of animal {animal}, fused across the rig's cameras",
                source_software="muppet3d_ros",
                source_software_version=_software_version(),
                skeleton=nwb_skeleton,
            )
        )
    with NWBHDF5IO(str(path), "w") as io:
        io.write(nwb)
