"""LQR with integral action (LQI) on the feedback-linearized nominal wheel model, from python-control.

The model.  The nominal decoupling a = ṙ − b_n(ω) + u, τ = An⁻¹ a (the feed-forward of ``pid`` and
``nominal-fl``) turns the nominal plant ω̇ = b_n(ω) + An τ into one integrator per wheel,
ė = u with e = ω − r [rad/s], u [rad/s²].  That model is exactly linear and time-invariant along any
reference, so one constant design serves every robot and every instant; a linearization of b(ω) along
the reference instead would be time-varying and only locally valid, and b_n is small next to An τ here.

The design, per wheel, in discrete time at the control period Δ (the controller is sampled, so it is
designed on the sampled model rather than discretized afterwards): the integrator's zero-order-hold
discretization (``control.c2d``, exact) e_{k+1} = e_k + Δ u_k, augmented with the sampled integral
of the error z_{k+1} = z_k + Δ e_k [rad], state x = (z, e), and ``control.dlqr`` minimizes

    Σ_k  q_int z_k² + q_err e_k² + u_k²      (R = 1: only the ratios set the gains)

to the law u = −k_z z − k_e e with closed-loop poles eig(A − B K) (returned by ``dlqr``, checked by
the tests against the loop the controller actually closes).  Weights: ``q_int`` [1/s⁴] sets how hard
an offset is integrated away, ``q_err`` [1/s²] the proportional action.

Saturation and anti-windup.  τ is clipped at ±torque_limit by [`controllers.base.ControllerBase`][];
the integral is corrected by back-calculation (Åström & Hägglund), as ``pid``'s:
z += Δ (e + (a − An τ_sat) / (k_z T_t)), tracking time ``t_track`` [s], so z stops growing while the
torque is at its limit.  ``estimate`` is the lumped uncertainty the law assumes, b_n(ω) + k_z z.
"""

from __future__ import annotations

import functools
import warnings
from typing import Any

import numpy as np

from controllers.base import ControllerBase
from controllers.search_space import Range


@functools.cache
def lqi_design(dt: float, q_int: float, q_err: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The LQI of one wheel (module docstring): ``(K, poles, A, B)``.

    ``K`` (1, 2) gains on the state (z, e); ``poles`` (2,) the closed-loop poles in the z-plane that
    ``control.dlqr`` designed; ``A`` (2, 2), ``B`` (2, 1) the augmented sampled model they belong to.
    Cached: the design runs once per (Δ, weights), never per step.
    """
    import control

    if not (q_int > 0 and q_err >= 0):
        raise ValueError(f"lqi: weights must be q_int > 0 and q_err >= 0, got q_int={q_int}, q_err={q_err}")
    wheel = control.c2d(control.ss([[0.0]], [[1.0]], [[1.0]], [[0.0]]), dt, method="zoh")  # ė = u, sampled
    Ad, Bd, Cd = (np.asarray(m, dtype=float) for m in (wheel.A, wheel.B, wheel.C))
    A = np.block([[np.ones((1, 1)), dt * Cd], [np.zeros((1, 1)), Ad]])
    B = np.vstack([np.zeros((1, 1)), Bd])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)
        K, _, poles = control.dlqr(A, B, np.diag([q_int, q_err]), np.eye(1))
    return np.asarray(K, dtype=float), np.asarray(poles), A, B


def lqi_transfer(dt: float, q_int: float, q_err: float) -> tuple[np.ndarray, np.ndarray]:
    """K(z) = num/den of the law from ε = r − ω to u (coefficients lowest order first): k_e + k_z Δ/(z − 1).

    (The integral holds the errors before step k, so u_k = −k_e e_k − k_z Δ Σ_{j<k} e_j.)  For the sampled-loop
    analysis of [`controllers.stability.linear_gain_ratio_bound`][].
    """
    k_int, k_err = lqi_design(dt, q_int, q_err)[0][0]
    return np.array([k_int * dt - k_err, k_err]), np.array([-1.0, 1.0])


class LQI(ControllerBase):
    """Nominal decoupling plus the sampled LQI of each wheel, with back-calculation anti-windup.

    Options: ``q_int`` [1/s⁴], ``q_err`` [1/s²] (the LQ weights, R = 1), ``t_track`` [s]
    (anti-windup tracking time).  Weights may be per-episode arrays (one design per distinct value).
    """

    name = "lqi"
    defaults: dict[str, Any] = {"q_int": 2.0e5, "q_err": 0.0, "t_track": 0.1}
    # q_int sets both gains at q_err = 0 (k_e = 29.7 rad/s at 2e5): its top keeps k_e at the bandwidth ceiling
    # (controllers/search_space.py); q_err would only raise k_e further, so it stays 0
    search_space = {"q_int": Range(1.0e3, 2.0e5, log=True)}
    # what the design is for, as neurorobust-lp's: the training family's two steps of delay and an input gain ×3
    # (the IQM of 16 episodes cannot see a rare divergence: unguarded, the protocol chose q_int = 1.1e5, which
    # diverged on 2 % of the heldout episodes, as the hand-tuned 2e5 did)
    tuning_margins = ((2, 1.0), (0, 3.0), (2, 3.0))

    def _reset_state(self, shape: tuple[int, ...]) -> None:
        q_int, q_err = (np.broadcast_to(np.asarray(self.opt(k), dtype=float), shape + (2,)) for k in
                        ("q_int", "q_err"))
        self.k_int = np.empty(shape + (2,))
        self.k_err = np.empty(shape + (2,))
        dt = self.context.control_dt
        for idx in np.ndindex(*q_int.shape):
            K = lqi_design(dt, float(q_int[idx]), float(q_err[idx]))[0]
            self.k_int[idx], self.k_err[idx] = K[0, 0], K[0, 1]
        self.integral = np.zeros(shape + (2,))

    def _control(self, omega: np.ndarray, ref: np.ndarray, ref_dot: np.ndarray, last_tau: np.ndarray,
                 truth: np.ndarray | None) -> np.ndarray:
        dt, limit = self.context.control_dt, self.context.torque_limit
        e = omega - ref
        b = self.model.drift(omega)
        accel = ref_dot - b - self.k_int * self.integral - self.k_err * e
        tau = self.model.torque(accel)
        excess = accel - self.model.accel(np.clip(tau, -limit, limit))
        self.estimate = b + self.k_int * self.integral
        self.integral = self.integral + dt * (e + excess / (self.k_int * self.opt("t_track")))
        return tau
