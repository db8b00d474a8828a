"""Recurrent high-order neural network (RHONN) identifiers of the wheel dynamics (docs/model.md §6).

One neuron per identified state (ωR, ωL) of each robot; both neurons share the high-order
terms ζ.  Inputs pass through the sigmoid S(x) = tanh(x / s), scale s per signal, so every
term of ζ is bounded by 1.

Two forms, named apart (the paper's eqs. (11), (15), (27)–(29) and its series-parallel relative):

``paper``  x̂̇ = −λ x̂ + Wᵀ ζ(z, u),  b̂ = x̂̇ − An u
           ζ(z, u) = [1, S(z1), S(z2), S(u1), S(u2), S(z1)², S(z1)S(z2), S(z2)²]
``sp``     x̂̇ = −λ (x̂ − z) + An u + Wᵀ ζ(z),  b̂ = Wᵀ ζ(z)
           ζ(z) = [1, S(z1), S(z2), S(z1)², S(z1)S(z2), S(z2)²]

and the gradient law ẇi = −γ ζ ei, ei = x̂i − zi (the paper's eq. (15) with Γi = γ I).

Why these terms: b(ω) of docs/model.md §1 is a quadratic form in ω, so the second-order products of
S(z) represent it where S is near-linear; the constant term carries the disturbance and the
(A − An)u mismatch, which change in steps; the paper form must also carry λz + An·u through
the first-order terms, so its weights start at the values that represent them exactly in the
linear range of S (W₀: λ s_z on S(zi), An s_u on S(u)): the network starts as the nominal model
instead of from zero.  Measured (README, ``experiments/plot_weights.py``): on the paper scenario the
constant term carries 99 % of what learning adds; the quadratic terms, with S(z)² ≤ 0.01 at
s_z = 100 rad/s, contribute about 3e-4 rad/s², so in practice the network is an adaptive
integrator of the lumped uncertainty rather than an approximator of b(ω).

Discretization at the control period Δ: forward Euler.  The sampled plant obeys
z_{k+1} − z_k = Δ (An u_k + b̄_k) exactly, b̄_k the mean lumped uncertainty over the step, so
with Euler the identification error e_{k+1} = (1 − λΔ) e_k + Δ (b̂_k − b̄_k) is driven by the
estimation error alone, with no discretization bias (an exact-exponential update of the −λx̂
term would bias b̂ by (1 − (1 − e^{−λΔ})/(λΔ)) of ω̇).  With g = γ Δ² ‖ζ‖² the estimation error
obeys s² − (2 − λΔ − g) s + (1 − λΔ) = 0: λΔ = 0.5 and g = 0.5 give |s| = 0.71, a settling
time of about 3 control steps, well inside the stable region 0 < λΔ < 2, 0 < g < 2(2 − λΔ).
``normalized=True`` (the ``sp`` default) divides γ by ‖ζ‖² (normalized gradient), which holds
g fixed whatever the terms' magnitude; ``w_max`` projects W onto a ball (no weight drift).
"""

from __future__ import annotations

import numpy as np

from controllers.base import NominalModel


def _terms_paper(yz: np.ndarray, yu: np.ndarray) -> np.ndarray:
    one = np.ones(yz.shape[:-1] + (1,))
    return np.concatenate([one, yz, yu, yz[..., :1] ** 2, yz[..., :1] * yz[..., 1:], yz[..., 1:] ** 2], -1)


def _terms_sp(yz: np.ndarray) -> np.ndarray:
    one = np.ones(yz.shape[:-1] + (1,))
    return np.concatenate([one, yz, yz[..., :1] ** 2, yz[..., :1] * yz[..., 1:], yz[..., 1:] ** 2], -1)


def _dot(zeta: np.ndarray, W: np.ndarray) -> np.ndarray:
    """Σ_l ζ_l W_li ``(B, n, 2)``, summed in a fixed order (a batch equals its episodes bit for bit)."""
    out = zeta[..., 0, None] * W[..., 0, :]
    for j in range(1, zeta.shape[-1]):
        out = out + zeta[..., j, None] * W[..., j, :]
    return out


def _sumsq(x: np.ndarray) -> np.ndarray:
    """Σ x² over the last axis in a fixed order."""
    out = x[..., 0] * x[..., 0]
    for j in range(1, x.shape[-1]):
        out = out + x[..., j] * x[..., j]
    return out


class RHONN:
    """Batched RHONN identifier; state ``x_hat`` (B, n, 2), weights ``W`` (B, n, L, 2).

    Args:
        form: ``"paper"`` or ``"sp"`` (module docstring).
        model: the nominal model (An).
        dt: control period Δ [s].
        lam: λ [1/s]; gamma: γ; s_z: sigmoid scale of ω [rad/s]; s_u: of τ [N·m].
        normalized: divide γ by ‖ζ‖²; w_max: radius of the weight ball ‖W − W₀‖ ≤ w_max (inf: none);
        sigma: σ of the σ-modification ẇ = −γ(ζ e + σ (w − w₀)) [1/s·(unit ζ)⁻²] (0: the plain
            gradient law), which pulls the weights back to their initial values W₀ and so keeps them
            bounded under noise and persistent disturbances (Ioannou & Kokotović's σ-modification).
    """

    def __init__(self, form: str, model: NominalModel, dt: float, lam: float, gamma: float, s_z: float, s_u: float,
                 normalized: bool, w_max: float, sigma: float = 0.0) -> None:
        if form not in ("paper", "sp"):
            raise ValueError(f"RHONN form must be 'paper' or 'sp', got {form!r}")
        self.form, self.model, self.dt = form, model, dt
        # Gains may be per-episode arrays (B, 1, 1) (the tuning script); γ then acts on W (B, n, L, 2).
        self.lam, self.s_z, self.s_u = lam, s_z, s_u
        self.gamma = np.asarray(gamma)[..., None] if np.ndim(gamma) else gamma
        self.normalized, self.w_max = normalized, w_max
        self.sigma = np.asarray(sigma)[..., None] if np.ndim(sigma) else sigma
        self.x_hat: np.ndarray | None = None
        self.W: np.ndarray | None = None
        self.W0: np.ndarray | None = None
        self._zeta: np.ndarray | None = None

    @property
    def num_terms(self) -> int:
        """L, the number of high-order terms."""
        return 8 if self.form == "paper" else 6

    def zeta(self, z: np.ndarray, u: np.ndarray) -> np.ndarray:
        """ζ(z, u) ``(B, n, L)`` for wheel speeds z and torques u ``(B, n, 2)``."""
        yz = np.tanh(z / self.s_z)
        if self.form == "sp":
            return _terms_sp(yz)
        return _terms_paper(yz, np.tanh(u / self.s_u))

    def reset(self, z: np.ndarray) -> None:
        """Start at x̂ = z, with W₀ (zero for ``sp``; the nominal model for ``paper``)."""
        B, n = z.shape[:2]
        self.x_hat = z.copy()
        W = np.zeros((B, n, self.num_terms, 2))
        if self.form == "paper":
            lam = np.broadcast_to(self.lam, (B, n, 2))
            W[..., 1, 0] = lam[..., 0] * self.s_z
            W[..., 2, 1] = lam[..., 1] * self.s_z
            W[..., 3:5, :] = self.model.An.T * self.s_u  # row j (input u_j) → column i: An[i, j] s_u
        self.W = W
        self.W0 = W.copy()
        self._zeta = None

    def estimate(self, z: np.ndarray, u_last: np.ndarray) -> np.ndarray:
        """b̂ ``(B, n, 2)`` [rad/s²] for the current measurement, with u held at its last value."""
        assert self.W is not None and self.x_hat is not None
        zeta = self.zeta(z, u_last)
        out = _dot(zeta, self.W)
        if self.form == "paper":
            out = out - self.lam * self.x_hat - self.model.accel(u_last)
        return out

    def update(self, z: np.ndarray, u: np.ndarray) -> None:
        """Advance one control step: measurement z_k, applied torque u_k (called after choosing u_k).

        The weights are updated with the error of the *next* measurement, so this stores
        ζ_k and x̂_{k+1}; [`learn`][] completes the step when z_{k+1} arrives.
        """
        assert self.W is not None and self.x_hat is not None
        zeta = self.zeta(z, u)
        net = _dot(zeta, self.W)
        if self.form == "paper":
            xdot = -self.lam * self.x_hat + net
        else:
            xdot = -self.lam * (self.x_hat - z) + self.model.accel(u) + net
        self.x_hat = self.x_hat + self.dt * xdot
        self._zeta = zeta

    def learn(self, z_next: np.ndarray) -> None:
        """Gradient step W ← W − γ Δ ζ_k e_{k+1}ᵀ with e_{k+1} = x̂_{k+1} − z_{k+1}."""
        if self._zeta is None:
            return
        assert self.W is not None and self.x_hat is not None
        e = self.x_hat - z_next
        gain = self.gamma * self.dt
        if self.normalized:
            gain = gain / (self.dt * self.dt * _sumsq(self._zeta))[..., None, None]
        self.W = self.W - gain * self._zeta[..., :, None] * e[..., None, :]
        if np.any(np.asarray(self.sigma) != 0):
            assert self.W0 is not None
            self.W = self.W - self.gamma * self.dt * self.sigma * (self.W - self.W0)
        if np.isfinite(self.w_max):  # projection onto the ball ‖W − W₀‖ ≤ w_max (W₀ = 0 for ``sp``)
            assert self.W0 is not None
            dW = self.W - self.W0
            norm = np.sqrt(_sumsq(dW.reshape(dW.shape[:2] + (-1,))))[..., None, None]
            self.W = self.W0 + dW * np.minimum(1.0, self.w_max / np.maximum(norm, 1e-300))
