"""Sliding-mode control on the nominal model: boundary layer (``smc``) and super-twisting.

The wheel speeds have relative degree one, so the sliding variable is the error itself,
s = ω − r, and both laws act on the nominally decoupled acceleration a (τ = An⁻¹ a):

``smc`` (Slotine & Li, boundary layer φ):
    a = ṙ − b_n(ω) − k s − η sat(s / φ).
    Inside the layer it is a proportional law of gain k + η/φ; outside, η bounds the matched
    uncertainty it rejects.  The sampled loop needs (k + η/φ) Δ < 2.

``super-twisting`` (Levant 1993; Moreno & Osorio 2012), with an optional boundary layer φ on
the discontinuous term to limit discrete-time chattering:
    a = ṙ − b_n(ω) − k s − k1 |s|^{1/2} sgn(s) − v,   v̇ = k2 sgn_φ(s).
    v converges to the lumped disturbance; Levant's condition k1 ≥ 1.5 √C, k2 ≥ 1.1 C for a
    disturbance derivative bounded by C.  Discretized by forward Euler at Δ.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from controllers.base import ControllerBase
from controllers.search_space import BANDWIDTH_CEILING, Range


def _sat(x: np.ndarray) -> np.ndarray:
    return np.clip(x, -1.0, 1.0)


class SMC(ControllerBase):
    """Boundary-layer sliding mode. Options: k [1/s], eta [rad/s²], phi [rad/s]."""

    name = "smc"
    defaults: dict[str, Any] = {"k": 20.0, "eta": 10.0, "phi": 0.1}
    # A sliding-mode design, not a relabelled proportional law (issue 33 item 9: the paper-scenario tuning's
    # φ = 0.35 rad/s held |s| inside the layer, where k + η/φ = 30 is nominal FL's k): the layer is at most
    # 0.1 rad/s, under the paper's 2 % band (0.14 rad/s) and half the family's typical error (nominal FL's
    # validation IQM, 0.18 rad/s), so the switching term saturates through the disturbance windows.  It is
    # at least 0.03 rad/s because the family's sensor noise (std up to 0.05 rad/s) flips sat(s/φ) inside a
    # thinner one, and η ≤ 5 rad/s² (a third of the family's largest disturbance) because the torque then
    # chatters by about η on that noise, past the protocol's torque-variation bound.  k alone sets the
    # linear bandwidth.
    search_space = {"k": Range(5.0, BANDWIDTH_CEILING, log=True), "eta": Range(0.5, 5.0, log=True),
                    "phi": Range(0.03, 0.1, log=True)}

    def _control(self, omega: np.ndarray, ref: np.ndarray, ref_dot: np.ndarray, last_tau: np.ndarray,
                 truth: np.ndarray | None) -> np.ndarray:
        s = omega - ref
        b = self.model.drift(omega)
        switching = self.opt("eta") * _sat(s / self.opt("phi"))
        self.estimate = b + switching  # the switching term is what the law assumes is unmodeled
        return self.model.torque(ref_dot - b - self.opt("k") * s - switching)


class SuperTwisting(ControllerBase):
    """Super-twisting. Options: k [1/s], k1 [rad^½/s^(3/2)], k2 [rad/s³], phi [rad/s] (0: pure sign)."""

    name = "super-twisting"
    defaults: dict[str, Any] = {"k": 20.0, "k1": 3.0, "k2": 300.0, "phi": 0.01}
    search_space = {"k": Range(5.0, BANDWIDTH_CEILING, log=True), "k1": Range(0.1, 10.0, log=True),
                    "k2": Range(10.0, 1000.0, log=True), "phi": Range(0.001, 0.1, log=True)}

    def _reset_state(self, shape: tuple[int, ...]) -> None:
        self.v = np.zeros(shape + (2,))

    def _control(self, omega: np.ndarray, ref: np.ndarray, ref_dot: np.ndarray, last_tau: np.ndarray,
                 truth: np.ndarray | None) -> np.ndarray:
        s = omega - ref
        b = self.model.drift(omega)
        phi = self.opt("phi")
        sgn = np.sign(s) if np.all(np.asarray(phi) == 0) else _sat(s / np.where(np.asarray(phi) > 0, phi, 1e-300))
        accel = ref_dot - b - self.opt("k") * s - self.opt("k1") * np.sqrt(np.abs(s)) * np.sign(s) - self.v
        self.estimate = b + self.v
        self.v = self.v + self.context.control_dt * self.opt("k2") * sgn
        return self.model.torque(accel)
