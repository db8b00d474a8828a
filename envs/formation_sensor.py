"""The formation task's sensing, ground truth and reward: every follower of every episode, one call (numba).

The core calls [`observe`][] after the wheel kernel ([`envs.kernel`][]) for the episodes that
advanced, and at reset.  It owns no physics: the poses are the kernel's; it measures what a follower's
sensors would give about its formation leader and scores the slot error (geometry in
[`envs.formation`][]).

Arrays (B episodes, N robots, K schedule rows, D + 1 delay slots as the kernel's)
-------------------------------------------------------------------------------
``sched``  (B, K, 2 + 4N)  start, end [s], then per robot: in this row (0/1), leader index, l_d [m],
                           ψ_d [rad].  Row 0 is the base formation on [0, ∞); each formation event
                           adds a row, a later row overriding an earlier one where both are active.
``fconst`` (B, 3)          offset d [m], separation noise std [m], bearing noise std [rad]
``poses``  (B, D + 1, N, 3) ring buffer of the true poses (x, y, θ), so that measurements are seen
                           ``measurement_delay`` steps late like the wheel speeds
``fobs``   (B, N, 9) float32  out, [`FORMATION_OBS_FIELDS`][] (zeros for the leader)
``ftruth`` (B, N, 8)       out, [`FORMATION_TRUTH_FIELDS`][] (leader −1 and zeros for the leader)
``reward`` (B, N)          the followers' rows are overwritten with the formation reward

Measurements of follower i with formation leader j (seen D steps late, Gaussian noise of the
scenario's stds, drawn from a counter-based stream of the episode key so a batch draws what its
episodes draw alone): separation l, bearing ψ and relative heading β of the l–ψ geometry; the leader's
speed v̂ = R(ω̂R + ω̂L)/2 and turn rate ω̂ = R(ω̂R − ω̂L)/(2L) from the leader's *measured* wheel speeds
with the nominal R and L (what the wheel-speed task already sends along the chain).

Reward of a follower: −‖q_i − s_i‖²/s² − c‖a‖², the true slot error over the scale s =
[`REWARD_SCALE`][] (0.1 m: 1 at a 10 cm error), c the effort weight, a the clipped action.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from envs.formation import separation_bearing, slot_error, wrap
from envs.kernel import _gauss_pair
from envs.kernel_cache import keyed_cache_dir

FORMATION_OBS_FIELDS = ("separation", "bearing", "separation_error", "bearing_error", "relative_heading",
                        "leader_speed", "leader_turn_rate", "separation_ref", "bearing_ref")
FORMATION_TRUTH_FIELDS = ("separation", "bearing", "relative_heading", "separation_ref", "bearing_ref",
                          "slot_error_x", "slot_error_y", "leader")
SCHEDULE_COLUMNS = 2
REWARD_SCALE = 0.1

#: Salts of the formation noise streams (separate from the wheel-speed stream of the same key).
_SALT_A = np.uint64(0xA5A5A5A5DEADBEEF)
_SALT_B = np.uint64(0x5A5A5A5ABADC0FFE)


@njit(inline="always")
def _slot_at(sched_b: np.ndarray, i: int, t: float) -> tuple[float, float, float]:
    """(leader, l_d, ψ_d) of robot i at time t: the last active schedule row that names it."""
    c = SCHEDULE_COLUMNS + 4 * i
    leader, l_d, psi_d = sched_b[0, c + 1], sched_b[0, c + 2], sched_b[0, c + 3]
    for r in range(1, sched_b.shape[0]):
        row = sched_b[r]
        if row[c] > 0.5 and row[0] <= t + 1e-9 and t + 1e-9 < row[1]:
            leader, l_d, psi_d = row[c + 1], row[c + 2], row[c + 3]
    return leader, l_d, psi_d


def _observe_impl(rows: np.ndarray, first: bool, step: np.ndarray, state: np.ndarray, hist: np.ndarray,
                  config: np.ndarray, key: np.ndarray, sched: np.ndarray, fconst: np.ndarray, poses: np.ndarray,
                  fobs: np.ndarray, ftruth: np.ndarray, reward: np.ndarray, action: np.ndarray,
                  const: np.ndarray, nominal_R: float, nominal_L: float) -> None:
    """Measure, score and reward the episodes ``rows`` after their step (or at reset when ``first``)."""
    dt, weight = const[0], const[4]
    n = state.shape[1]
    slots, wslots = poses.shape[1], hist.shape[1]
    for b in rows:
        k = step[b]
        t = k * dt
        delay = int(config[b, 1])
        for i in range(n):
            for f in range(3):
                if first:
                    for s in range(slots):
                        poses[b, s, i, f] = state[b, i, 2 + f]
                else:
                    poses[b, k % slots, i, f] = state[b, i, 2 + f]
        seen, wseen = (k - delay) % slots, (k - delay) % wslots
        d, sig_l, sig_psi = fconst[b, 0], fconst[b, 1], fconst[b, 2]
        for f in range(fobs.shape[2]):
            fobs[b, 0, f] = 0.0
        for f in range(ftruth.shape[2]):
            ftruth[b, 0, f] = 0.0
        ftruth[b, 0, 7] = -1.0
        for i in range(1, n):
            leader, l_d, psi_d = _slot_at(sched[b], i, t)
            j = int(leader)
            xl, yl, thl = state[b, j, 2], state[b, j, 3], state[b, j, 4]
            xf, yf, thf = state[b, i, 2], state[b, i, 3], state[b, i, 4]
            sep, brg, rel = separation_bearing(xl, yl, thl, xf, yf, thf, d)
            ex, ey = slot_error(xl, yl, thl, xf, yf, thf, d, l_d, psi_d)
            tr = ftruth[b, i]
            tr[0], tr[1], tr[2], tr[3], tr[4], tr[5], tr[6], tr[7] = sep, brg, rel, l_d, psi_d, ex, ey, j
            ms, mb, mr = separation_bearing(poses[b, seen, j, 0], poses[b, seen, j, 1], poses[b, seen, j, 2],
                                            poses[b, seen, i, 0], poses[b, seen, i, 1], poses[b, seen, i, 2], d)
            if sig_l > 0.0 or sig_psi > 0.0:
                z1, z2 = _gauss_pair(key[b] ^ _SALT_A, np.int64(k) * n + i)
                z3, _ = _gauss_pair(key[b] ^ _SALT_B, np.int64(k) * n + i)
                ms += sig_l * z1
                mb = wrap(mb + sig_psi * z2)
                mr = wrap(mr + sig_psi * z3)
            wR, wL = hist[b, wseen, j, 0], hist[b, wseen, j, 1]
            o = fobs[b, i]
            o[0], o[1], o[2], o[3], o[4] = ms, mb, ms - l_d, wrap(mb - psi_d), mr
            o[5] = nominal_R * (wR + wL) / 2.0
            o[6] = nominal_R * (wR - wL) / (2.0 * nominal_L)
            o[7], o[8] = l_d, psi_d
            if not first:
                aR = min(1.0, max(-1.0, action[b, i, 0]))
                aL = min(1.0, max(-1.0, action[b, i, 1]))
                reward[b, i] = -(ex * ex + ey * ey) / (REWARD_SCALE * REWARD_SCALE) - weight * (aR * aR + aL * aL)


# cached in a folder keyed by this file and envs/formation.py, which it inlines (envs/kernel_cache.py)
with keyed_cache_dir(__file__):
    observe = njit(_observe_impl, nogil=True, error_model="numpy", cache=True)
