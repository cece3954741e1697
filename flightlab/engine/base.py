"""The interface every engine offers (:class:`Engine`), the outcome of one item, and the guard
that turns a failing task into a failed outcome (with the warnings the task gave)."""
from __future__ import annotations

import warnings
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

from flightlab.errors import FlightlabError, FlightlabWarning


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


def guarded(task: Callable[..., Any], item: Any, *shared: Any) -> tuple[bool, Any, list[str]]:
    """``(True, result, warnings)``, or ``(False, reason, warnings)``: a batch never stops at one item.

    ``warnings`` are the texts of the :class:`~flightlab.errors.FlightlabWarning` the task gave
    (others are shown as usual); :func:`forward_warnings` gives them again where the outcome is read.
    """
    caught: list[str] = []
    shown = warnings.showwarning

    def keep(message, category, filename, lineno, file=None, line=None):
        if issubclass(category, FlightlabWarning):
            caught.append(str(message))
        else:
            shown(message, category, filename, lineno, file, line)

    warnings.showwarning = keep
    try:
        return True, task(item, *shared), caught
    except FlightlabError as exc:
        return False, exc.problem, caught
    except Exception as exc:  # a bug in a reader must not lose the other items' results
        return False, f"unexpected error ({type(exc).__name__}: {exc}); please report it", caught
    finally:
        warnings.showwarning = shown


def forward_warnings(ok: bool, value: Any, given: list[str]) -> tuple[bool, Any]:
    """Give the warnings of a :func:`guarded` outcome in this process; ``(ok, value)``."""
    for text in given:
        warnings.warn(FlightlabWarning(text), stacklevel=2)
    return ok, value
