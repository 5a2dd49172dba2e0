"""The error every reader and writer of :mod:`muppet3d_ros.io` raises for bad input."""

from __future__ import annotations


class InputError(ValueError):
    """A recording or result file that cannot be read as given.

    The text names the file, what is wrong with it and how to fix it.
    """
