"""The paper's task: every robot tracks wheel speeds (the leader its reference, a follower the robot ahead's).

It adds nothing to the core: its observation is the 8 wheel fields, its reward the kernel's, its
scenario has no task section (so its schema form, and its hash, are the first round's).
"""

from __future__ import annotations

from typing import Any

from envs.tasks.base import ScenarioT, Task
from envs.tasks.registry import register_task


class WheelSpeedTask(Task):
    """The wheel-speed tracking task (the base [`Task`][envs.tasks.base.Task]'s defaults)."""

    name = "wheel_speed"
    summary = "track the robot ahead's wheel speeds (the leader: the reference's)"

    def section_as_dict(self, scenario: ScenarioT) -> dict[str, Any]:
        """No task keys: the wheel-speed scenario's schema form (and so its hash) is the first round's."""
        return {}


WHEEL_SPEED = register_task(WheelSpeedTask())
