"""The tasks' scoring sides by name: ``register_scoring(s)`` once per task module, ``get_scoring(name)`` else."""

from __future__ import annotations

from common.registry import Registry
from evaluation.tasks.base import TaskScoring

_SCORING: Registry[TaskScoring] = Registry(TaskScoring, "a task's scoring",
                                           "the scoring of task {name!r} is already registered")


def register_scoring(scoring: TaskScoring, *, replace: bool = False) -> TaskScoring:
    """Register ``scoring`` under ``scoring.name`` (``ValueError`` if the name is taken, unless ``replace``)."""
    return _SCORING.register(scoring, replace=replace)


def unregister_scoring(name: str) -> None:
    """Remove the scoring of task ``name`` (for tests that register their own)."""
    _SCORING.unregister(name)


def scored_tasks() -> tuple[str, ...]:
    """The tasks with a registered scoring side, in registration order."""
    return _SCORING.names()


def get_scoring(name: str) -> TaskScoring:
    """The scoring side of task ``name``; ``ValueError`` naming the known tasks otherwise."""
    scoring = _SCORING.find(name)
    if scoring is None:
        raise ValueError(f"no scoring for task {name!r}; tasks with one are {', '.join(_SCORING.names())}")
    return scoring
