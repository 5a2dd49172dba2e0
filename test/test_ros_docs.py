"""docs/nodes.md is what the nodes declare, and every parameter says what it does."""

from __future__ import annotations

import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

from muppet3d_ros.core.config_docs import attribute_docs, flat_docs
from muppet3d_ros.core.fusion import FusionConfig
from muppet3d_ros.core.sync import SYNC_DEFAULTS, sync_docs

PAGE = Path(__file__).resolve().parents[1] / "docs" / "nodes.md"


@dataclass
class _Example:
    """An example.

    Attributes:
        a: the first, on
            two lines.
        b, c (int): one text for two.

    Notes that are not attributes.
    """

    a: int = 0
    b: int = 1
    c: int = 2


def test_attribute_sections_are_read():
    assert attribute_docs(_Example) == {
        "a": "the first, on two lines.",
        "b": "one text for two.",
        "c": "one text for two.",
    }


def test_every_algorithm_and_sync_parameter_is_described():
    assert all(flat_docs(FusionConfig()).values())
    assert set(sync_docs()) == set(SYNC_DEFAULTS) and all(sync_docs().values())


def test_the_nodes_page_is_current():
    done = subprocess.run(
        [sys.executable, "-m", "muppet3d_ros.cli", "ros-docs", "--check"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr[-2000:]
    page = PAGE.read_text()
    undescribed = [
        line for line in page.splitlines() if line.startswith("| `") and line.endswith("|  |")
    ]
    assert not undescribed, undescribed
