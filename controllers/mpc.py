"""Offset-free linear MPC on the nominal wheel-speed model, the torque limit a hard constraint (OSQP).

**Model.** Per robot, the nominal plant of docs/model.md §1 sampled at Δ with the drift frozen over the
horizon at its current value and a constant disturbance state (the standard offset-free construction,
Pannocchia & Rawlings 2003; Maeder, Borrelli & Morari 2009):

    ω_{j+1} = ω_j + Δ (b_n(ω̂_k) + An τ_j + d̂_k),     d_{j+1} = d_j,

LTI in τ, so the torque box stays a box and the QP's Hessian is constant (built and factorized once).
Freezing b_n costs little: the drift is a few rad/s² and changes on the reference's time scale (seconds),
not the horizon's (0.2 s), and what the frozen model misses (drift change, parameter change, A − An,
external d) is what the disturbance state estimates.  The reference is extrapolated with the
derivative the env gives, r_{k+j} = r_k + jΔ ṙ_k.

**Cost.** With e_j = ω_j − r_{k+j} and the error acceleration a_j = An τ_j + b_n + d̂ − ṙ_k (zero when τ is
the feed-forward that tracks exactly),

    min  Σ_{j=1..N} q ‖e_j‖² + Σ_{j=0..N−1} ‖a_j‖²   s.t.  |τ_j| ≤ τ_max  (every wheel, every step),

inputs blocked as 1, 1, 2, 4, 8, … steps (the last block fills the horizon).  Penalizing a, not τ,
makes it offset-free: under a constant disturbance the optimum at e = 0 is a = 0, the exact
feed-forward, so no error is left.  Unconstrained, the law is a = −k_eff e, nominal feedback
linearization with the disturbance estimate removed, k_eff ≈ √q (the infinite-horizon LQ gain of
ė = a); the constraint is what MPC adds.

**Solving it, batched.** The QP is condensed (the blocked inputs alone, 2 per block per robot) and
its Hessian is the same for every robot, so every robot of every episode is solved at once in two
exact steps.  First the unconstrained optimum −H⁻¹q of every robot (one precomputed matrix, applied
elementwise): where it satisfies the box it *is* the QP's solution (a convex QP whose unconstrained
minimizer is feasible has no active constraint; explicit MPC's central region).  Only the robots
where it does not go to OSQP, one solver per robot (episode slot × robot), set up at the first such
step and then warm-started from that robot's last solution, ``update(q=...)`` the only change.  One
solver per slot rather than one block-diagonal QP keeps a batch bit for bit equal to its episodes
run alone (OSQP's stopping test would otherwise couple the slots), which the project's tests demand of
every controller.  ``solve_seconds`` records each control step's QP time, ``osqp_solves`` how many
robots needed OSQP.

**Observer** (per wheel, on the same model): prediction ω̂⁻ = ω̂ + Δ(b_n(ω̂) + An τ_applied + d̂),
innovation ε = z − ω̂⁻, then ω̂ = ω̂⁻ + L_x ε, d̂ = d̂ + L_d ε with L_x = 1 − p_x p_d,
L_d = (1 − p_x)(1 − p_d)/Δ, which places the estimation error's poles at p = exp(−ℓΔ) for the rates
``obs_x`` and ``obs_d`` [1/s].

Options: ``q`` [1/s²] tracking weight over the acceleration weight (k_eff ≈ √q), ``horizon`` N [steps],
``obs_x``, ``obs_d`` observer rates [1/s], ``eps`` OSQP's absolute and relative tolerance.
"""

from __future__ import annotations

import time
from collections import deque
from typing import Any

import numpy as np

from controllers.base import ControlContext, ControllerBase
from controllers.search_space import BANDWIDTH_CEILING, OBSERVER_CEILING, Range

RECORD_STEPS = 100_000
"""How many control steps' solve times a controller keeps (a long training run would otherwise grow them)."""


def input_blocks(horizon: int) -> tuple[int, ...]:
    """Move-blocking lengths 1, 1, 2, 4, … summing to ``horizon`` steps (the last one cut to fit)."""
    if horizon < 1:
        raise ValueError(f"mpc: horizon must be at least 1 step, got {horizon}")
    blocks: list[int] = []
    size = 1
    while sum(blocks) < horizon:
        blocks.append(min(size, horizon - sum(blocks)))
        size = 1 if len(blocks) == 1 else 2 * size
    return tuple(blocks)


def condensed_cost(horizon: int, q: float, dt: float, blocks: tuple[int, ...] | None = None,
                   ) -> tuple[np.ndarray, np.ndarray, tuple[int, ...]]:
    """One wheel's condensed cost in the blocked error accelerations w (one per block) [rad/s²].

    The cost is ½ wᵀ H w + e₀ gᵀ w + const for e_j = e₀ + Δ Σ_{i<j} a_i, a = T w (T expands blocks to
    steps; ``blocks`` default [`input_blocks`][]); returns ``H`` (nb, nb), ``g`` (nb,) and the blocks.
    """
    blocks = input_blocks(horizon) if blocks is None else tuple(blocks)
    if sum(blocks) != horizon or min(blocks) < 1:
        raise ValueError(f"mpc: blocks {blocks} must be positive and sum to the horizon {horizon}")
    T = np.zeros((horizon, len(blocks)))
    start = 0
    for i, n in enumerate(blocks):
        T[start:start + n, i] = 1.0
        start += n
    S = np.tril(np.ones((horizon, horizon)))  # e_{j+1} − e₀ = Δ Σ_{i≤j} a_i, j = 0..N−1
    ST = dt * S @ T
    H = 2.0 * (q * ST.T @ ST + T.T @ T)
    g = 2.0 * q * ST.T @ np.ones(horizon)
    return H, g, blocks


def unconstrained_gain(horizon: int, q: float, dt: float) -> float:
    """k_eff [1/s]: the unconstrained law's first move is a₀ = −k_eff e₀."""
    H, g, _ = condensed_cost(horizon, q, dt)
    return float(np.linalg.solve(H, g)[0])


class MPC(ControllerBase):
    """Offset-free condensed linear MPC with a hard torque box, all robots in one OSQP QP (module docstring)."""

    name = "mpc"
    defaults: dict[str, Any] = {"q": 150.0, "horizon": 20.0, "obs_x": 1000.0, "obs_d": 10.0, "eps": 1e-6}
    # k_eff ≈ √q: q up to the bandwidth ceiling squared; the disturbance observer's rate below the observer
    # ceiling (controllers/search_space.py); the horizon, the state observer and OSQP's tolerance stay fixed
    search_space = {"q": Range(25.0, BANDWIDTH_CEILING**2, log=True), "obs_d": Range(2.0, OBSERVER_CEILING, log=True)}

    def __init__(self, context: ControlContext | None = None, **options: Any) -> None:
        super().__init__(context, **options)
        for key in ("q", "horizon", "eps"):
            if np.ndim(self.options[key]) != 0:
                raise ValueError(f"mpc: {key} must be one number (the QP's Hessian is shared by the batch)")
        horizon = self.opt("horizon")
        if horizon != int(horizon) or horizon < 1:
            raise ValueError(f"mpc: horizon must be a whole number of steps >= 1, got {horizon:g}")
        if not self.opt("q") > 0 or not self.opt("eps") > 0:
            raise ValueError("mpc: q and eps must be positive")
        if np.any(np.asarray(self.opt("obs_x")) <= 0) or np.any(np.asarray(self.opt("obs_d")) <= 0):
            raise ValueError("mpc: the observer rates obs_x and obs_d must be positive")
        dt = self.context.control_dt
        px, pd = np.exp(-np.asarray(self.opt("obs_x")) * dt), np.exp(-np.asarray(self.opt("obs_d")) * dt)
        self._Lx, self._Ld = 1.0 - px * pd, (1.0 - px) * (1.0 - pd) / dt
        H, g, self.blocks = condensed_cost(int(horizon), self.opt("q"), dt)
        # The solver's variables are modal accelerations y [rad/s²] (coordinates in the orthonormal basis
        # (1, 1)/√2, (1, −1)/√2 that diagonalizes An, docs/model.md §1): there the cost is H ⊗ I, as well
        # conditioned as one wheel's, where in torques it would carry An's 24:1 mode ratio squared and
        # leave OSQP's answer loose along the common mode.  The box is on u = M y, M = V diag(1/(τ_max g)).
        V = np.array([[1.0, 1.0], [1.0, -1.0]]) / np.sqrt(2.0)
        gains = np.diag(V.T @ self.model.An @ V)  # common- and differential-mode gains [(rad/s²)/(N·m)]
        self._V = V
        self._M = V / (self.context.torque_limit * gains)  # y → normalized torque u ∈ [−1, 1]
        self._scale = float(np.max(np.diag(H)))  # OSQP sees a cost of order 1
        self._P1 = np.kron(H, np.eye(2)) / self._scale  # variables ordered (block, mode)
        self._h1 = H.sum(axis=1) / self._scale  # H·1: the constant offset's weight per block
        self._g = g / self._scale
        self._P1_inv = np.linalg.inv(self._P1)
        self.solve_seconds: deque[float] = deque(maxlen=RECORD_STEPS)
        """Wall time of each control step's QP stage, every robot of the batch [s] (the latest steps)."""
        self.osqp_solves: deque[int] = deque(maxlen=RECORD_STEPS)
        """How many robots needed OSQP (the box active) at each control step (the latest steps)."""

    def _reset_state(self, shape: tuple[int, ...]) -> None:
        self.omega_hat: np.ndarray | None = None
        self.d_hat = np.zeros(shape + (2,))
        self.solvers = np.full(shape, None, dtype=object)
        """One OSQP solver per robot of each episode, made at its first step with the box active."""
        self.last_y = np.zeros(shape + (self._P1.shape[0],))
        """Each robot's last QP solution (modal accelerations), OSQP's warm start."""

    def _new_solver(self, linear: np.ndarray) -> Any:
        import osqp
        import scipy.sparse as sp

        n = self._P1.shape[0]
        solver = osqp.OSQP()
        eps = self.opt("eps")
        solver.setup(P=sp.csc_matrix(np.triu(self._P1)), q=linear,
                     A=sp.kron(sp.identity(n // 2, format="csc"), sp.csc_matrix(self._M), format="csc"),
                     l=-np.ones(n), u=np.ones(n), eps_abs=eps, eps_rel=eps, max_iter=10000, polishing=False,
                     warm_starting=True, verbose=False)
        return solver

    def linear_term(self, e0: np.ndarray, c: np.ndarray) -> np.ndarray:
        """The QP's linear term ``(..., nb·2)`` in modal accelerations.

        For errors e₀ ``(..., 2)`` [rad/s] and offsets c = b_n + d̂ − ṙ ``(..., 2)`` [rad/s²]:
        (H·1) ⊗ Vᵀc + g ⊗ Vᵀe₀, scaled like the Hessian.  Written elementwise, so that a batch gives its
        episodes' numbers bit for bit (a batched matmul may reorder the sums).
        """
        Vc, Ve = _times(c, self._V.T), _times(e0, self._V.T)
        q = self._h1[:, None] * Vc[..., None, :] + self._g[:, None] * Ve[..., None, :]
        return q.reshape(q.shape[:-2] + (-1,))

    def torques(self, y: np.ndarray) -> np.ndarray:
        """Normalized torques u ``(..., nb·2)`` (block, wheel) of modal accelerations y ``(..., nb·2)``."""
        u = _times(y.reshape(y.shape[:-1] + (-1, 2)), self._M)
        return u.reshape(y.shape)

    def unconstrained(self, e0: np.ndarray, c: np.ndarray) -> np.ndarray:
        """The optimum without the torque box, as normalized torques ``(..., nb·2)``."""
        return self.torques(self._unconstrained_y(self.linear_term(e0, c)))

    def _unconstrained_y(self, linear: np.ndarray) -> np.ndarray:
        return -_times(linear, self._P1_inv)

    def solve(self, e0: np.ndarray, c: np.ndarray) -> np.ndarray:
        """The QP's solution as normalized torques ``(B, n, nb·2)`` (block, wheel) for e₀ and c ``(B, n, 2)``.

        Exact where the box is inactive (the unconstrained optimum), OSQP per robot elsewhere (module
        docstring); the batch must be the shape given to ``_reset_state``.
        """
        start = time.perf_counter()
        linear = self.linear_term(e0, c)
        y = self._unconstrained_y(linear)
        u = self.torques(y)
        active = np.any(np.abs(u) > 1.0, axis=-1)
        for i, j in zip(*np.nonzero(active), strict=True):
            solver = self.solvers[i, j]
            if solver is None:
                solver = self.solvers[i, j] = self._new_solver(linear[i, j])
            else:
                solver.update(q=linear[i, j])
            solver.warm_start(x=self.last_y[i, j])
            result = solver.solve(raise_error=False)
            x = np.asarray(result.x, dtype=float)
            # An unsolved QP (never seen: the box is always feasible) keeps the clipped unconstrained
            # optimum rather than passing NaN on.
            if x.shape == y[i, j].shape and np.all(np.isfinite(x)):
                y[i, j] = x
                u[i, j] = self.torques(x)
        self.last_y = y
        self.solve_seconds.append(time.perf_counter() - start)
        self.osqp_solves.append(int(active.sum()))
        return np.clip(u, -1.0, 1.0)  # OSQP meets the box to its tolerance; the clip makes it exact

    def _control(self, omega: np.ndarray, ref: np.ndarray, ref_dot: np.ndarray, last_tau: np.ndarray,
                 truth: np.ndarray | None) -> np.ndarray:
        dt = self.context.control_dt
        if self.omega_hat is None:
            self.omega_hat = omega.copy()
        else:
            pred = self.omega_hat + dt * (self.model.drift(self.omega_hat) + self.model.accel(last_tau) + self.d_hat)
            innovation = omega - pred
            self.omega_hat = pred + self._Lx * innovation
            self.d_hat = self.d_hat + self._Ld * innovation
        b = self.model.drift(self.omega_hat)
        self.estimate = b + self.d_hat
        u = self.solve(self.omega_hat - ref, b + self.d_hat - ref_dot)
        return u[..., :2] * self.context.torque_limit


def _times(x: np.ndarray, M: np.ndarray) -> np.ndarray:
    """The product M x per row: ``(..., m)`` → ``(..., k)`` for M (k, m), summed in a fixed order per element."""
    out = np.zeros(x.shape[:-1] + (M.shape[0],))
    for j in range(M.shape[1]):
        out += x[..., j, None] * M[:, j]
    return out
