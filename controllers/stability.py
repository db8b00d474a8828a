"""Stability of the sampled feedback-linearization loop with a filtered lumped-uncertainty estimate.

The model (per wheel, the modes decoupled by An; x = An·u the commanded acceleration, Δ the
control period, D steps of measurement delay, r = A/An the true-over-nominal input gain):

    plant       ω_{k+1} = ω_k + Δ (r x_k + b)                       (b: drift and disturbance)
    measured    z_k = ω_{k−D}
    one-step    m_k = (z_{k+1} − z_k)/Δ − x_k = r x_{k−D} + b − x_k   (what the identifier sees)
    estimate    b̂ = F(z) m,   F = (1 − p₀)(1 − p)ⁿ zⁿ / ((z − p₀)(z − p)ⁿ)
    control     x_k = ṙ − b̂_k − k (z_k − r_k)

The identifier pairs the *delayed* measurement with the *latest* command (it cannot know D),
which is what makes delay destabilizing.  The paper-form RHONN with frozen weights is exactly
the first factor of F: its estimate b̂ = −λ(x̂ − z) obeys b̂_{k+1} = (1 − λΔ) b̂_k + λΔ m_k, so
p₀ = 1 − λΔ; ``p`` is a further filter on b̂ of order n (n first-order stages, ``neurorobust-lp``).
Closing the loop gives the characteristic polynomial

    P(z) = z^D (z − 1)(z − p₀)(z − p)ⁿ + k Δ r (z − p₀)(z − p)ⁿ + (1 − p₀)(1 − p)ⁿ zⁿ (z − 1)(r − z^D),

stable when every root lies inside the unit circle.  With p₀ = 0 (an ideal one-step estimate)
and k = 0, n = 1 it reduces to z (z − 1)·[z^D (z − 1) + (1 − p) r] = 0 (the z − 1 root is the plant's own
integrator, which any k > 0 moves inside), the condition (1 − p)·r < c*(D) with
c* = 2, 1, 0.618 for D = 0, 1, 2: one step of delay at r = 1 is marginal, two are unstable,
and a filter pole p buys a factor 1/(1 − p) of gain-ratio margin.  The adaptive weights of the
RHONN are not in this model; the robust variant keeps their law slow and σ-modified, so that
they only perturb it (see [`controllers.neurorobust`][]).  Nor is its input-gain identifier
([`controllers.input_gain`][]): it divides the command by θ̂, so the loop of this model holds with
r replaced by r/θ̂.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.polynomial import polynomial as P


def characteristic(p0: float, p: float, k: float, dt: float, r: float, delay: int, order: int = 1) -> np.ndarray:
    """Coefficients of P(z), lowest order first (module docstring)."""
    z = np.array([0.0, 1.0])
    zD = P.polypow(z, delay)
    filt = P.polymul([-p0, 1.0], P.polypow([-p, 1.0], order))  # (z − p₀)(z − p)ⁿ
    a = P.polymul(P.polymul(zD, [-1.0, 1.0]), filt)
    b = k * dt * r * filt
    c = (1.0 - p0) * (1.0 - p) ** order * P.polymul(P.polymul(P.polypow(z, order), [-1.0, 1.0]),
                                                     P.polysub([r], zD))
    return P.polyadd(P.polyadd(a, b), c)


def spectral_radius(p0: float, p: float, k: float, dt: float, r: float, delay: int, order: int = 1) -> float:
    """Largest root modulus of P(z): the loop is stable when it is below 1."""
    roots = P.polyroots(P.polytrim(characteristic(p0, p, k, dt, r, delay, order), 0.0))
    return float(np.max(np.abs(roots))) if roots.size else 0.0


def gain_ratio_bound(p0: float, p: float, k: float, dt: float, delay: int, order: int = 1, r_max: float = 20.0,
                     tol: float = 1e-4) -> float:
    """The largest r such that the loop is stable for every gain ratio in (0, r] (``r_max`` if it never fails).

    Scans r on a fine grid from 0 and refines the first crossing by bisection.
    """
    return _stable_up_to(lambda r: spectral_radius(p0, p, k, dt, r, delay, order) < 1.0, r_max, tol)


def linear_loop_radius(num: np.ndarray, den: np.ndarray, dt: float, r: float, delay: int) -> float:
    """Largest root modulus of the sampled FL loop closed by a linear controller K(z) = num/den from ε = r − ω to u.

    With the nominal decoupling the plant is ω_{k+1} = ω_k + Δ r u_k (r the input-gain ratio) measured D steps
    late, so the loop's characteristic polynomial is (z − 1) z^D den(z) + r Δ num(z) (coefficients lowest order
    first, as `numpy.polynomial` takes them).  ``controllers.lqi`` and ``controllers.hinf`` give their K(z).
    """
    char = P.polyadd(P.polymul(P.polymul(den, [-1.0, 1.0]), P.polypow([0.0, 1.0], delay)), r * dt * np.asarray(num))
    return float(np.max(np.abs(P.polyroots(P.polytrim(char, 0.0)))))


def linear_gain_ratio_bound(num: np.ndarray, den: np.ndarray, dt: float, delay: int, r_max: float = 20.0,
                            tol: float = 1e-4) -> float:
    """[`gain_ratio_bound`][] for a linear controller K(z) = num/den ([`linear_loop_radius`][])."""
    return _stable_up_to(lambda r: linear_loop_radius(num, den, dt, r, delay) < 1.0, r_max, tol)


def _stable_up_to(stable_at: Callable[[float], bool], r_max: float, tol: float) -> float:
    """The largest r with ``stable_at`` true on all of (0, r]: a grid from 0, the first crossing bisected."""
    grid = np.linspace(1e-3, r_max, 2001)
    stable = np.array([stable_at(r) for r in grid])
    if stable.all():
        return r_max
    first = int(np.argmin(stable))
    if first == 0:
        return 0.0
    lo, hi = grid[first - 1], grid[first]
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if stable_at(mid) else (lo, mid)
    return float(lo)
