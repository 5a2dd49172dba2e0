"""`muppet3d bench` output: the markdown table and the plot."""

from __future__ import annotations

from pathlib import Path

import cv2
import pytest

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


def test_fusion_step_ab_compares_the_tree_with_a_revision() -> None:
    """The A/B script times this tree against a revision's worktree and removes it again."""
    import re
    import subprocess
    import sys

    root = Path(__file__).resolve().parent.parent
    if not (root / ".git").exists():
        pytest.skip("not a git checkout: no revision to compare with")
    worktrees = subprocess.run(
        ["git", "-C", str(root), "worktree", "list"], capture_output=True, text=True, check=True
    ).stdout
    out = subprocess.run(
        [sys.executable, str(root / "scripts" / "fusion_step_ab.py"), "HEAD", "--rounds", "2"],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert out.returncode == 0, out.stderr
    found = re.search(
        r"this tree / HEAD: fastest passes ([0-9.]+), median .* ([0-9.]+) \(", out.stdout
    )
    assert found, out.stdout
    assert all(0.2 < float(v) < 5.0 for v in found.groups()), out.stdout
    after = subprocess.run(
        ["git", "-C", str(root), "worktree", "list"], capture_output=True, text=True, check=True
    ).stdout
    assert after == worktrees
