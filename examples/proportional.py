"""Bring your own controller: the proportional law below, on the paper's scenario.

From the repository's root, run it with
``PYTHONPATH=examples lf-evaluate --policy proportional:Proportional --scenario paper``, and with another gain
``PYTHONPATH=examples lf-evaluate --policy 'proportional:Proportional(k=40)' --scenario paper``.
"""

import numpy as np

from controllers.base import ControlContext
from envs.dynamics import input_matrix


class Proportional:
    """τ = An⁻¹ (ṙ − k (ω − r)): the nominal decoupling with proportional feedback, no estimator."""

    name = "proportional"
    uses_ground_truth = False  # True only for an oracle, which is then passed the env's ground truth
    estimate = None  # the lumped uncertainty it assumed [rad/s²], (B, n, 2), if it forms one

    def __init__(self, context: ControlContext, k: float = 20.0) -> None:
        self.context, self.k = context, k
        self.An_inv = np.linalg.inv(input_matrix(context.nominal))  # Table 1 nominal: all it may know

    def reset(self, indices=None) -> None:
        """Clear the state of the episodes ``indices`` (all if None); this law has none."""

    def act(self, obs: np.ndarray, truth=None) -> np.ndarray:
        """Observations (B, n, 8): ω, r, ṙ, last action; returns torques (B, n, 2) normalized to [-1, 1]."""
        omega, ref, ref_dot = obs[..., 0:2], obs[..., 2:4], obs[..., 4:6]
        tau = (ref_dot - self.k * (omega - ref)) @ self.An_inv.T  # [N·m]
        return np.clip(tau / self.context.torque_limit, -1.0, 1.0)
