"""Wheel dynamics of the differential-drive robot: pure, batched functions (docs/model.md §1).

State   ω = (ωR, ωL), right and left wheel angular velocity [rad/s], arrays shaped ``(..., 2)``.
Input   τ = (τR, τL), wheel torques [N·m], shaped ``(..., 2)``.
Disturbance d = (dR, dL), wheel accelerations [rad/s²], shaped ``(..., 2)``.
Params  [`PlantParams`][envs.params.PlantParams] or a packed array ``(..., 5)`` (M, d, R, L, J).

The model (the paper's eq. (16) solved for the accelerations, Δ = m1² − m2²):

    ω̇R = b1(ω) + a11 τR + a12 τL + dR,   b1 =  V (ωL − ωR)(m1 ωL + m2 ωR) / Δ
    ω̇L = b2(ω) + a21 τR + a22 τL + dL,   b2 = −V (ωL − ωR)(m2 ωL + m1 ωR) / Δ
    a11 = a22 = m1 / (R Δ),  a12 = a21 = −m2 / (R Δ)

The scalar functions marked ``register_jitable`` are the only place these equations are
written: they run elementwise on numpy arrays from Python and are inlined into the numba
kernel of [`envs.kernel`][].
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numba.extending import register_jitable

from envs.params import PARAM_NAMES, PlantParams, lumped_params

ParamsLike = PlantParams | np.ndarray


@register_jitable
def model_coefficients(M: Any, d: Any, R: Any, L: Any, J: Any) -> tuple[Any, Any, Any, Any, Any]:
    """Return ``(m1, m2, c, a11, a12)``: m1, m2 [kg·m], c = V / Δ [1/(kg·m)], a11, a12 [(rad/s²)/(N·m)].

    Units: m1, m2, V are [kg·m] (docs/model.md §2), Δ = m1² − m2² [kg²·m²]; so b(ω) = c·(…) is in
    rad/s² (radians dimensionless) and a = m/(RΔ) in 1/(kg·m²) = (rad/s²)/(N·m).
    """
    m1, m2, V = lumped_params(M, d, R, L, J)
    det = m1 * m1 - m2 * m2
    return m1, m2, V / det, m1 / (R * det), -m2 / (R * det)


@register_jitable
def coriolis(wR: Any, wL: Any, m1: Any, m2: Any, c: Any) -> tuple[Any, Any]:
    """The drift b(ω) = (b1, b2) of docs/model.md §1 [rad/s²], with c = V / Δ."""
    e = wL - wR
    return c * e * (m1 * wL + m2 * wR), -c * e * (m2 * wL + m1 * wR)


@register_jitable
def rk4_wheels(
    wR: Any, wL: Any, gR: Any, gL: Any, m1: Any, m2: Any, c: Any, h: Any
) -> tuple[Any, Any, Any, Any]:
    """One classical RK4 step of ω̇ = b(ω) + g, with g = Aτ + d held constant over the step.

    Returns ``(ωR', ωL', ΔφR, ΔφL)``: the new wheel speeds [rad/s] and the RK4 quadrature of
    ∫ω dt over the step, the wheel angle increments [rad] (exact for the heading, which is
    linear in ω).
    """
    b1, b2 = coriolis(wR, wL, m1, m2, c)
    k1R, k1L = b1 + gR, b2 + gL
    r2, l2 = wR + 0.5 * h * k1R, wL + 0.5 * h * k1L
    b1, b2 = coriolis(r2, l2, m1, m2, c)
    k2R, k2L = b1 + gR, b2 + gL
    r3, l3 = wR + 0.5 * h * k2R, wL + 0.5 * h * k2L
    b1, b2 = coriolis(r3, l3, m1, m2, c)
    k3R, k3L = b1 + gR, b2 + gL
    r4, l4 = wR + h * k3R, wL + h * k3L
    b1, b2 = coriolis(r4, l4, m1, m2, c)
    k4R, k4L = b1 + gR, b2 + gL
    h6 = h / 6.0
    new_R = wR + h6 * (k1R + 2.0 * k2R + 2.0 * k3R + k4R)
    new_L = wL + h6 * (k1L + 2.0 * k2L + 2.0 * k3L + k4L)
    dphi_R = h6 * (wR + 2.0 * r2 + 2.0 * r3 + r4)
    dphi_L = h6 * (wL + 2.0 * l2 + 2.0 * l3 + l4)
    return new_R, new_L, dphi_R, dphi_L


def _unpack(params: ParamsLike) -> tuple[np.ndarray, ...]:
    packed = params.as_array() if isinstance(params, PlantParams) else np.asarray(params, dtype=float)
    if packed.shape[-1:] != (len(PARAM_NAMES),):
        raise ValueError(f"packed params must be shaped (..., 5) in order {PARAM_NAMES}, got {packed.shape}")
    return tuple(packed[..., i] for i in range(len(PARAM_NAMES)))


def _pair(x: Any, name: str) -> np.ndarray:
    arr = np.asarray(x, dtype=float)
    if arr.shape[-1:] != (2,):
        raise ValueError(f"{name} must be shaped (..., 2) ordered (right, left), got {arr.shape}")
    return arr


def input_matrix(params: ParamsLike) -> np.ndarray:
    """A = [[a11, a12], [a21, a22]] = [[m1, m2], [m2, m1]]⁻¹ / R, shaped ``(..., 2, 2)`` [(rad/s²)/(N·m)]."""
    _, _, _, a11, a12 = model_coefficients(*_unpack(params))
    return np.stack([np.stack([a11, a12], -1), np.stack([a12, a11], -1)], -2)


def drift(omega: Any, params: ParamsLike) -> np.ndarray:
    """b(ω) of docs/model.md §1, shaped like ``omega`` ``(..., 2)`` [rad/s²]."""
    omega = _pair(omega, "omega")
    m1, m2, c, _, _ = model_coefficients(*_unpack(params))
    return np.stack(coriolis(omega[..., 0], omega[..., 1], m1, m2, c), -1)


def wheel_accel(omega: Any, tau: Any, params: ParamsLike, disturbance: Any = None) -> np.ndarray:
    """ω̇ = b(ω) + A τ + d (docs/model.md §1; the paper's eq. (16)), shaped ``(..., 2)`` [rad/s²]."""
    omega, tau = _pair(omega, "omega"), _pair(tau, "tau")
    dist = np.zeros(2) if disturbance is None else _pair(disturbance, "disturbance")
    m1, m2, c, a11, a12 = model_coefficients(*_unpack(params))
    b1, b2 = coriolis(omega[..., 0], omega[..., 1], m1, m2, c)
    aR = b1 + a11 * tau[..., 0] + a12 * tau[..., 1] + dist[..., 0]
    aL = b2 + a12 * tau[..., 0] + a11 * tau[..., 1] + dist[..., 1]
    return np.stack([aR, aL], -1)


def rk4_step(omega: Any, tau: Any, params: ParamsLike, dt: float, disturbance: Any = None) -> np.ndarray:
    """Advance ω by one fixed RK4 step of ``dt`` seconds with τ and d held; shape ``(..., 2)``."""
    omega, tau = _pair(omega, "omega"), _pair(tau, "tau")
    dist = np.zeros(2) if disturbance is None else _pair(disturbance, "disturbance")
    m1, m2, c, a11, a12 = model_coefficients(*_unpack(params))
    gR = a11 * tau[..., 0] + a12 * tau[..., 1] + dist[..., 0]
    gL = a12 * tau[..., 0] + a11 * tau[..., 1] + dist[..., 1]
    new_R, new_L, _, _ = rk4_wheels(omega[..., 0], omega[..., 1], gR, gL, m1, m2, c, dt)
    return np.stack(np.broadcast_arrays(new_R, new_L), -1)


def kinetic_energy(omega: Any, params: ParamsLike) -> np.ndarray:
    """½ ωᵀ [[m1, m2], [m2, m1]] ω, shaped ``(...)`` [N]: the kinetic energy [J] divided by R [m].

    Eq. (16) is the Newton–Euler model divided by R (its right side is τ/R), so R·[[m1, m2], [m2, m1]]
    is the wheels' inertia matrix [kg·m²]; the conserved quantity of the test is this energy over R.
    """
    omega = _pair(omega, "omega")
    m1, m2, _ = lumped_params(*_unpack(params))
    wR, wL = omega[..., 0], omega[..., 1]
    return 0.5 * (m1 * wR * wR + 2.0 * m2 * wR * wL + m1 * wL * wL)
