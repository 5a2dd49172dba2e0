"""Simulator speed: motion + ground truth, rendering, JPEG encoding and the whole bag export."""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import cv2

from muppet3d_ros.sim.export import JPEG_QUALITY, export
from muppet3d_ros.sim.render import Renderer
from muppet3d_ros.sim.scenario import Scenario
from muppet3d_ros.sim.sequence import generate


def run_bench(quick: bool) -> list[dict]:
    """One row per stage for a 4-camera 640x360 30 fps run of 10 birds (10 s; 2 s if quick).

    ``total_s`` is wall-clock time, ``cpu_s`` this process's CPU time (the two
    differ when other jobs share the cores).
    """
    duration = 2.0 if quick else 10.0
    scenario = Scenario(n_animals=10, duration_s=duration)
    t0, c0 = time.perf_counter(), time.process_time()
    seq = generate(scenario)
    t_gen, c_gen = time.perf_counter() - t0, time.process_time() - c0
    renderer = Renderer(seq.rig, len(seq.ids), scenario.seed)
    n = min(seq.n_frames, 60)
    t0, c0 = time.perf_counter(), time.process_time()
    images = [renderer.render(seq, t, c) for t in range(n) for c in range(len(seq.rig))]
    t_render = (time.perf_counter() - t0) / len(images)
    c_render = (time.process_time() - c0) / len(images)
    t0 = time.perf_counter()
    for image in images:
        cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
    t_jpeg = (time.perf_counter() - t0) / len(images)
    with tempfile.TemporaryDirectory() as tmp:
        t0, c0 = time.perf_counter(), time.process_time()
        export(seq, Path(tmp) / "out", detections=True)
        t_export, c_export = time.perf_counter() - t0, time.process_time() - c0
        size = sum(f.stat().st_size for f in (Path(tmp) / "out" / "bag").iterdir())
    n_images = seq.n_frames * len(seq.rig)
    return [
        {
            "stage": "motion + ground truth",
            "frames": seq.n_frames,
            "total_s": t_gen,
            "cpu_s": c_gen,
        },
        {"stage": "render one image", "ms": 1000 * t_render, "cpu_ms": 1000 * c_render},
        {"stage": "JPEG one image", "ms": 1000 * t_jpeg},
        {
            "stage": "export with images + detections",
            "frames": seq.n_frames,
            "images": n_images,
            "total_s": t_export,
            "cpu_s": c_export,
            "ms": 1000 * t_export / n_images,
            "cpu_ms": 1000 * c_export / n_images,
            "bag_MB": size / 1e6,
        },
        {
            "stage": "simulate + export, all",
            "duration_s": duration,
            "total_s": t_gen + t_export,
            "cpu_s": c_gen + c_export,
        },
    ]
