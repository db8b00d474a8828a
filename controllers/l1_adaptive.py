"""L1 adaptive control on the wheel-speed model: state predictor, piecewise-constant adaptation, low-pass filter.

After Hovakimyan & Cao, *L1 Adaptive Control Theory* (SIAM 2010), ch. 2 and §3.3 (the piecewise-constant
law), on each robot's wheels.  The nominal drift is cancelled, τ = An⁻¹(u − b_n(z)) with z the measured
wheel speeds, which leaves ż = u + σ with σ everything the nominal model misses (the lumped uncertainty
less b_n, [rad/s²]), matched and unknown.  The control is a baseline plus the adaptive part,

    u = ṙ − k (z − r) − u_f,       u_f = C(s) σ̂,   C(s) = ω_c / (s + ω_c),

and σ̂ comes from the **state predictor** and the **piecewise-constant adaptation law** at the control
period T = Δ, with x̃ = ẑ − z the prediction error, A_s = −a_s < 0 its pole, Φ = Δ and p = exp(−a_s Δ):

    ẑ_{k+1} = z_k + p x̃_k + Δ (u_k + σ̂_k),      σ̂_k = −Φ⁻¹ p x̃_k.

The sampled plant obeys z_{k+1} = z_k + Δ(u_k + σ̄_k) exactly (σ̄_k the step mean of σ), so the error
obeys x̃_{k+1} = p x̃_k + Δ(σ̂_k − σ̄_k) = −Δ σ̄_k: the **predictor error bound** |x̃_{k+1}| ≤ Δ·max|σ̄|,
which shrinks with the sampling period (the book's γ₀(T) → 0), and the estimate is σ̂_{k+1} = p σ̄_k, the
last step's uncertainty (p < 1 is the price of a Hurwitz predictor; a_s = 1 s⁻¹ makes it 1 %).

**The filter bandwidth ω_c is the trade** the theory is built on: the adaptation itself is as fast as the
sampling allows (the estimate lags one step), and C(s) decides how much of it reaches the plant.  A
large ω_c brings the loop close to the ideal (non-adaptive) reference system, cancelling σ up to
ω_c; but the cancellation loop's gain is ω_c times the true-over-nominal input gain, and with a delay
D steps in the measurement its phase lag grows as ω_c(D + ½)Δ, so the time-delay margin falls as ω_c
rises (measured in docs/controllers.md).

Options: ``k`` [1/s] the baseline's (and predictor-free reference system's) bandwidth, ``omega_c`` [1/s]
the filter bandwidth, ``a_s`` [1/s] the predictor error's pole.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from controllers.base import ControlContext, ControllerBase
from controllers.search_space import BANDWIDTH_CEILING, OBSERVER_CEILING, Range


class L1Adaptive(ControllerBase):
    """Piecewise-constant L1 adaptive control with nominal drift cancellation (module docstring)."""

    name = "l1-adaptive"
    defaults: dict[str, Any] = {"k": 10.0, "omega_c": 10.0, "a_s": 1.0}
    # the baseline's bandwidth under the bandwidth ceiling, the filter's under the observer ceiling (it closes
    # the same one-step estimate through the delay: controllers/search_space.py); the predictor pole stays
    search_space = {"k": Range(3.0, BANDWIDTH_CEILING, log=True), "omega_c": Range(2.0, OBSERVER_CEILING, log=True)}

    def __init__(self, context: ControlContext | None = None, **options: Any) -> None:
        super().__init__(context, **options)
        for key in ("k", "omega_c", "a_s"):
            if np.any(np.asarray(self.opt(key)) < 0) or (key == "omega_c" and np.any(np.asarray(self.opt(key)) == 0)):
                raise ValueError(f"l1-adaptive: {key} must be {'positive' if key == 'omega_c' else 'non-negative'}")

    def _reset_state(self, shape: tuple[int, ...]) -> None:
        self.z_hat: np.ndarray | None = None
        self.sigma_hat = np.zeros(shape + (2,))
        self.u_filtered = np.zeros(shape + (2,))
        self.error = np.zeros(shape + (2,))
        """The last prediction error x̃ = ẑ − z [rad/s]."""

    def _control(self, omega: np.ndarray, ref: np.ndarray, ref_dot: np.ndarray, last_tau: np.ndarray,
                 truth: np.ndarray | None) -> np.ndarray:
        dt = self.context.control_dt
        p = np.exp(-np.asarray(self.opt("a_s")) * dt)
        if self.z_hat is not None:
            self.error = self.z_hat - omega
            self.sigma_hat = -p * self.error / dt
        alpha = 1.0 - np.exp(-np.asarray(self.opt("omega_c")) * dt)  # C(s) discretized exactly (ZOH)
        self.u_filtered = self.u_filtered + alpha * (self.sigma_hat - self.u_filtered)
        b = self.model.drift(omega)
        u = ref_dot - self.opt("k") * (omega - ref) - self.u_filtered
        tau = self.model.torque(u - b)
        # The predictor is driven by the acceleration actually commanded after the torque limit.
        limit = self.context.torque_limit
        u_applied = self.model.accel(np.clip(tau, -limit, limit)) + b
        self.z_hat = omega + p * self.error + dt * (u_applied + self.sigma_hat)
        self.estimate = b + self.sigma_hat
        return tau
