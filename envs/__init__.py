"""Leader–follower differential-drive robots: physics core, scenarios and environments.

Importing this package registers ``LeaderFollower-v0`` with Gymnasium (single env and the
native batched ``vector_entry_point``).
"""

from __future__ import annotations

import gymnasium as gym

from envs.params import PlantParams
from envs.scenarios import Scenario, load_scenario, paper_scenario

__all__ = ["PlantParams", "Scenario", "load_scenario", "paper_scenario"]

if "LeaderFollower-v0" not in gym.registry:
    gym.register(
        id="LeaderFollower-v0",
        entry_point="envs.gym_env:LeaderFollowerEnv",
        vector_entry_point="envs.vector_env:LeaderFollowerVectorEnv",
        order_enforce=False,  # the env enforces the order itself: RuntimeError, as documented, not ResetNeeded
    )
