"""The task registry: a name -> factory table, and the topics the registered tasks declare
(the logs write, and the readers read, a task's topics through it). A new task is one module
plus one :func:`register` call (the built-in tasks register themselves on import of this
module)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from iakt_cli.contract import SCHEMAS, TOPICS
from iakt_cli.errors import InvalidChoiceError
from iakt_cli.tasks.base import Task, TaskTopic

_FACTORIES: dict[str, Callable[..., Task]] = {}


def register(name: str, factory: Callable[..., Task]) -> None:
    """Make ``factory(**options)`` available as task ``name`` (replaces an earlier entry)."""
    _FACTORIES[name] = factory


def task_topics() -> dict[str, TaskTopic]:
    """The topics the registered tasks declare (``factory.topics``, a :class:`Task` subclass's
    :attr:`Task.topics`), by name, in order of registration."""
    return {t.name: t for f in _FACTORIES.values() for t in getattr(f, "topics", ())}


def topics() -> dict[str, tuple[str, dict[str, Any]]]:
    """Every topic a log may write -> (schema name, JSON schema): the contract's
    (:mod:`iakt_cli.contract`), then the registered tasks'."""
    own = {t: (s, SCHEMAS[s]) for t, s in TOPICS.items()}
    return {**own, **{n: (t.schema_name, t.schema) for n, t in task_topics().items() if n not in own}}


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
