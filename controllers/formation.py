"""Separation–bearing (l–ψ) formation keeping over any wheel-level controller: ``formation:NAME``.

The law of Desai, Ostrowski & Kumar (IEEE T-RA 17(6), 2001, the SBC controller).  Follower i keeps
its reference point q_i, d ahead of its axle, at separation l_d and bearing ψ_d from its formation
leader j (geometry in [`envs.formation`][]).  With γ = β + ψ (β = θ_j − θ_i) the unicycle kinematics
give

    l̇ = v_i cos γ + d ω_i sin γ − v_j cos ψ,
    ψ̇ = (v_j sin ψ − v_i sin γ + d ω_i cos γ − l ω_j) / l,

an input matrix [[cos γ, d sin γ], [−sin γ, d cos γ]] that is a rotation times diag(1, d): invertible
for every d > 0.  Asking for l̇ = k_l (l_d − l) and ψ̇ = k_ψ (ψ_d − ψ) gives

    ρ1 = k_l (l_d − l) + v_j cos ψ,     ρ2 = k_ψ l (ψ_d − ψ) − v_j sin ψ + l ω_j,
    v_i = ρ1 cos γ − ρ2 sin γ,          ω_i = (ρ1 sin γ + ρ2 cos γ) / d,

so with exact wheel speeds l − l_d and ψ − ψ_d decay as e^(−k_l t) and e^(−k_ψ t) whatever the
leader does (a test checks it against that solution).  The follower's wheel references are then
ωR,L = (v_i ± ω_i L)/R with the nominal R and L (L = ℓ/2), and any registered wheel controller
tracks them: the cascade changes no wheel controller.  Their derivative is the same filtered
difference (T_f = 0.05 s) the env gives a follower in the wheel-speed task.

Internal dynamics.  The outputs (l, ψ) leave the relative heading β free: on the output manifold
β̇ = ω_j − ω_i = ω_j − (v_j sin β + l_d ω_j cos(β + ψ_d)) / d.  For a leader on a straight line
(ω_j = 0) this is β̇ = −(v_j/d) sin β: β → 0 at rate v_j/d if and only if the leader moves forward
(v_j > 0; |β(0)| < π).  Desai et al.'s condition for a turning leader is the same in kind: v_j ≥ V_min > 0,
|ω_j| ≤ W_max small enough that the equilibrium β* of the equation above exists, |β(0)| < π; then β
stays bounded and the formation is stable.  The scenarios keep v_j ≥ 0.02 m/s (the wheel reference
needs it anyway) and the Lissajous' |ω_j| ≤ 1.5 rad/s.

Gains.  k_l = k_ψ = 2 s⁻¹, chosen by ``experiments/tune_formation.py`` on validation scenarios of the
formation family (docs/results/formation_gains.md: the lowest validation mean among the gains with no
failed episode; 0.5 and 1 s⁻¹ were slower, 3 s⁻¹ no better): still a decade below the wheel loops it
commands (20–50 s⁻¹), so the cascade separates, and 25 times slower than the 2-step measurement
delay the scenarios use.  Wheel references are scaled down together (the curvature kept) so that
neither exceeds ``max_wheel_speed`` (20 rad/s, twice the Lissajous' fastest wheel): a large start or
formation-change error cannot command the 100 rad/s bound (caps of 40 and 60 rad/s failed 5–40 % of
the validation episodes).  Where the slot itself moves faster than that allows (a follower far
out on a formation turning with a tight-turning leader, or the tail of a long column, whose leader
frames swing more with every robot: the whip of nearest-neighbour l–ψ chains) the follower falls
behind; the formation suite measures where.
"""

from __future__ import annotations

import hashlib
from collections.abc import Sequence
from typing import Any

import numpy as np

from controllers.base import ControlContext, Controller
from envs.fields import FORMATION_OBS, OBS

DEFAULTS: dict[str, float] = {"k_separation": 2.0, "k_bearing": 2.0, "max_wheel_speed": 20.0,
                              "derivative_filter": 0.05, "feedforward": 1.0, "law": 1.0}
"""``feedforward`` 0 drops the leader-velocity terms (v_j cos ψ, v_j sin ψ, l ω_j) of ρ1, ρ2: the ablation
of ``experiments/formation_ablation.py``; ``law`` 0 commands the follower's ``correction`` alone (a learned
formation layer, ``velocity:NAME``); every other option is a positive number."""

#: Full scale of a learned command (v [m/s], ω [rad/s]) per unit action: the 20 rad/s wheel cap's speed,
#: and the turn rate of one wheel at +10 rad/s against the other at −10 rad/s, rounded.
COMMAND_SCALE = (0.6, 3.0)


def separation_bearing_law(formation_obs: np.ndarray, offset: float, k_separation: float = 1.0,
                           k_bearing: float = 1.0, feedforward: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """The l–ψ law (module docstring): follower (v [m/s], ω [rad/s]) ``(...)`` from formation observations ``(..., 9)``.

    ``offset`` is d [m]; the fields are [`envs.formation_sensor.FORMATION_OBS_FIELDS`][];
    ``feedforward`` scales the leader-velocity terms (1: the law; 0: feedback alone).
    """
    f = np.asarray(formation_obs, dtype=float)
    F = FORMATION_OBS
    sep, psi, e_l, e_psi = f[..., F.separation], f[..., F.bearing], f[..., F.separation_error], f[..., F.bearing_error]
    beta, v_j, w_j = f[..., F.relative_heading], f[..., F.leader_speed], f[..., F.leader_turn_rate]
    gamma = beta + psi
    rho1 = -k_separation * e_l + feedforward * v_j * np.cos(psi)
    rho2 = -k_bearing * sep * e_psi + feedforward * (-v_j * np.sin(psi) + sep * w_j)
    v = rho1 * np.cos(gamma) - rho2 * np.sin(gamma)
    w = (rho1 * np.sin(gamma) + rho2 * np.cos(gamma)) / offset
    return v, w


def wheel_speeds(v: np.ndarray, w: np.ndarray, R: float, L: float) -> np.ndarray:
    """Wheel speeds (ωR, ωL) ``(..., 2)`` [rad/s] of a command (v [m/s], ω [rad/s]); radius R, half axle L [m]."""
    return np.stack([(v + w * L) / R, (v - w * L) / R], axis=-1)


class FormationController:
    """The l–ψ law above a wheel controller ``inner``: ``act`` takes the formation task's observation ``(B, n, 17)``.

    The leader (row 0) passes to ``inner`` as it is; a follower's reference and its derivative are
    replaced by the law's wheel references.  Options: [`DEFAULTS`][].
    """

    observes_formation = True

    def __init__(self, name: str, inner: Controller, context: ControlContext | None = None,
                 **options: Any) -> None:
        unknown = sorted(set(options) - set(DEFAULTS))
        if unknown:
            raise ValueError(f"{name}: unknown option(s) {unknown}; options are {sorted(DEFAULTS)}")
        self.options = {**DEFAULTS, **{k: float(v) for k, v in options.items()}}
        for key, value in self.options.items():
            if key in ("feedforward", "law") and value not in (0.0, 1.0):
                raise ValueError(f"{name}: option {key} must be 0 or 1, got {value!r}")
            if key not in ("feedforward", "law") and not (np.isfinite(value) and value > 0):
                raise ValueError(f"{name}: option {key} must be a positive number, got {value!r}")
        self.name = name
        self.inner = inner
        self.context = context if context is not None else ControlContext()
        self.uses_ground_truth = bool(inner.uses_ground_truth)
        self.estimate: np.ndarray | None = None
        """The wheel controller's lumped-uncertainty estimate of its last action."""
        self._prev: np.ndarray | None = None
        self._rate: np.ndarray | None = None
        self._fresh: np.ndarray | None = None
        self.correction: np.ndarray | None = None
        """Added to the followers' (v [m/s], ω [rad/s]) ``(B, n − 1, 2)`` at the next ``act``, then cleared:
        what a learned formation policy commands (a residual on the law, or the whole command with ``law=0``)."""

    @property
    def identifier_state(self) -> Any:
        """The wheel controller's identifier state, if it has one."""
        return getattr(self.inner, "identifier_state", None)

    @property
    def fingerprint(self) -> str:
        """The wheel controller's fingerprint and the law's options."""
        text = f"{getattr(self.inner, 'fingerprint', '')}|{sorted(self.options.items())}"
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    def reset(self, indices: Sequence[int] | np.ndarray | None = None) -> None:
        """Clear the state of episodes ``indices`` (all if None), the wheel controller's too."""
        self.inner.reset(indices)
        self.estimate = None
        if indices is None or self._fresh is None:
            self._prev = self._rate = self._fresh = None
        else:
            self._fresh[np.asarray(indices, dtype=np.int64)] = True

    def references(self, obs: np.ndarray) -> np.ndarray:
        """The followers' wheel references ``(B, n − 1, 2)`` [rad/s] of formation observations ``(B, n, 17)``."""
        nominal = self.context.nominal
        v, w = separation_bearing_law(obs[:, 1:, OBS.size:], self.context.formation_offset,
                                      self.options["k_separation"], self.options["k_bearing"],
                                      self.options["feedforward"])
        v, w = v * self.options["law"], w * self.options["law"]
        if self.correction is not None:
            v, w = v + self.correction[..., 0], w + self.correction[..., 1]
            self.correction = None
        wheels = wheel_speeds(v, w, float(nominal.R), float(nominal.L))
        # Both wheels scaled by one factor: the commanded path curvature is kept, only the speed drops.
        peak = np.max(np.abs(wheels), axis=-1, keepdims=True)
        return wheels * np.minimum(1.0, self.options["max_wheel_speed"] / np.maximum(peak, 1e-12))

    def act(self, obs: np.ndarray, truth: np.ndarray | None = None) -> np.ndarray:
        """Normalized actions ``(B, n, 2)`` of the wheel controller tracking the law's references."""
        obs = np.asarray(obs, dtype=np.float64)
        if obs.ndim != 3 or obs.shape[-1] < OBS.size + FORMATION_OBS.size:
            raise ValueError(f"{self.name}: needs the formation task's observations (B, n, {OBS.size} + 9), got "
                             f"{obs.shape}; run it on a scenario with task: formation")
        ref = self.references(obs)
        B, n = obs.shape[:2]
        if self._fresh is None or self._fresh.shape[0] != B:
            self._prev, self._rate, self._fresh = ref.copy(), np.zeros_like(ref), np.ones(B, dtype=bool)
        assert self._prev is not None and self._rate is not None
        dt = self.context.control_dt
        alpha = dt / (self.options["derivative_filter"] + dt)
        rate = self._rate + alpha * ((ref - self._prev) / dt - self._rate)
        fresh = self._fresh
        rate[fresh] = 0.0
        self._rate, self._prev = rate, ref
        self._fresh = np.zeros(B, dtype=bool)
        wheel = obs[..., :OBS.size].copy()
        wheel[:, 1:, OBS.ref] = ref
        wheel[:, 1:, OBS.ref_dot] = rate
        action = np.asarray(self.inner.act(wheel, truth), dtype=float)
        self.estimate = self.inner.estimate
        return action

