"""Tracking metrics: pure functions of logged trajectories, each defined in its docstring.

Conventions.  Errors e = ω − target [rad/s] on the control grid t_k = k Δ, arrays
``(T + 1, ...)`` whose entry k belongs to t_k (entry 0 is the reset state).  A window
[t0, t1) selects the entries with t0 ≤ t_k < t1; integrals are rectangle sums Σ f(t_k) Δ over
it (exact for the zero-order-held torques; first order for the errors, whose sampling error
at Δ = 10 ms is far below the differences the tables rank).  NaN entries (after an episode
ended or failed) are excluded.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

#: Band [rad/s] that defines recovery: |e| must stay below it until the window ends.
RECOVERY_BAND = 0.05

#: Errors in the first second are the start transient; ``peak_error`` skips them.
PEAK_SKIP = 1.0

#: After an event ends, recovery is measured over this long [s] (or until the next event or the end).
RELEASE_WINDOW = 5.0

#: Length [s] of the windows of the success rule's windowed RMS ([`worst_window_rms`][],
#: [`evaluation.success`][]).
SUCCESS_WINDOW = 1.0

#: Settling allowance [s] of the success rule: after the start and after each event's onset and end,
#: this long is left out of [`worst_window_rms`][] ([`settled_mask`][]).
SETTLING_ALLOWANCE = 1.0


def window_mask(time: np.ndarray, t0: float, t1: float) -> np.ndarray:
    """Boolean mask ``(T + 1,)`` of t0 ≤ t_k < t1."""
    return (time >= t0 - 1e-9) & (time < t1 - 1e-9)


def _sel(x: np.ndarray, mask: np.ndarray) -> np.ndarray:
    return x[mask]


def rmse(e: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """√(mean over the window of e²) [rad/s], per trailing index (NaN if the window holds no sample)."""
    sel = _sel(e, mask).astype(float)
    count = np.sum(np.isfinite(sel), axis=0)
    total = np.nansum(sel ** 2, axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(count > 0, np.sqrt(total / np.maximum(count, 1)), np.nan)


def iae(e: np.ndarray, mask: np.ndarray, dt: float) -> np.ndarray:
    """Integral of |e| dt over the window [rad]."""
    return np.nansum(np.abs(_sel(e, mask).astype(float)), axis=0) * dt


def ise(e: np.ndarray, mask: np.ndarray, dt: float) -> np.ndarray:
    """Integral of e² dt over the window [rad²/s]."""
    return np.nansum(_sel(e, mask).astype(float) ** 2, axis=0) * dt


def itae(e: np.ndarray, time: np.ndarray, mask: np.ndarray, dt: float) -> np.ndarray:
    """Integral of (t − t0) |e| dt over the window, t0 its first sample [rad·s]."""
    t = time[mask]
    w = (t - t[0]) if t.size else t
    shape = (-1,) + (1,) * (e.ndim - 1)
    return np.nansum(w.reshape(shape) * np.abs(_sel(e, mask).astype(float)), axis=0) * dt


def peak_error(e: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Max |e| over the window [rad/s] (callers pass a window that skips the start transient)."""
    sel = np.abs(_sel(e, mask).astype(float))
    if sel.shape[0] == 0:
        return np.full(e.shape[1:], np.nan)
    with np.errstate(invalid="ignore"):
        return np.nanmax(np.where(np.isnan(sel), -np.inf, sel), axis=0)


def control_energy(tau: np.ndarray, mask: np.ndarray, dt: float) -> np.ndarray:
    """Integral of τᵀτ dt over the window [N²·m²·s], summed over the two wheels (last axis)."""
    return np.nansum(_sel(tau, mask).astype(float) ** 2, axis=(0, -1)) * dt


def torque_variation(tau: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Total variation Σ_k |τ_{k+1} − τ_k| over the window [N·m], per wheel: the chattering measure."""
    sel = _sel(tau, mask).astype(float)
    return np.nansum(np.abs(np.diff(sel, axis=0)), axis=0)


def recovery_time(e: np.ndarray, time: np.ndarray, t0: float, t1: float, band: float = RECOVERY_BAND) -> np.ndarray:
    """Seconds after t0 from which |e| stays below ``band`` until t1 (inf if it never does) [s].

    0 when |e| is inside the band throughout the window.
    """
    mask = window_mask(time, t0, t1)
    sel = np.abs(_sel(e, mask).astype(float))
    t = time[mask]
    if sel.shape[0] == 0:
        return np.full(e.shape[1:], np.nan)
    outside = ~(sel < band)  # NaN counts as outside
    any_out = outside.any(axis=0)
    last_out = sel.shape[0] - 1 - np.argmax(outside[::-1], axis=0)
    rec = np.where(last_out + 1 < t.size, t[np.minimum(last_out + 1, t.size - 1)] - t0, np.inf)
    return np.where(any_out, rec, 0.0)


def settled_mask(time: np.ndarray, end: float, changes: Sequence[float],
                 allowance: float = SETTLING_ALLOWANCE) -> np.ndarray:
    """Boolean mask ``(T + 1,)`` of [0, end) less [c, c + ``allowance``) for c = 0 and every time in ``changes`` [s]."""
    mask = window_mask(time, 0.0, end)
    for c in (0.0, *changes):
        mask &= ~window_mask(time, c, c + allowance)
    return mask


def worst_window_rms(e: np.ndarray, mask: np.ndarray, samples: int) -> float:
    """The largest RMS of e over ``samples`` consecutive entries all inside ``mask``, over every trailing index.

    ``e`` is ``(T + 1, ...)`` (e.g. ``(T + 1, N, 2)``: every robot and wheel is its own output, as in
    the settling-time convention), ``mask`` ``(T + 1,)``.  A window counts only when all its entries
    are in ``mask`` and finite, so none straddles a masked-out stretch.  NaN when no window counts (a
    masked stretch shorter than ``samples``, an episode that failed early): the caller decides.
    """
    x = e.astype(float).reshape(e.shape[0], -1)
    ok = mask & np.isfinite(x).all(axis=1)
    if samples < 1 or x.shape[0] < samples:
        return float("nan")
    sq = np.where(ok[:, None], x * x, 0.0)
    total = np.concatenate([np.zeros((1, sq.shape[1])), np.cumsum(sq, axis=0)])
    count = np.concatenate([[0], np.cumsum(ok)])
    full = (count[samples:] - count[:-samples]) == samples  # window k covers entries k … k + samples − 1
    if not full.any():
        return float("nan")
    sums = (total[samples:] - total[:-samples])[full]
    return float(np.sqrt(max(float(sums.max()), 0.0) / samples))


def window_settling_time(e: np.ndarray, time: np.ndarray, t0: float, t1: float, band: float, samples: int) -> float:
    """Seconds after t0 from which every ``samples``-entry window inside [t0, t1) has its RMS within ``band`` [s].

    The windowed form of [`recovery_time`][], over the worst trailing index (robot, wheel): 0 when every
    window is inside the band, inf when the last one is not, NaN when [t0, t1) holds no full window.  The
    measurement behind [`SETTLING_ALLOWANCE`][] (``experiments/settling_times.py``).
    """
    inside = window_mask(time, t0, t1)
    x = e[inside].astype(float).reshape(int(inside.sum()), -1)
    if x.shape[0] < samples:
        return float("nan")
    total = np.concatenate([np.zeros((1, x.shape[1])), np.cumsum(x * x, axis=0)])
    rms = np.sqrt(np.maximum((total[samples:] - total[:-samples]).max(axis=1), 0.0) / samples)
    outside = ~(rms <= band)  # NaN counts as outside
    if not outside.any():
        return 0.0
    if outside[-1]:
        return math.inf
    return float(time[inside][int(np.flatnonzero(outside)[-1]) + 1] - t0)


def string_stability(e_norms: np.ndarray) -> np.ndarray:
    """Ratios ‖e_i‖ / ‖e_{i−1}‖ along the chain, for per-robot error norms ``(..., N)`` → ``(..., N − 1)``.

    Values below 1 mean errors shrink down the chain (string stable in this finite sense).
    """
    with np.errstate(divide="ignore", invalid="ignore"):
        return e_norms[..., 1:] / e_norms[..., :-1]
