"""The wheel-speed task's scoring: the tracking RMSE; success on the windowed error after settling.

Everything but the success rule's quantity is [`TaskScoring`][evaluation.tasks.base.TaskScoring]'s default
(the base is this task's).  The rule and why: [`evaluation.success`][].
"""

from __future__ import annotations

import math
from typing import Any

from evaluation.metrics import SETTLING_ALLOWANCE, SUCCESS_WINDOW
from evaluation.tasks.base import TaskScoring
from evaluation.tasks.registry import register_scoring

#: Default success tolerance of the wheel-speed task: the fraction of the reference's RMS wheel speed.
WHEEL_TOLERANCE = 0.02


class WheelSpeedScoring(TaskScoring):
    """The wheel-speed task's scoring ([`evaluation.success`][], [`evaluation.scoring`][])."""

    name = "wheel_speed"
    default_tolerance = WHEEL_TOLERANCE

    def success_value(self, record: dict[str, Any]) -> float:
        """The episode's ``window_error`` [rad/s]: its worst windowed RMS error after settling.

        ``ValueError`` (one line) for a record made before the windowed rule, which has none.
        """
        if "window_error" not in record:
            raise ValueError(f"record of {record.get('policy', '?')!r} on {record.get('scenario', '?')!r} has no "
                             "window_error (made before the windowed success rule): re-run its evaluation")
        value = float(record["window_error"])
        return value if math.isfinite(value) else math.inf

    def rule_text(self, tolerance: float) -> str:
        """The windowed rule: every 1 s window after settling within the band."""
        return (f"the RMS tracking error of every robot and wheel over every {SUCCESS_WINDOW:g} s window, after "
                f"{SETTLING_ALLOWANCE:g} s of settling from the start and from each event's onset and end, at most "
                f"{100 * tolerance:g} % of the RMS of the leader's reference wheel speeds")


WHEEL_SPEED_SCORING = register_scoring(WheelSpeedScoring())
