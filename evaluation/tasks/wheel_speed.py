"""The wheel-speed task's scoring: the tracking RMSE, within 2 % of the reference's RMS wheel speed.

Everything is :class:`~evaluation.tasks.base.TaskScoring`'s default (the base is this task's).
"""

from __future__ import annotations

from evaluation.tasks.base import TaskScoring
from evaluation.tasks.registry import register_scoring

#: Default success tolerance of the wheel-speed task: the fraction of the reference's RMS wheel speed.
WHEEL_TOLERANCE = 0.02


class WheelSpeedScoring(TaskScoring):
    """The wheel-speed task's scoring (:mod:`evaluation.success`, :mod:`evaluation.scoring`)."""

    name = "wheel_speed"
    default_tolerance = WHEEL_TOLERANCE


WHEEL_SPEED_SCORING = register_scoring(WheelSpeedScoring())
