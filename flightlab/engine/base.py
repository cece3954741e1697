"""The interface every engine offers (:class:`Engine`), the outcome of one item, and the guard
that turns a failing task into a failed outcome."""
from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

from flightlab.errors import FlightlabError


@dataclass(frozen=True)
class Outcome:
    """The result of one item.

    Attributes
    ----------
    index : int
        Position of the item in the sequence given to ``map``.
    ok : bool
        Whether the task returned.
    value : object
        The task's return value, or the reason it failed (str).
    """

    index: int
    ok: bool
    value: Any


class Engine(Protocol):
    """What every engine offers."""

    name: str
    start_s: float
    """Seconds it took to start the engine (0 for a pool started lazily)."""

    def map(self, task: Callable[..., Any], items: Sequence[Any], *shared: Any) -> Iterator[Outcome]:
        """Run ``task(item, *shared)`` for every item; yield outcomes as they complete."""

    def close(self) -> None:
        """Release the workers."""


def guarded(task: Callable[..., Any], item: Any, *shared: Any) -> tuple[bool, Any]:
    """``(True, result)``, or ``(False, reason)``: a batch never stops at one item."""
    try:
        return True, task(item, *shared)
    except FlightlabError as exc:
        return False, exc.problem
    except Exception as exc:  # a bug in a reader must not lose the other items' results
        return False, f"unexpected error ({type(exc).__name__}: {exc}); please report it"
