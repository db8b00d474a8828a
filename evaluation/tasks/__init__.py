"""The tasks' evaluation side: one [`TaskScoring`][] per task, registered by the task's name.

``get_scoring(scenario.task)`` (or a record's ``task``) is how the rollout, scoring, the success rule,
the memory estimate and the tables reach what a task changes ([`evaluation.tasks.base`][]).
Importing this package registers the built-in tasks' scoring, the wheel-speed task first; the
environment side of a task is [`envs.tasks`][] (docs/development.md, "Adding a task").
"""

from __future__ import annotations

from evaluation.tasks.base import PRIMARY_SCORE_TEXT, TaskScoring
from evaluation.tasks.registry import get_scoring, register_scoring, scored_tasks, unregister_scoring

# isort: off
# Registration order is the order of scored_tasks(): the wheel-speed task first.
from evaluation.tasks import wheel_speed as wheel_speed
from evaluation.tasks import formation as formation
# isort: on

__all__ = ["PRIMARY_SCORE_TEXT", "TaskScoring", "get_scoring", "register_scoring", "scored_tasks",
           "unregister_scoring"]
