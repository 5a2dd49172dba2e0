"""Descriptions of configuration fields, read from their dataclasses' docstrings.

The configs document each field once, in the ``Attributes:`` section of their
docstring (Google style); the nodes hand those texts to ROS as parameter
descriptions, so ``ros2 param describe`` and docs/nodes.md say what the code
says, without a second copy to keep in step.
"""

from __future__ import annotations

import inspect
import re
from collections.abc import Iterator
from dataclasses import fields, is_dataclass
from typing import Any

# "name: text" or "a, b: text" (one text for several fields), a type in brackets allowed.
_ENTRY = re.compile(r"^(\s*)(\w+(?:,\s*\w+)*)(?:\s*\([^)]*\))?:\s*(.*)$")


def attribute_docs(cls: Any, section: str = "Attributes") -> dict[str, str]:
    """Field name -> its one-paragraph description in ``cls``'s ``Attributes:`` section
    (or another section of entries, such as a class's ``Args:``)."""
    doc = inspect.getdoc(cls) or ""
    lines = doc.splitlines()
    try:
        start = next(i for i, line in enumerate(lines) if line.strip() == f"{section}:")
    except StopIteration:
        return {}
    texts: dict[tuple[str, ...], str] = {}
    names: tuple[str, ...] | None = None
    indent = None
    for line in lines[start + 1 :]:
        here = len(line) - len(line.lstrip())
        m = _ENTRY.match(line)
        if not line.strip():
            names = None
        elif m and (indent is None or here == indent):
            indent, names = here, tuple(n.strip() for n in m.group(2).split(","))
            texts[names] = m.group(3).strip()
        elif names is not None and indent is not None and here > indent:
            texts[names] += " " + line.strip()
        elif indent is not None and here < indent:
            break  # the next section
    # Sphinx roles read as their target's last name.
    return {
        n: re.sub(r":\w+:`~?(?:[\w]+\.)*([\w]+)`", r"\1", text)
        for group, text in texts.items()
        for n in group
    }


def _leaves(config: Any, prefix: str = "") -> Iterator[tuple[str, Any, str, Any]]:
    """``(dotted name, owning dataclass, field name, value)`` of every non-dataclass field
    of a (nested) dataclass, private ones (``_``) left out."""
    for f in fields(config):
        if f.name.startswith("_"):
            continue
        value = getattr(config, f.name)
        if is_dataclass(value):
            yield from _leaves(value, f"{prefix}{f.name}.")
        else:
            yield f"{prefix}{f.name}", config, f.name, value


def flat_fields(config: Any) -> dict[str, Any]:
    """Dotted name -> value of every field of a (nested) dataclass, as ROS parameters name them."""
    return {name: value for name, _, _, value in _leaves(config)}


def flat_docs(config: Any) -> dict[str, str]:
    """Dotted name -> description of every field of a (nested) dataclass, as
    :func:`flat_fields` names them ("" where undocumented)."""
    return {
        name: attribute_docs(type(owner)).get(field, "")
        for name, owner, field, _ in _leaves(config)
    }
