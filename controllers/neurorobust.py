"""The neuro-robust controller (Rodriguez-Castellanos et al. 2024): feedback linearization + RHONN.

Control law (the paper's eqs. (25)–(26) as one matrix equation, docs/model.md §6):

    τ = An⁻¹ ( ṙ − b̂ − K (ω − r) ),   K = k I,

with b̂ the RHONN's estimate of the lumped uncertainty ([`controllers.rhonn`][]).  Each
control step: learn from the new measurement (error of the last prediction), estimate b̂,
choose τ, then advance the identifier with the τ actually applied (after saturation).

``neurorobust`` is the paper's literal form (``paper`` RHONN, constant γ) and the benchmark's
reference policy (``neurorobust-paper`` is an alias of it in the registry, not a second policy);
``neurorobust-sp`` the series-parallel identifier (``sp`` RHONN, normalized gradient, weight
projection).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from controllers.base import IDENTIFIED_ONLINE, NOMINAL_MODEL, ControllerBase
from controllers.input_gain import InputGainIdentifier, scale_modes
from controllers.rhonn import RHONN
from controllers.search_space import BANDWIDTH_CEILING, Range


class _NeuroRobustBase(ControllerBase):
    form = "paper"
    _state_objects: tuple[str, ...] = ("net",)

    def _reset_state(self, shape: tuple[int, ...]) -> None:
        self.net = RHONN(self.form, self.model, self.context.control_dt, self.opt("lam"), self.opt("gamma"),
                         self.opt("s_z"), self.opt("s_u") * self.context.torque_limit,
                         bool(self.options["normalized"]), self.opt("w_max"), self.opt("sigma"))
        self._started = False

    def _control(self, omega: np.ndarray, ref: np.ndarray, ref_dot: np.ndarray, last_tau: np.ndarray,
                 truth: np.ndarray | None) -> np.ndarray:
        if not self._started:
            self.net.reset(omega)
            self._started = True
        else:
            self.net.learn(omega)
        assert self.net.x_hat is not None
        self.identifier_state = self.net.x_hat.copy()  # x̂_k, the identifier's ω (the paper's Figure 6)
        b_hat = self._filtered(self.net.estimate(omega, self._seen(last_tau)))
        self._measured(omega)
        tau = self._to_plant(self.model.torque(ref_dot - b_hat - self.opt("k") * (omega - ref)))
        limit = self.context.torque_limit
        # The identifier advances with this controller's own saturated command, so that as the base
        # of a residual policy it stays a black box that knows only what it commanded (the usual
        # residual-RL setting); alone, that command is exactly the torque applied.
        applied = np.clip(tau, -limit, limit)
        seen = self._seen(applied)
        self.net.update(omega, seen)
        self._commanded(applied)
        # ω̇ − An τ as the law assumes it: b̂ plus what the torque adds beyond An τ (nothing without a gain estimate).
        self.estimate = b_hat if seen is applied else b_hat + self.model.accel(seen - applied)
        return tau

    def _seen(self, tau: np.ndarray) -> np.ndarray:
        """The torque as the identifier's nominal model sees it (``neurorobust-lp``: scaled by the gain estimate)."""
        return tau

    def _to_plant(self, tau: np.ndarray) -> np.ndarray:
        """The torque sent for the law's nominal torque (``neurorobust-lp``: divided by the gain estimate)."""
        return tau

    def _measured(self, omega: np.ndarray) -> None:
        """Hook: a new measurement, after the estimate was formed (``neurorobust-lp``'s gain identifier)."""

    def _commanded(self, applied: np.ndarray) -> None:
        """Hook: the saturated torque of this step."""

    def _filtered(self, b_hat: np.ndarray) -> np.ndarray:
        """The estimate the law uses: the RHONN's, unfiltered (``neurorobust-lp`` low-passes it)."""
        return b_hat


class NeuroRobust(_NeuroRobustBase):
    """The paper's form: x̂̇ = −λx̂ + Wᵀζ(z, u), ẇ = −γζe, b̂ = x̂̇ − An u (constant γ).

    Options: k [1/s] control gain; lam λ [1/s]; gamma γ [1/s per unit ζ²]; s_z sigmoid scale of
    ω [rad/s]; s_u sigmoid scale of τ as a fraction of the torque limit; normalized (False: the
    paper's law); w_max weight-ball radius (inf: none).  The class defaults are the stability
    analysis' starting point ([`controllers.rhonn`][]): λΔ = 0.5 and γ = 0.5/Δ², i.e. a learning
    loop gain g = γΔ²‖ζ‖² ≈ 0.5 (‖ζ‖² ≈ 1.02 on the paper scenario: the constant term dominates).
    The registry runs the gains of ``controllers/gains.yaml`` instead, chosen by
    ``scripts/tune_gains.py``: k = 14 s⁻¹, λ = 50 s⁻¹ (λΔ = 0.5) and γ = 1000 (g ≈ 0.1, inside the
    same stable region, a slower learning loop that scored better with the margins the tuning
    demands).  s_z = 100 rad/s (ten times the largest reference) keeps S near-linear so W₀
    represents λz exactly to 0.4 %; s_u = 1 (the torque limit).
    """

    name = "neurorobust"
    form = "paper"
    information = IDENTIFIED_ONLINE
    # λΔ in [0.1, 1] around the analysis' 0.5; γ spans the learning loop gain g ≈ γΔ²‖ζ‖² from 0.01 to 1
    search_space = {"k": Range(5.0, BANDWIDTH_CEILING, log=True), "lam": Range(10.0, 100.0, log=True),
                    "gamma": Range(100.0, 10000.0, log=True)}
    defaults: dict[str, Any] = {"k": 20.0, "lam": 50.0, "gamma": 5000.0, "s_z": 100.0, "s_u": 1.0,
                                "normalized": False, "w_max": float("inf"), "sigma": 0.0}


class NeuroRobustNoLearn(NeuroRobust):
    """Ablation of [`NeuroRobust`][]: the same structure and tuned gains with the learning rate γ = 0.

    The weights stay at W₀ (the nominal model), so b̂ = x̂̇ − An u comes from the identifier's
    −λx̂ structure alone: a first-order disturbance observer.  Beside ``neurorobust`` in every
    table, it shows what the gradient law adds.  ``gamma`` is not an option here.
    """

    name = "neurorobust-nolearn"
    gains_from = "neurorobust"
    ablation = "γ = 0"
    information = NOMINAL_MODEL  # γ = 0: the network never adapts, b̂ is its fixed start
    fixed: dict[str, Any] = {"gamma": 0.0}


class NeuroRobustSP(_NeuroRobustBase):
    """Series-parallel RHONN: x̂̇ = −λ(x̂ − z) + An u + Wᵀζ(z), b̂ = Wᵀζ(z), normalized gradient.

    Options as [`NeuroRobust`][]; normalized gradient with γ = 0.5 (the loop gain g of
    [`controllers.rhonn`][]), and a weight ball of radius 1e4 against drift under noise.
    s_z = 20 rad/s: twice the largest reference wheel speed, so the quadratic terms are not
    negligible (here W₀ = 0 represents nothing, so S need not be near-linear).
    """

    name = "neurorobust-sp"
    form = "sp"
    information = IDENTIFIED_ONLINE
    # the normalized gradient's loop gain γ is stable below 2 (controllers/rhonn.py)
    search_space = {"k": Range(5.0, BANDWIDTH_CEILING, log=True), "lam": Range(10.0, 100.0, log=True),
                    "gamma": Range(0.05, 1.0, log=True)}
    defaults: dict[str, Any] = {"k": 20.0, "lam": 50.0, "gamma": 0.5, "s_z": 20.0, "s_u": 1.0,
                                "normalized": True, "w_max": 1e4, "sigma": 0.0}


class NeuroRobustLP(NeuroRobust):
    """The paper's law made robust to delay and input-gain mismatch (design: [`controllers.stability`][]).

    τ = Θ̂⁻¹ An⁻¹(ṙ − b̂_f − k(ω − r)) with b̂_f the RHONN's estimate through a first-order low-pass,
    b̂_f,k = p b̂_f,k−1 + (1 − p) b̂_k, the weight law projected onto ‖W − W₀‖ ≤ w_max and
    σ-modified, and Θ̂ the identified input-gain ratio of each mode ([`controllers.input_gain`][]),
    with which the RHONN's nominal model becomes An Θ̂ (it is fed Θ̂ τ).  Options as
    [`NeuroRobust`][], plus p (the filter pole, 0 ≤ p < 1), order (1 or 2 such stages in
    cascade), gain_rate μ (0: Θ̂ = I, the fixed-gain design), gain_eps ε [(rad/s²)²], and
    gain_min, gain_max (the fit's projection).

    Design ([`controllers.stability`][]).  With frozen weights the paper's RHONN is a first-order
    observer of the lumped uncertainty with pole p₀ = 1 − λΔ; one that pairs a delayed measurement
    with the latest torque, which is why delay destabilizes it: the tuned ``neurorobust`` (p₀ = 0.5,
    k = 14) is stable only for input-gain ratios r < 3.3, 1.5 and 0.87 at D = 0, 1 and 2 steps of
    delay (unstable at nominal gain with two steps).  The filter pole p multiplies that margin: with
    the tuned gains of ``gains.yaml`` (λ = 75 s⁻¹ so p₀ = 0.25, p = 0.8, k = 10 s⁻¹, γ = 500) the
    linear region of the fixed-gain loop is r < 9.1, 3.5, 2.0 at D = 0, 1, 2, which the real plant
    reproduces within 3 % with frozen weights (test).  Fed Θ̂ τ and sending Θ̂⁻¹ τ, the RHONN and the
    law see a plant of gain ratio r/θ̂ per mode, so the region holds for r/θ̂: the gain identifier,
    which only raises θ̂ above 1 and does so when the loop starts to oscillate, carries the loop back
    into it when delay meets a gain ratio beyond the region (measured limits:
    ``docs/results/margins.md``; ablation: ``neurorobust-lp-fixedgain``).  On the paper scenario the
    identifier stays at 1 (0.0161/0.0183 rad/s, leader/follower, with or without it).
    σ = 1e-4 keeps ‖W − W₀‖ in a band of 9–27 (about 12 at each minute) over a 10-minute noisy run where
    the plain law (``neurorobust``) drifts from 19.5 to 41 and is still growing; the ball w_max = 100 is
    the hard bound.
    """

    name = "neurorobust-lp"
    # σ, w_max, the filter order and the identifier's ε and bounds stay fixed (reasons above and in
    # controllers/input_gain.py); p is the low-pass pole (0.8 today), μ the identifier's rate
    search_space = {"k": Range(5.0, BANDWIDTH_CEILING, log=True), "lam": Range(25.0, 100.0, log=True),
                    "p": Range(0.5, 0.95), "gamma": Range(100.0, 2000.0, log=True),
                    "gain_rate": Range(0.01, 0.3, log=True)}
    # what the design is for: the heldout family's corners, two steps of delay and an input gain ×3 (a trial
    # that trades them for a lower IQM on 16 episodes, e.g. a 10x slower identifier, is not this design)
    tuning_margins = ((2, 1.0), (0, 3.0), (2, 3.0))
    defaults: dict[str, Any] = {**NeuroRobust.defaults, "p": 0.8, "order": 1, "sigma": 1e-4, "w_max": 100.0,
                                "gain_rate": 0.1, "gain_eps": 25.0, "gain_max": 10.0, "gain_min": 0.25}
    _state_objects: tuple[str, ...] = ("net", "gains")
    _filter_started: bool
    stages: np.ndarray
    gains: InputGainIdentifier

    def _filtered(self, b_hat: np.ndarray) -> np.ndarray:
        p = self.opt("p")
        if not self._filter_started:  # the filter starts at the first estimate (no start-up transient)
            self.stages = np.repeat(b_hat[..., None], int(self.options["order"]), axis=-1)
            self._filter_started = True
        else:
            x = b_hat
            for j in range(self.stages.shape[-1]):
                self.stages[..., j] = p * self.stages[..., j] + (1.0 - p) * x
                x = self.stages[..., j]
        return self.stages[..., -1].copy()

    def _reset_state(self, shape: tuple[int, ...]) -> None:
        super()._reset_state(shape)
        self._filter_started = False
        self.stages = np.zeros(shape + (2, int(self.options["order"])))  # (B, n, wheel, stage): batch first
        self.gains = InputGainIdentifier(shape, self.context.control_dt, self.opt("gain_rate"), self.opt("gain_eps"),
                                         self.opt("gain_max"), self.opt("gain_min"))

    def _seen(self, tau: np.ndarray) -> np.ndarray:
        return scale_modes(tau, self.gains.theta)

    def _to_plant(self, tau: np.ndarray) -> np.ndarray:
        return scale_modes(tau, 1.0 / self.gains.theta)

    def _measured(self, omega: np.ndarray) -> None:
        self.gains.measure(omega)

    def _commanded(self, applied: np.ndarray) -> None:
        self.gains.command(self.model.accel(applied))


class NeuroRobustLPFixedGain(NeuroRobustLP):
    """Ablation of [`NeuroRobustLP`][]: its tuned gains with the input-gain identifier off (Θ̂ = I).

    The loop the sampled-loop analysis models; beside ``neurorobust-lp`` in every table, it shows what
    the identifier adds.  ``gain_rate`` is not an option here.
    """

    name = "neurorobust-lp-fixedgain"
    gains_from = "neurorobust-lp"
    ablation = "input gain fixed at An"
    fixed: dict[str, Any] = {"gain_rate": 0.0}
