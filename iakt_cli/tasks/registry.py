"""The task registry: a name -> factory table. A new task is one module plus one
:func:`register` call (the built-in tasks register themselves on import of this module)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from iakt_cli.errors import InvalidChoiceError
from iakt_cli.tasks.base import Task

_FACTORIES: dict[str, Callable[..., Task]] = {}


def register(name: str, factory: Callable[..., Task]) -> None:
    """Make ``factory(**options)`` available as task ``name`` (replaces an earlier entry)."""
    _FACTORIES[name] = factory


def names() -> tuple[str, ...]:
    return tuple(sorted(_FACTORIES))


def make_task(name: str, **options: Any) -> Task:
    """A new task instance; :class:`InvalidChoiceError` lists the registered names."""
    try:
        factory = _FACTORIES[name]
    except KeyError:
        raise InvalidChoiceError("task", name, names()) from None
    return factory(**options)


def _register_builtin() -> None:
    from iakt_cli.tasks.planing import PlaningTask
    from iakt_cli.tasks.square import SquareTask

    register("square", SquareTask)
    register("planing", PlaningTask)


_register_builtin()
