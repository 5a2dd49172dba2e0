"""Where the real recordings are: ``shared/realdata`` beside this repository.

A check clone (``git clone . "$(mktemp -d)"``) has no ``shared/`` beside it;
there the folder beside the repository it was cloned from is taken.
"""

from __future__ import annotations

import subprocess
from pathlib import Path

_REPO = Path(__file__).resolve().parents[1]


def _find() -> Path:
    beside = _REPO.parent / "shared" / "realdata"
    if beside.is_dir():
        return beside
    origin = subprocess.run(
        ["git", "config", "--get", "remote.origin.url"],
        cwd=_REPO,
        capture_output=True,
        text=True,
        check=False,
    ).stdout.strip()
    if origin and Path(origin).is_dir():
        cloned_from = Path(origin).resolve().parent / "shared" / "realdata"
        if cloned_from.is_dir():
            return cloned_from
    return beside


#: The recordings' folder (see the module docstring); tests name files below it.
REALDATA = _find()
