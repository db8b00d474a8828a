"""Feedback linearization with the nominal model (``nominal-fl``) and with the truth (``oracle``).

Both apply the paper's control law, eqs. (25)–(26) written as one matrix equation
(docs/model.md §6), with the drift b known instead of estimated:

    τ = A⁻¹ ( ṙ − b − K (ω − r) ),   K = k I.

``nominal-fl`` uses A = An and b = b_n(ω) from the nominal parameters, no estimator: under a
constant disturbance d its error settles at d / k (docs/model.md §7).  ``oracle`` uses the true
A, b(ω) and d from the env's ground truth: the upper bound of every table, and the only
policy that reads ground truth.  k = 20 s⁻¹ is docs/model.md §7's gain (closed-loop time constant
50 ms, five control periods: fast, and far from the kΔ = 2 limit of the sampled loop).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from controllers.base import GROUND_TRUTH, ControllerBase
from controllers.search_space import BANDWIDTH_CEILING, Range
from envs.dynamics import input_matrix
from envs.fields import TRUTH
from envs.params import PlantParams


class NominalFL(ControllerBase):
    """τ = An⁻¹(ṙ − b_n(ω) − k(ω − r)); its ``estimate`` is the nominal b_n(ω)."""

    name = "nominal-fl"
    defaults: dict[str, Any] = {"k": 20.0}
    search_space = {"k": Range(5.0, BANDWIDTH_CEILING, log=True)}

    def _control(self, omega: np.ndarray, ref: np.ndarray, ref_dot: np.ndarray, last_tau: np.ndarray,
                 truth: np.ndarray | None) -> np.ndarray:
        b = self.model.drift(omega)
        self.estimate = b
        return self.model.torque(ref_dot - b - self.opt("k") * (omega - ref))


class Oracle(ControllerBase):
    """Computed torque with the true A, b(ω), d and ω from ground truth (``truth`` is required).

    Robots are taken as a chain in observation order (leader first): a follower tracks the true
    speed of the robot ahead with that robot's true acceleration b + Aτ + d as feed-forward
    (the env's filtered estimate lags), so the oracle is the upper bound for followers too.
    With ``chain=0`` every robot tracks its observed reference instead (a follower's reference is
    then a command, as under the formation law, not a measurement of the robot ahead).
    """

    name = "oracle"
    uses_ground_truth = True
    information = GROUND_TRUTH  # not tuned: the bound, k = 20 (docs/model.md §7)
    defaults: dict[str, Any] = {"k": 20.0, "chain": 1.0}

    def _control(self, omega: np.ndarray, ref: np.ndarray, ref_dot: np.ndarray, last_tau: np.ndarray,
                 truth: np.ndarray | None) -> np.ndarray:
        if truth is None or np.shape(truth)[:2] != omega.shape[:2]:
            raise ValueError(f"oracle needs the env's ground truth shaped {omega.shape[:2] + (TRUTH.size,)}, got "
                             f"{None if truth is None else np.shape(truth)}")
        truth = np.asarray(truth, dtype=float)
        w, b, d = truth[..., TRUTH.omega], truth[..., TRUTH.drift], truth[..., TRUTH.disturbance]
        params = truth[..., TRUTH.params]
        A = input_matrix(PlantParams(*(params[..., j] for j in range(params.shape[-1]))))
        k = np.broadcast_to(self.opt("k"), omega.shape)
        tau = np.empty_like(omega)
        r, r_dot = ref[:, 0], ref_dot[:, 0]
        for i in range(omega.shape[1]):
            if i > 0 and not self.opt("chain"):
                r, r_dot = ref[:, i], ref_dot[:, i]
            elif i > 0:
                r = w[:, i - 1]
                r_dot = b[:, i - 1] + d[:, i - 1] + np.einsum("bij,bj->bi", A[:, i - 1], tau[:, i - 1])
            accel = r_dot - b[:, i] - d[:, i] - k[:, i] * (w[:, i] - r)
            tau[:, i] = np.linalg.solve(A[:, i], accel[..., None])[..., 0]
        self.estimate = b + d + np.einsum("...ij,...j->...i", A - self.model.An, tau)
        return tau
