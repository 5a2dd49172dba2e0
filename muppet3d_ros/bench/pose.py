"""Pose-model speed: the fast model at batch 1 and 4 and with the flip test, in PyTorch and
ONNX Runtime (with the accuracy of each on held-out frames), the YOLO-pose and top-down
decoders on the fast network re-headed into those layouts, KeypointRCNN default vs tuned
settings.

Images are rendered simulator frames (640x360). The fast model runs with the
shipped weights; KeypointRCNN with seeded random weights in the upstream
layout (no checkpoint ships; speed does not depend on the weight values, and
a random model's low scores are why its score threshold is lowered here).
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from ..models.factory import default_weights, load_estimator
from ..models.keypoint_rcnn import build_keypoint_rcnn, save_upstream_checkpoint


def _images(n: int, birds: int = 10) -> list[np.ndarray]:
    from ..sim.render import Renderer
    from ..sim.scenario import Scenario
    from ..sim.sequence import generate

    seq = generate(Scenario(n_animals=birds, duration_s=0.2, seed=7))
    renderer = Renderer(seq.rig, len(seq.ids), seed=7)
    return [renderer.render(seq, t % seq.n_frames, t % len(seq.rig)) for t in range(n)]


def _time(estimator, images: list[np.ndarray], batch: int, repeats: int) -> tuple[float, float]:
    """Wall and CPU seconds per image, best of ``repeats`` passes in batches of ``batch``.

    CPU time (all threads of this process) is what a shared machine cannot
    hide: wall time grows with other load, CPU time does not.
    """
    estimator.predict(images[:batch])  # warm-up
    wall = cpu = float("inf")
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        for i in range(0, len(images), batch):
            estimator.predict(images[i : i + batch])
        wall = min(wall, (time.perf_counter() - t0) / len(images))
        cpu = min(cpu, (time.process_time() - c0) / len(images))
    return wall, cpu


def _row(name: str, settings: str, batch: int, t: tuple[float, float], **extra: object) -> dict:
    return {
        "stage": name,
        "settings": settings,
        "batch": batch,
        "ms/image": t[0] * 1e3,
        "images/s": 1.0 / t[0],
        "cpu ms/image": t[1] * 1e3,
        **extra,
    }


def _held_out(n: int) -> tuple[list[np.ndarray], list]:
    """``n`` views of a scene the shipped weights were not trained on (seeds 0-39 were)."""
    from ..sim.render import Renderer
    from ..sim.scenario import Scenario
    from ..sim.sequence import generate

    seq = generate(Scenario(n_animals=10, duration_s=1.0, seed=1000))
    renderer = Renderer(seq.rig, len(seq.ids), seed=1000)
    step = max(1, seq.n_frames * len(seq.rig) // n)
    views = [divmod(i, len(seq.rig)) for i in range(0, seq.n_frames * len(seq.rig), step)][:n]
    return [renderer.render(seq, t, c) for t, c in views], [
        seq.gt_detections(t, c) for t, c in views
    ]


def _backend_rows(fast, images: list[np.ndarray], quick: bool) -> list[dict]:
    """The fast model in PyTorch and ONNX Runtime, and the other labs' layouts, batch 4 and
    2 threads, timed in alternation (a shared machine's load falls on all alike), with
    their accuracy on held-out frames."""
    from ..models.evaluate import pose_accuracy
    from ..models.onnx_export import export_layout

    weights = default_weights("fast")
    threads = torch.get_num_threads()
    torch.set_num_threads(2)
    test_images, truth = _held_out(16 if quick else 48)
    with tempfile.TemporaryDirectory() as tmp:
        models = {
            "fast (torch)": fast,
            "fast (onnxruntime)": load_estimator(
                "fast", weights, backend="onnxruntime", threads=2, device="cpu"
            ),
        }
        for layout in ("yolo_pose", "top_down"):
            card = export_layout(weights, layout, Path(tmp) / layout)
            models[f"{layout} (onnxruntime)"] = load_estimator(
                "onnx", card, threads=2, device="cpu"
            )
        best = {name: (float("inf"), float("inf")) for name in models}
        for _ in range(3 if quick else 6):
            for name, est in models.items():
                t = _time(est, images, 4, 1)
                best[name] = min(best[name], t)
        rows = []
        for name, est in models.items():
            acc = pose_accuracy(
                [
                    d
                    for i in range(0, len(test_images), 4)
                    for d in est.predict(test_images[i : i + 4])
                ],
                [t.boxes for t in truth],
                [t.keypoints for t in truth],
            )
            rows.append(
                _row(
                    name,
                    f"threads 2, vs torch same run; PCK on {len(test_images)} held-out views",
                    4,
                    best[name],
                    speedup=best["fast (torch)"][0] / best[name][0],
                    pck10=acc["pck10"],
                    median_px=acc["median_px"],
                )
            )
    torch.set_num_threads(threads)
    return rows


def run_bench(quick: bool) -> list[dict]:
    rows = []
    images = _images(8)
    fast = load_estimator("fast", default_weights("fast"), device="cpu")
    size = "x".join(str(v) for v in fast.input_size)
    threads = torch.get_num_threads()
    # One thread too: on a loaded machine extra threads spin, and a node per camera
    # (or a GPU) is the usual way to scale.
    for n_threads in sorted({1, threads}):
        torch.set_num_threads(n_threads)
        for batch in (1, 4):
            s = _time(fast, images, batch, 2 if quick else 5)
            rows.append(_row("fast (torch)", f"input {size}, threads {n_threads}", batch, s))
    torch.set_num_threads(threads)
    rows += _backend_rows(fast, images, quick)
    # The flip test, against the plain model timed just before it.
    flipped = load_estimator("fast", default_weights("fast"), device="cpu", flip_test=True)
    plain = _time(fast, images, 4, 2 if quick else 5)
    flip = _time(flipped, images, 4, 2 if quick else 5)
    rows.append(
        _row("fast (torch)", f"input {size}, flip test", 4, flip, speedup=plain[0] / flip[0])
    )
    # Bottom-up: the network's cost does not depend on the birds, the decoding does.
    # 25 birds is about what the simulated arena's floor holds without overlap.
    for birds in (1, 2, 5, 10, 25) if not quick else (1, 10, 25):
        s = _time(fast, _images(8, birds), 4, 2 if quick else 5)
        rows.append(_row("fast (torch)", f"input {size}, {birds} birds", 4, s, birds=birds))

    n = 1 if quick else 2
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "keypointrcnn.pth"
        torch.manual_seed(0)
        save_upstream_checkpoint(build_keypoint_rcnn(), path)
        common = {"device": "cpu", "score_threshold": 0.3, "max_animals": 10}
        default = load_estimator("keypoint_rcnn", path, preset="default", **common)
        base = _time(default, images[:n], 1, 1)
        rows.append(_row("keypoint_rcnn", "default (short side 800)", 1, base, speedup=1.0))
        tuned = load_estimator("keypoint_rcnn", path, preset="tuned", **common)
        s = _time(tuned, images[:n], n, 1)
        rows.append(_row("keypoint_rcnn", "tuned (short side 800)", n, s, speedup=base[0] / s[0]))
        native = load_estimator(
            "keypoint_rcnn", path, preset="tuned", min_size=360, max_size=640, **common
        )
        s = _time(native, images[: 2 * n], 2 * n, 1)
        rows.append(
            _row("keypoint_rcnn", "tuned, native 640x360", 2 * n, s, speedup=base[0] / s[0])
        )
    return rows
