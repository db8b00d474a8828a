"""The tasks by name: ``register_task(task)`` once per task module, ``get_task(name)`` everywhere else."""

from __future__ import annotations

from envs.tasks.base import Task

_TASKS: dict[str, Task] = {}


def register_task(task: Task, *, replace: bool = False) -> Task:
    """Register ``task`` under ``task.name`` (``ValueError`` if the name is taken, unless ``replace``)."""
    if not isinstance(task, Task) or not task.name:
        raise ValueError(f"a task must be a Task with a name, got {task!r}")
    if task.name in _TASKS and not replace and _TASKS[task.name] is not task:
        raise ValueError(f"task {task.name!r} is already registered")
    _TASKS[task.name] = task
    return task


def unregister_task(name: str) -> None:
    """Remove task ``name`` (for tests that register their own)."""
    _TASKS.pop(name, None)


def task_names() -> tuple[str, ...]:
    """The registered tasks, in registration order (the wheel-speed task first)."""
    return tuple(_TASKS)


def get_task(name: str, where: str = "") -> Task:
    """The task called ``name``; ``ValueError`` naming ``where`` and the known tasks otherwise."""
    task = _TASKS.get(name) if isinstance(name, str) else None
    if task is None:
        prefix = f"{where}: " if where else ""
        raise ValueError(f"{prefix}task must be one of {', '.join(_TASKS)}, got {name!r}")
    return task
