"""Checks of a calibration as a file: is this a rig that can exist and see one volume?

:func:`calibration_problems` looks at a loaded :class:`~muppet3d_ros.core.camera.Rig`
and lists what is likely wrong with it, each as a :class:`Problem` that names
the cameras and says how to fix it:

- ``duplicate``: two cameras at the same place looking the same way, most often
  one camera's section copied over another's (identical extrinsics are an error,
  near-identical ones a warning).
- ``facing_away``: a camera that does not look at the volume the other cameras
  look at (:func:`common_volume`, where their optical axes pass closest
  together): an error when that volume is behind it, a warning when it is in
  front but outside its field of view.
- ``unit``: the rig's span is no room's (a unit read as the wrong one), or one
  camera stands tens of times farther from the common volume than the others
  (its translation in another unit).
- ``intrinsics``: a focal length no lens gives for the image size, or a
  principal point outside the image.

The data can say more than the file: :mod:`muppet3d_ros.core.view_consistency`
measures how far each camera's views land from what the others agree on.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from itertools import combinations
from typing import Literal

import numpy as np

from muppet3d_ros.core.camera import Camera, Rig

#: Plausible span of a rig's camera centres (m): a loft or a lab room, not a
#: tabletop of millimetres nor kilometres (a unit read as the wrong one is 1000x off).
PLAUSIBLE_RIG_SPAN_M = (0.05, 100.0)
#: Plausible fx / image width: a horizontal field of view between about 2 and 170 degrees.
PLAUSIBLE_FOCAL_PER_WIDTH = (0.05, 30.0)
#: Centres closer than this fraction of the rig's span count as one place.
COINCIDENT_SPAN_FRACTION = 0.01
#: Orientations closer than this (degrees) count as looking the same way.
COINCIDENT_ANGLE_DEG = 2.0
#: Relative difference below which two calibrations count as the same numbers
#: (a copy written out with fewer digits still matches).
IDENTICAL_RTOL = 1e-9
#: A camera this many times farther from (or nearer to) the common volume than
#: the others' median distance is taken for a translation in another unit; real
#: rigs mix near and far cameras by a few times, unit slips by 10, 100 or 1000.
DISTANCE_RATIO_LIMIT = 30.0
#: Axes this close to parallel (smallest over largest eigenvalue of the
#: closest-point system) meet at infinity: the common volume is a direction.
PARALLEL_AXES_CONDITION = 1e-6
#: Most reweighting rounds of :func:`common_volume` (it settles in a handful).
ROBUST_ITERATIONS = 30

Severity = Literal["warn", "error"]


@dataclass(frozen=True)
class Problem:
    """One thing wrong with a calibration.

    Attributes:
        kind: ``duplicate``, ``facing_away``, ``unit`` or ``intrinsics``.
        cameras: the cameras involved (empty for the rig as a whole).
        text: what is wrong and how to fix it.
        severity: ``error`` (the rig cannot be right) or ``warn`` (it is odd;
            it can be so on purpose).
    """

    kind: str
    cameras: tuple[str, ...]
    text: str
    severity: Severity

    def __str__(self) -> str:
        return f"{self.severity} [{self.kind}] {self.text}"


def _rotation_angle_deg(Ra: np.ndarray, Rb: np.ndarray) -> float:
    cos = (np.trace(Ra @ Rb.T) - 1.0) / 2.0
    return float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    return bool(np.allclose(a, b, rtol=IDENTICAL_RTOL, atol=0.0))


def _duplicates(rig: Rig, span: float) -> list[Problem]:
    problems = []
    for a, b in combinations(rig, 2):
        apart = float(np.linalg.norm(a.center - b.center))
        angle = _rotation_angle_deg(a.R, b.R)
        if _same(a.R, b.R) and _same(a.t, b.t):
            also = (
                " and intrinsics"
                if _same(a.K, b.K)
                and _same(a.dist, b.dist)
                and (a.width, a.height) == (b.width, b.height)
                else ""
            )
            problems.append(
                Problem(
                    "duplicate",
                    (a.name, b.name),
                    f"cameras {a.name!r} and {b.name!r} have identical extrinsics{also}: one "
                    "camera's calibration was most likely copied over the other's; restore the "
                    f"right section for each from the calibration's output, or recalibrate",
                    "error",
                )
            )
        elif apart <= COINCIDENT_SPAN_FRACTION * span and angle <= COINCIDENT_ANGLE_DEG:
            problems.append(
                Problem(
                    "duplicate",
                    (a.name, b.name),
                    f"cameras {a.name!r} and {b.name!r} stand {apart:.3g} m apart "
                    f"({apart / span:.1%} of the rig's span) and look within {angle:.2f} deg "
                    "of the same way: two cameras cannot share a place, so one of them most "
                    "likely carries the other's extrinsics; check both against the "
                    "calibration's output",
                    "warn",
                )
            )
    return problems


def _axis(cam: Camera) -> np.ndarray:
    """The optical axis (camera z) in world coordinates."""
    return cam.R[2]


@dataclass(frozen=True)
class CommonVolume:
    """Where a rig's cameras look together (see :func:`common_volume`).

    Attributes:
        centre: the point where the optical axes pass closest together, or, where
            they are near-parallel (they meet at infinity), the unit direction
            the cameras look along on average.
        finite: whether ``centre`` is a point (else a direction).
        radius: median distance of the axes from ``centre`` (0 for a direction):
            how far apart the cameras aim within the volume.
    """

    centre: np.ndarray
    finite: bool
    radius: float


def common_volume(cameras: Sequence[Camera]) -> CommonVolume:
    """Where the cameras' optical axes pass closest together, robustly.

    Least squares over the axes' distances, reweighted (Cauchy, scale the
    median distance) so that one camera placed or aimed far off does not drag
    the point away from where the others meet. An axis is a whole line here,
    so a camera turned to face the other way leaves the point where it was.
    """
    axes = np.array([_axis(c) for c in cameras])
    centres = np.array([c.center for c in cameras])
    proj = np.eye(3)[None] - axes[:, :, None] * axes[:, None, :]  # (C, 3, 3) off-axis parts
    largest = np.linalg.eigvalsh(proj.sum(axis=0))
    if largest[0] <= PARALLEL_AXES_CONDITION * largest[-1]:
        mean = axes.mean(axis=0)
        norm = float(np.linalg.norm(mean))
        return CommonVolume(mean / norm if norm > 0 else axes[0], False, 0.0)
    span = float(np.ptp(centres, axis=0).max()) or 1.0

    def off_axes(x: np.ndarray) -> np.ndarray:
        return np.linalg.norm(np.einsum("cij,cj->ci", proj, x - centres), axis=1)

    w = np.ones(len(axes))
    point = centres.mean(axis=0)
    for _ in range(ROBUST_ITERATIONS):
        A = np.einsum("c,cij->ij", w, proj)
        if np.linalg.eigvalsh(A)[0] <= PARALLEL_AXES_CONDITION * largest[-1]:
            break  # the axes kept would be parallel: stay with the last point
        new = np.linalg.solve(A, np.einsum("c,cij,cj->i", w, proj, centres))
        moved = float(np.linalg.norm(new - point))
        point = new
        if moved <= 1e-12 * span:
            break
        off = off_axes(point)
        scale = max(float(np.median(off)), 1e-9 * span)
        w = 1.0 / (1.0 + (off / scale) ** 2)
    return CommonVolume(point, True, float(np.median(off_axes(point))))


def _others_volumes(rig: Rig) -> list[CommonVolume]:
    """Per camera, :func:`common_volume` of the other cameras (of both, in a two-camera rig).

    The others' volume, so that a camera aimed or placed wrongly does not move
    what it is judged by.
    """
    if len(rig) < 3:
        return [common_volume(list(rig))] * len(rig)
    return [common_volume([c for c in rig if c is not cam]) for cam in rig]


def _facing(rig: Rig, volumes: list[CommonVolume]) -> list[Problem]:
    problems = []
    for cam, volume in zip(rig, volumes, strict=True):
        if volume.finite:
            offset = volume.centre - cam.center
            distance = float(np.linalg.norm(offset))
            # The angle the volume spans as seen from the camera: where the others
            # aim at different parts of it, a camera may see one part only.
            slack = np.degrees(np.arctan2(volume.radius, distance))
        else:
            offset, slack = volume.centre, 0.0
        x, y, z = cam.R @ offset
        if not np.linalg.norm([x, y, z]) > 0:
            continue
        angle = float(np.degrees(np.arctan2(np.hypot(x, y), z)))
        where = (
            "where the others' optical axes meet" if volume.finite else "the way the others look"
        )
        if angle - slack > 90:
            problems.append(
                Problem(
                    "facing_away",
                    (cam.name,),
                    f"camera {cam.name!r} faces away from the volume the other cameras see: "
                    f"{where} lies {angle:.0f} deg off its optical axis, behind it; its rotation "
                    "is most likely inverted (world-to-camera written as camera-to-world) or "
                    "belongs to another camera; check R/rvec against the calibration's output",
                    "error",
                )
            )
            continue
        # The field of view of a pinhole without distortion, centred: far outside the
        # calibrated field the lens polynomial means nothing, and a principal point
        # that is off is the intrinsics check's to report, not a sign of aim.
        half_x = np.degrees(np.arctan2(cam.width / 2, cam.K[0, 0]))
        half_y = np.degrees(np.arctan2(cam.height / 2, cam.K[1, 1]))
        across = np.degrees(np.abs(np.arctan2([x, y], z)))
        if across[0] > half_x + slack or across[1] > half_y + slack:
            problems.append(
                Problem(
                    "facing_away",
                    (cam.name,),
                    f"camera {cam.name!r} does not see the volume the other cameras see: "
                    f"{where} lies {angle:.0f} deg off its optical axis, outside its field of "
                    f"view ({2 * half_x:.0f} x {2 * half_y:.0f} deg); check its rotation, or "
                    "leave it out if it looks at something else on purpose",
                    "warn",
                )
            )
    return problems


def _units(
    rig: Rig, centres: np.ndarray, span: float, volumes: list[CommonVolume]
) -> list[Problem]:
    problems = []
    lo, hi = PLAUSIBLE_RIG_SPAN_M
    if len(rig) >= 2 and span < lo:
        problems.append(
            Problem(
                "unit",
                (),
                f"camera centres are at most {span * 1000:.3g} mm apart; translations are likely "
                "in a larger unit than assumed (metres read as millimetres?): give the file's "
                "unit (metres per unit) when loading it",
                "error",
            )
        )
    elif span > hi:
        problems.append(
            Problem(
                "unit",
                (),
                f"camera centres are up to {span:.4g} m apart; translations are likely in a "
                "smaller unit than assumed (millimetres read as metres?): give the file's unit "
                "(metres per unit) when loading it",
                "error",
            )
        )
    if len(rig) < 3:
        return problems
    for i, (cam, volume) in enumerate(zip(rig, volumes, strict=True)):
        if not volume.finite:
            continue
        distance = np.linalg.norm(centres - volume.centre, axis=1)
        others = float(np.median(np.delete(distance, i)))
        ratio = distance[i] / others if others > 0 else np.inf
        if not 1 / DISTANCE_RATIO_LIMIT <= ratio <= DISTANCE_RATIO_LIMIT:
            problems.append(
                Problem(
                    "unit",
                    (cam.name,),
                    f"camera {cam.name!r} stands {ratio:.3g} times as far from the common volume "
                    f"as the others ({distance[i]:.4g} against a median {others:.4g} m): "
                    "its translation is likely in another unit than theirs; write every "
                    "camera's t in one unit",
                    "error",
                )
            )
    return problems


def _intrinsics(rig: Rig) -> list[Problem]:
    problems = []
    lo, hi = PLAUSIBLE_FOCAL_PER_WIDTH
    for c in rig:
        fx, cx, cy = c.K[0, 0], c.K[0, 2], c.K[1, 2]
        if not lo <= fx / c.width <= hi:
            problems.append(
                Problem(
                    "intrinsics",
                    (c.name,),
                    f"camera {c.name!r}: focal length fx = {fx:.4g} px for an image {c.width} px "
                    "wide is implausible (K in millimetres, or a wrong image size?): give K in "
                    "pixels of the image the camera publishes",
                    "warn",
                )
            )
        if not (0 <= cx <= c.width and 0 <= cy <= c.height):
            problems.append(
                Problem(
                    "intrinsics",
                    (c.name,),
                    f"camera {c.name!r}: principal point ({cx:.1f}, {cy:.1f}) lies outside the "
                    f"{c.width}x{c.height} image (K calibrated at another resolution?): scale K "
                    "to the published image size, or give that size",
                    "warn",
                )
            )
    return problems


def calibration_problems(rig: Rig) -> list[Problem]:
    """Everything that looks wrong with ``rig`` as a calibration (empty: nothing found).

    Problems come grouped by kind, in the order of the module docstring. An
    ``error`` means the rig cannot be right; a ``warn`` that it is odd, which
    a rig can be on purpose.
    """
    centres = np.array([c.center for c in rig]).reshape(-1, 3)
    span = float(np.linalg.norm(centres[:, None] - centres[None], axis=-1).max(initial=0.0))
    volumes = _others_volumes(rig) if len(rig) >= 2 else []
    return (
        _duplicates(rig, span)
        + _facing(rig, volumes)
        + _units(rig, centres, span, volumes)
        + _intrinsics(rig)
    )
