"""Formation-keeping metrics: pure functions of a formation episode's logged poses and errors.

Conventions as [`evaluation.metrics`][] (control grid, NaN entries excluded).  ``err`` is the
rollout's ``formation`` log of one episode ``(T + 1, N, 4)``: separation error l − l_d [m], bearing
error ψ − ψ_d [rad], slot error (x, y) [m]; ``pose`` its ``(T + 1, N, 3)`` poses.

* ``formation_rmse`` [m]: RMS of the slot error ‖q_i − s_i‖ over the episode less its first
  [`START_SKIP`][] seconds and the [`CHANGE_SKIP`][] seconds after each formation change (the
  start and the end of a formation event): those transients are scored by the settling times.
* ``separation_rmse`` [m], ``bearing_rmse`` [rad], ``peak_slot_error`` [m], ``peak_separation_error`` [m],
  ``peak_bearing_error`` [rad]: over the same samples.
* settling time [s] after an event: from its start (or end), how long until |l − l_d| <
  [`SEPARATION_BAND`][] and |ψ − ψ_d| < [`BEARING_BAND`][] for good.
* ``min_distance`` [m]: the smallest distance between two robots' axle centres over the whole
  episode; a *collision* is an entry into contact, distance < 2ρ with ρ = ℓ/2 = L the robot radius
  (from the plant's half axle), counted per pair of robots.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from evaluation import metrics as m

START_SKIP = 5.0
CHANGE_SKIP = 5.0
SEPARATION_BAND = 0.02
BEARING_BAND = float(np.radians(2.0))


def scored_mask(time: np.ndarray, end: float, changes: Sequence[float]) -> np.ndarray:
    """Entries scored by ``formation_rmse``: [START_SKIP, end) less [c, c + CHANGE_SKIP) for every change time c."""
    mask = m.window_mask(time, START_SKIP, end)
    for c in changes:
        mask &= ~m.window_mask(time, c, c + CHANGE_SKIP)
    return mask


def slot_distance(err: np.ndarray) -> np.ndarray:
    """‖q_i − s_i‖ ``(T + 1, N)`` [m]."""
    return np.hypot(err[..., 2].astype(float), err[..., 3].astype(float))


def pair_distances(pose: np.ndarray) -> np.ndarray:
    """Distances between every pair of robots' axle centres ``(T + 1, P)`` [m], pairs i < j in order."""
    xy = pose[..., :2].astype(float)
    i, j = np.triu_indices(xy.shape[1], k=1)
    return np.linalg.norm(xy[:, i] - xy[:, j], axis=-1)


def collisions(distances: np.ndarray, radius: float) -> int:
    """Entries into contact (distance < 2 ``radius``) summed over the pairs; contact at the start counts once."""
    contact = np.nan_to_num(distances, nan=np.inf) < 2.0 * radius
    onsets = contact[1:] & ~contact[:-1]
    return int(contact[:1].sum() + onsets.sum())


def settling_time(err: np.ndarray, time: np.ndarray, t0: float, t1: float) -> np.ndarray:
    """Seconds after t0 from which both the separation and the bearing error stay in their bands until t1, ``(N,)``."""
    a = m.recovery_time(err[..., 0] / SEPARATION_BAND, time, t0, t1, 1.0)
    b = m.recovery_time(err[..., 1] / BEARING_BAND, time, t0, t1, 1.0)
    return np.maximum(a, b)
