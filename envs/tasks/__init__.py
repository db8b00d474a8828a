"""The tasks' environment side: one [`Task`][] object per task, registered by name.

``get_task(scenario.task)`` is how the core, the views and the interface reach what a task changes
([`envs.tasks.base`][]).  Importing this package registers the built-in tasks, the wheel-speed task
first ([`envs.tasks.wheel_speed`][], [`envs.tasks.formation`][]); a new task is one module that
subclasses [`Task`][] and calls [`register_task`][] (docs/development.md, "Adding a task").
"""

from __future__ import annotations

from envs.tasks.base import Task, TaskState
from envs.tasks.registry import get_task, register_task, task_names, unregister_task

# isort: off
# Registration order is the order of task_names() (and of error messages): the wheel-speed task first.
from envs.tasks import wheel_speed as wheel_speed
from envs.tasks import formation as formation
# isort: on

__all__ = ["Task", "TaskState", "get_task", "register_task", "task_names", "unregister_task"]
