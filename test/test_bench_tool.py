"""`muppet3d bench` output: the markdown table and the plot."""

from __future__ import annotations

from pathlib import Path

import cv2

from muppet3d_ros.tools.bench import markdown_table, plot


def test_table_and_plot_of_bench_rows(tmp_path: Path) -> None:
    rows = {
        "tracker": [
            {"stage": "Sort.update", "targets": 10, "median_ms": 0.33},
            {"stage": "Sort.update", "targets": 30, "median_ms": 0.82},
        ],
        "pose": [{"stage": "fast", "batch": 4, "ms/image": 7.5, "images/s": 133.0}],
        "empty": [{"stage": "no figure"}],
    }
    table = markdown_table(rows["tracker"])
    assert table.splitlines()[0] == "| stage | targets | median_ms |"
    assert "| Sort.update | 30 | 0.82 |" in table
    plot(rows, tmp_path / "bench.png")
    image = cv2.imread(str(tmp_path / "bench.png"))
    assert image is not None and image.shape[0] > 200
