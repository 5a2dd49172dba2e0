"""Changes of the identity table as structured events: a kind, the identities, the text.

An :class:`IdentityEvent` is the event's human-readable text (a ``str``: logs,
reports and string-array message fields take it as they took the text before)
that also carries its :class:`IdentityEventKind` and the identities it is about,
so a program tells a retirement from a reset without parsing the text.
"""

from __future__ import annotations

from collections.abc import Iterable
from enum import IntEnum
from typing import Any


class IdentityEventKind(IntEnum):
    """What happened to the table; the values are stable (a message may carry them).

    ``ids`` of the event (:attr:`IdentityEvent.ids`) for each kind:

    - CREATED: the new identity.
    - RETIRED: the identity, unseen too long.
    - DISSOLVED: the identity, retired because its views kept disagreeing.
    - RESTORED: the retired identity given back to an animal that reappeared;
      where it settles a provisional choice (once the animal's bones are
      learned again), then the identity that choice had given it: the animal
      takes over the first from the second, or keeps it where both are one.
    - AMBIGUOUS: the identity given back first, then the others that fit about
      as well (the animal may be any of them).
    - BOUND / UNBOUND: the identity a camera's track was bound to / unbound from.
    - RESET: none (every identity was forgotten).
    - WORLD_FRAME: none (the world frame's up axis and floor became known).
    """

    CREATED = 1
    RETIRED = 2
    DISSOLVED = 3
    RESTORED = 4
    AMBIGUOUS = 5
    BOUND = 6
    UNBOUND = 7
    RESET = 8
    WORLD_FRAME = 9


class IdentityEvent(str):
    """One table change: its text (the ``str`` value), :attr:`kind` and :attr:`ids`.

    Equal to, and hashed as, its text.
    """

    kind: IdentityEventKind
    ids: tuple[int, ...]

    def __new__(cls, kind: IdentityEventKind, text: str, ids: Iterable[int] = ()) -> IdentityEvent:
        event = super().__new__(cls, text)
        event.kind = IdentityEventKind(kind)
        event.ids = tuple(int(i) for i in ids)
        return event

    @property
    def text(self) -> str:
        """The human-readable text, as a plain ``str``."""
        return str.__str__(self)

    def __str__(self) -> str:
        return self.text

    def __repr__(self) -> str:
        return f"IdentityEvent({self.kind.name}, {self.text!r}, ids={self.ids})"

    def __reduce__(self) -> tuple[Any, ...]:
        # str's own pickling would call __new__ with the text alone.
        return (IdentityEvent, (self.kind, self.text, self.ids))


def reset_event(reason: str) -> IdentityEvent:
    """The event of a table reset (every identity forgotten) for ``reason``."""
    return IdentityEvent(IdentityEventKind.RESET, f"{reason}: all identities reset")
