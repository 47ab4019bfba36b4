"""What a scene declares as data: the columns it records and the phases it goes through.

An :class:`Observable` is one column of series.csv (and of run.h5's observables): its name, its
unit and the function of the scene that gives its value after a record's measurements. A
:class:`Phase` is one stretch of a test: what the walls do (said in words for the log and the
docs, done by ``enter`` when the phase begins), what it does before each chunk of steps, and the
condition that ends it. The Runner walks them; a scene lists them in order.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable


@dataclass(frozen=True)
class Observable:
    """One recorded quantity: ``value(scene)`` after each record, in ``unit`` (SI)."""

    name: str
    unit: str
    value: Callable


@dataclass(frozen=True)
class Phase:
    """One phase of a scene.

    walls: what the walls do in this phase, in words.
    enter(scene): sets the walls and controls when the phase begins (None: nothing changes).
    before_chunk(scene): run before each chunk of steps of the phase (a ramp of a target).
    ends(scene): True once the phase is over, checked after each record (None: it lasts until
        the scene is done); at most one phase change happens per record.
    next: the phase that follows (None: the next one in the scene's list).
    """

    name: str
    walls: str
    enter: Callable | None = None
    before_chunk: Callable | None = None
    ends: Callable | None = None
    next: str | None = None
