"""The tasks' scoring sides by name: ``register_scoring(s)`` once per task module, ``get_scoring(name)`` else."""

from __future__ import annotations

from evaluation.tasks.base import TaskScoring

_SCORING: dict[str, TaskScoring] = {}


def register_scoring(scoring: TaskScoring, *, replace: bool = False) -> TaskScoring:
    """Register ``scoring`` under ``scoring.name`` (``ValueError`` if the name is taken, unless ``replace``)."""
    if not isinstance(scoring, TaskScoring) or not scoring.name:
        raise ValueError(f"a task's scoring must be a TaskScoring with a name, got {scoring!r}")
    if scoring.name in _SCORING and not replace and _SCORING[scoring.name] is not scoring:
        raise ValueError(f"the scoring of task {scoring.name!r} is already registered")
    _SCORING[scoring.name] = scoring
    return scoring


def unregister_scoring(name: str) -> None:
    """Remove the scoring of task ``name`` (for tests that register their own)."""
    _SCORING.pop(name, None)


def scored_tasks() -> tuple[str, ...]:
    """The tasks with a registered scoring side, in registration order."""
    return tuple(_SCORING)


def get_scoring(name: str) -> TaskScoring:
    """The scoring side of task ``name``; ``ValueError`` naming the known tasks otherwise."""
    scoring = _SCORING.get(name) if isinstance(name, str) else None
    if scoring is None:
        raise ValueError(f"no scoring for task {name!r}; tasks with one are {', '.join(_SCORING)}")
    return scoring
