"""Online identification of the input-gain ratio r = A/An per mode, for ``neurorobust-lp``.

Why modes.  Every plant of docs/model.md §1 has an input matrix A = [[a, b], [b, a]] (symmetric, equal
diagonal), and so does the nominal An: both have the eigenvectors (1, 1) (common mode, both wheels
alike, set by M) and (1, −1) (differential mode, set by M d² + J).  The gain mismatch A An⁻¹ is
therefore exactly two scalars per robot, r_c and r_d, and a commanded nominal acceleration
x = An τ reaches the plant as r x in each mode.  The heldout family moves r_d over 0.16–3.95 (d
down to 0.4 × nominal gives about 8 in the family's spec) and r_c over 0.3–2.5.

The regression.  With D steps of measurement delay and z the measured wheel speeds, the sampled
plant gives, per mode and for a piecewise-constant lumped uncertainty b,

    Δa_k = r Δx_{k−D} + Δb_k + noise,   a_k = (z_{k+1} − z_k)/Δ,   Δa_k = a_k − a_{k−1},

Δx_k = x_k − x_{k−1}.  Differencing removes every piecewise-constant term of b (the disturbance
steps, the Coriolis drift at slowly varying speed) except at the step instants, where the regressor
is near zero.  The identifier fits two one-lag models, Δa_k = θ_j Δx_{k−j} for j = 1 and 2, each by
the normalized gradient (NLMS) θ_j ← θ_j + μ e_j Δx_{k−j} / (ε + Δx²_{k−j}), e_j = Δa_k − θ_j Δx_{k−j},
and uses the larger: θ̂ = max(1, θ_1, θ_2).  Why these lags and that rule:

* The fit of the wrong lag converges to r times the regressor's normalized correlation between the
  two lags, at most 1: each fit estimates r from below, and the largest is the best such estimate.
* Measurement noise: Δa_k holds the noise samples of steps k+1, k and k−1, while x_{k−j} was
  computed from measurements up to k−j.  At lag 2 the regressor is independent of that noise
  (unbiased); at lag 1 it shares n_{k−1}, which enters x_{k−1} with the sign of −(k + (1 − p)λ),
  so the noise biases θ_1 *down*, the safe way.  At lag 0 the bias is upward (measured: a
  lag-0 fit climbs to 7 at the family's largest noise on a plant with r = 1), so there is none.
  D = 0 is not needed either: there the fixed-gain region reaches r ≈ 9, beyond the family's range.
* One-sided.  When r is beyond the fixed-gain region the loop oscillates, the regressor is then large
  and correlated from step to step, and the right lag's fit rises until the loop's effective ratio
  r/θ̂ is back inside the region, where the oscillation, and with it the excitation, ends (measured
  without noise at r = 3 and D = 2: θ̂ ≈ 2.1–2.2, r/θ̂ ≈ 1.4); under sensor noise it keeps drifting
  toward r, not beyond it on average.  Below the region's edge nothing needs identifying, and the
  fits, biased low there, are not trusted: the gain used never falls below 1, so the identifier only
  ever *detunes* the loop, a direction in which the fixed-gain region (0, bound] is safe.

The law divides its command by θ̂ (``τ = Θ̂⁻¹ An⁻¹(…)``).  The fits are projected onto
[θ_min, θ_max] with θ_min = 1/4 below 1, so that their noise excursions around 1 are not rectified
into detuning (measured, D = 0 at the family's largest noise, μ = 0.05: with the floor at 1 the gain
averages 1.08 and peaks at 1.6; at 1/4 it averages 1.00 and peaks at 1.08).  In normal operation,
where the noise-level excitation adapts at ε/(ε + Δx²) of the full rate, the gain stays near 1 and
the design is the fixed-gain one.  ε = 25 (rad/s²)² is about ten times the noise-driven Δx² at the
family's largest sensor noise (0.05 rad/s through a loop gain k + (1 − p)λ ≈ 25 s⁻¹, times √2 for
the difference).  μ is chosen by ``scripts/tune_gains.py`` with the other gains.
"""

from __future__ import annotations

import numpy as np

#: The regressors' lags [control steps] (module docstring).
LAGS = (1, 2)


def to_modes(v: np.ndarray) -> np.ndarray:
    """Wheel pairs ``(..., 2)`` (right, left) → (common, differential) = ((R + L)/2, (R − L)/2)."""
    out = np.empty(np.shape(v))
    out[..., 0] = 0.5 * (v[..., 0] + v[..., 1])
    out[..., 1] = 0.5 * (v[..., 0] - v[..., 1])
    return out


def to_wheels(m: np.ndarray) -> np.ndarray:
    """The inverse of [`to_modes`][]."""
    out = np.empty(np.shape(m))
    out[..., 0] = m[..., 0] + m[..., 1]
    out[..., 1] = m[..., 0] - m[..., 1]
    return out


def scale_modes(v: np.ndarray, factor: np.ndarray) -> np.ndarray:
    """Wheel pairs with their common and differential parts multiplied by ``factor`` ``(..., 2)``."""
    return to_wheels(to_modes(v) * factor)


def _per_fit(option: float | np.ndarray) -> float | np.ndarray:
    """An option, scalar or per episode ``(B, 1, 1)``, broadcast against the fits ``(B, n, 2, lags)``."""
    return np.asarray(option)[..., None] if np.ndim(option) else option


class InputGainIdentifier:
    """Batched input-gain identifier: the fit ``fit`` and the gain used ``theta`` = max(1, fit), ``(B, n, 2)``.

    Last axis (common, differential).

    Args:
        dt: control period Δ [s].
        rate: μ, the NLMS step (0: θ̂ stays 1, the fixed-gain design).
        eps: ε [(rad/s²)²], the regularizer of the normalization.
        theta_max, floor: the fit's projection [floor, θ_max].
    Options may be per-episode arrays ``(B, 1, 1)`` (the tuning script).
    """

    def __init__(self, shape: tuple[int, ...], dt: float, rate: float | np.ndarray, eps: float | np.ndarray,
                 theta_max: float | np.ndarray, floor: float | np.ndarray) -> None:
        B, n = shape
        self.dt, self.rate, self.eps, self.theta_max, self.floor = dt, rate, eps, theta_max, floor
        self.fit = np.ones((B, n, 2, len(LAGS)))
        self.theta = np.ones((B, n, 2))
        self.z_hist = np.zeros((B, n, 2, 3))              # z_k, z_{k−1}, z_{k−2} in modes [rad/s]
        self.x_hist = np.zeros((B, n, 2, max(LAGS) + 2))  # x_{k−1}, x_{k−2}, …: nominal accelerations [rad/s²]
        self.seen = np.zeros(B, dtype=np.int64)     # measurements seen, per episode

    def measure(self, z: np.ndarray) -> None:
        """Take the measurement z_k ``(B, n, 2)`` [rad/s]; update the fits with Δa_{k−1} against Δx_{k−1−j}."""
        self.z_hist = np.concatenate([to_modes(z)[..., None], self.z_hist[..., :-1]], -1)
        self.seen = self.seen + 1
        h = self.z_hist
        da = (h[..., 0] - 2.0 * h[..., 1] + h[..., 2]) / self.dt
        x = self.x_hist
        phi = np.stack([x[..., lag] - x[..., lag + 1] for lag in LAGS], -1)  # Δx_{k−1−lag}
        e = da[..., None] - self.fit * phi
        step = _per_fit(self.rate) * e * phi / (_per_fit(self.eps) + phi * phi)
        ready = (self.seen >= 3)[:, None, None, None]  # three measurements make the first second difference
        self.fit = np.clip(np.where(ready, self.fit + step, self.fit), _per_fit(self.floor), _per_fit(self.theta_max))
        self.theta = np.maximum(self.fit.max(axis=-1), 1.0)

    def command(self, x: np.ndarray) -> None:
        """Record the nominal acceleration An τ_k ``(B, n, 2)`` [rad/s²] of the torque applied at step k."""
        self.x_hist = np.concatenate([to_modes(x)[..., None], self.x_hist[..., :-1]], -1)
