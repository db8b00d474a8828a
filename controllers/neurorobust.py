"""The neuro-robust controller (Rodriguez-Castellanos et al. 2024): feedback linearization + RHONN.

Control law (the paper's eqs. (25)–(26) as one matrix equation, MODEL.md §6):

    τ = An⁻¹ ( ṙ − b̂ − K (ω − r) ),   K = k I,

with b̂ the RHONN's estimate of the lumped uncertainty (:mod:`controllers.rhonn`).  Each
control step: advance the identifier with the torque actually applied in the last step (the
observation's last action), learn from the new measurement (the error of that prediction),
estimate b̂, choose τ.

``neurorobust-paper`` is the paper's literal form (``paper`` RHONN, constant γ);
``neurorobust-sp`` the series-parallel identifier (``sp`` RHONN, normalized gradient, weight
projection).  ``neurorobust`` is the reference policy of the benchmark; which form it is, and
why, is stated on :class:`NeuroRobust`.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from controllers.base import ControllerBase
from controllers.rhonn import RHONN


class _NeuroRobustBase(ControllerBase):
    form = "paper"

    def _reset_state(self, shape: tuple[int, ...]) -> None:
        self.net = RHONN(self.form, self.model, self.context.control_dt, self.opt("lam"), self.opt("gamma"),
                         self.opt("s_z"), self.opt("s_u") * self.context.torque_limit,
                         bool(self.options["normalized"]), self.opt("w_max"))
        self._previous: np.ndarray | None = None

    def _control(self, omega: np.ndarray, ref: np.ndarray, ref_dot: np.ndarray, last_tau: np.ndarray,
                 truth: np.ndarray | None) -> np.ndarray:
        if self._previous is None:
            self.net.reset(omega)
        else:
            # Advance the identifier with the torque that was actually applied (the observation's last
            # action: saturation or a residual policy in the loop cannot mislead it), then learn from
            # the new measurement.
            self.net.update(self._previous, last_tau)
            self.net.learn(omega)
        self._previous = omega
        assert self.net.x_hat is not None
        self.identifier_state = self.net.x_hat.copy()  # x̂_k, the identifier's ω (the paper's Figure 6)
        b_hat = self.net.estimate(omega, last_tau)
        self.estimate = b_hat
        return self.model.torque(ref_dot - b_hat - self.opt("k") * (omega - ref))


class NeuroRobustPaper(_NeuroRobustBase):
    """The paper's form: x̂̇ = −λx̂ + Wᵀζ(z, u), ẇ = −γζe, b̂ = x̂̇ − An u (constant γ).

    Options: k [1/s] control gain; lam λ [1/s]; gamma γ; s_z sigmoid scale of ω [rad/s];
    s_u sigmoid scale of τ as a fraction of the torque limit; normalized (False: the paper's
    law); w_max weight-ball radius (inf: none).  λΔ = 0.5 and γ = 0.5/Δ² follow the stability
    analysis in :mod:`controllers.rhonn`; s_z = 100 rad/s (ten times the largest reference)
    keeps S near-linear so W₀ represents λz exactly to 0.4 %; s_u = 1 (the torque limit).
    """

    name = "neurorobust-paper"
    form = "paper"
    defaults: dict[str, Any] = {"k": 20.0, "lam": 50.0, "gamma": 5000.0, "s_z": 100.0, "s_u": 1.0,
                                "normalized": False, "w_max": float("inf")}


class NeuroRobustSP(_NeuroRobustBase):
    """Series-parallel RHONN: x̂̇ = −λ(x̂ − z) + An u + Wᵀζ(z), b̂ = Wᵀζ(z), normalized gradient.

    Options as :class:`NeuroRobustPaper`; normalized gradient with γ = 0.5 (the loop gain g of
    :mod:`controllers.rhonn`), and a weight ball of radius 1e4 against drift under noise.
    s_z = 20 rad/s: twice the largest reference wheel speed, so the quadratic terms are not
    negligible (here W₀ = 0 represents nothing, so S need not be near-linear).
    """

    name = "neurorobust-sp"
    form = "sp"
    defaults: dict[str, Any] = {"k": 20.0, "lam": 50.0, "gamma": 0.5, "s_z": 20.0, "s_u": 1.0,
                                "normalized": True, "w_max": 1e4}


class NeuroRobust(NeuroRobustPaper):
    """The reference policy: the paper's form (:class:`NeuroRobustPaper`) with the same defaults."""

    name = "neurorobust"
