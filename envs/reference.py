"""Planar reference curves and the wheel-speed references they induce (docs/model.md §3).

Every reference of this project is a curve of the form, per axis a ∈ {x, y},

    p_a(t) = c_a + v_a t + A_a sin(f_a t + φ_a)          [m]

packed as ``curve = (cx, cy, vx, vy, Ax, Ay, fx, fy, φx, φy)`` ([`CURVE_SIZE`][] floats).
Lissajous curves, circles and straight lines are all of this form, so a batch of episodes
with different reference kinds is evaluated by one function without branching.

The unicycle that follows the curve has speed and turn rate

    vd = √(ẋ² + ẏ²),   θ̇d = (ẋ ÿ − ẏ ẍ) / vd²

and the wheel references are ωRd = (vd + L θ̇d)/R, ωLd = (vd − L θ̇d)/R, with their time
derivatives from the third derivative of the curve (analytic, no differencing).  The
reference is singular where vd = 0; scenarios refuse curves that slow below a bound.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numba.extending import register_jitable

CURVE_SIZE = 10


@register_jitable
def curve_derivatives(t: Any, curve: Any) -> tuple[Any, Any, Any, Any, Any, Any, Any, Any]:
    """Return ``(x, y, ẋ, ẏ, ẍ, ÿ, x⃛, y⃛)`` of the packed curve at time ``t`` [s] (units m, m/s, …)."""
    sx = np.sin(curve[6] * t + curve[8])
    cx = np.cos(curve[6] * t + curve[8])
    sy = np.sin(curve[7] * t + curve[9])
    cy = np.cos(curve[7] * t + curve[9])
    Ax, Ay, fx, fy = curve[4], curve[5], curve[6], curve[7]
    x = curve[0] + curve[2] * t + Ax * sx
    y = curve[1] + curve[3] * t + Ay * sy
    xd = curve[2] + Ax * fx * cx
    yd = curve[3] + Ay * fy * cy
    xdd = -Ax * fx * fx * sx
    ydd = -Ay * fy * fy * sy
    xddd = -Ax * fx * fx * fx * cx
    yddd = -Ay * fy * fy * fy * cy
    return x, y, xd, yd, xdd, ydd, xddd, yddd


@register_jitable
def unicycle_reference(t: Any, curve: Any) -> tuple[Any, Any, Any, Any]:
    """Return ``(vd, θ̇d, v̇d, θ̈d)`` [m/s, rad/s, m/s², rad/s²] of the packed curve at ``t``."""
    _, _, xd, yd, xdd, ydd, xddd, yddd = curve_derivatives(t, curve)
    v2 = xd * xd + yd * yd
    v = np.sqrt(v2)
    cross = xd * ydd - yd * xdd
    dot = xd * xdd + yd * ydd
    thd = cross / v2
    vdot = dot / v
    thdd = (xd * yddd - yd * xddd) / v2 - 2.0 * cross * dot / (v2 * v2)
    return v, thd, vdot, thdd


@register_jitable
def wheel_reference(t: Any, curve: Any, R: Any, L: Any) -> tuple[Any, Any, Any, Any]:
    """Return ``(ωRd, ωLd, ω̇Rd, ω̇Ld)`` [rad/s, rad/s²] for wheel radius R and half-axle L [m]."""
    v, thd, vdot, thdd = unicycle_reference(t, curve)
    return (v + L * thd) / R, (v - L * thd) / R, (vdot + L * thdd) / R, (vdot - L * thdd) / R


@register_jitable
def reference_pose(t: Any, curve: Any) -> tuple[Any, Any, Any]:
    """Return the reference pose ``(x, y, θ)`` [m, m, rad] at ``t``, θ the tangent's heading."""
    x, y, xd, yd, _, _, _, _ = curve_derivatives(t, curve)
    return x, y, np.arctan2(yd, xd)


def min_speed(curve: np.ndarray, duration: float, dt: float, chunk: int = 1_000_000) -> tuple[float, float]:
    """Smallest reference speed vd [m/s] on the grid 0, dt, …, duration and the time it occurs.

    Evaluated ``chunk`` grid points at a time, so memory stays bounded for long episodes.
    """
    n = int(round(duration / dt)) + 1
    curve = np.asarray(curve, dtype=float)
    best, when = np.inf, 0.0
    for start in range(0, n, chunk):
        t = np.arange(start, min(n, start + chunk)) * dt
        with np.errstate(invalid="ignore", divide="ignore"):
            v = unicycle_reference(t, curve)[0]
        i = int(np.argmin(v))
        if not v[i] >= best:  # NaN (vd = 0 exactly) counts as the slowest
            best, when = float(v[i]), float(t[i])
            if not np.isfinite(best):
                break
    return best, when
