"""The tasks by name: ``register_task(task)`` once per task module, ``get_task(name)`` everywhere else."""

from __future__ import annotations

from common.registry import Registry
from envs.tasks.base import Task

_TASKS: Registry[Task] = Registry(Task, "a task", "task {name!r} is already registered")


def register_task(task: Task, *, replace: bool = False) -> Task:
    """Register ``task`` under ``task.name`` (``ValueError`` if the name is taken, unless ``replace``)."""
    return _TASKS.register(task, replace=replace)


def unregister_task(name: str) -> None:
    """Remove task ``name`` (for tests that register their own)."""
    _TASKS.unregister(name)


def task_names() -> tuple[str, ...]:
    """The registered tasks, in registration order (the wheel-speed task first)."""
    return _TASKS.names()


def get_task(name: str, where: str = "") -> Task:
    """The task called ``name``; ``ValueError`` naming ``where`` and the known tasks otherwise."""
    task = _TASKS.find(name)
    if task is None:
        prefix = f"{where}: " if where else ""
        raise ValueError(f"{prefix}task must be one of {', '.join(_TASKS.names())}, got {name!r}")
    return task
