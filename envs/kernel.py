"""The compiled control-step kernel: every robot of every episode, one call (numba).

This module owns no equation: the plant is [`envs.dynamics`][], the reference
[`envs.reference`][]; both are inlined here.  It owns the *schedule* of one control step:
zero-order hold of the torques, RK4 sub-steps with the events active at each sub-step,
pose integration, divergence checks, measurement (noise, delay), the follower's reference
derivative filter, reward and ground truth.

Array layout (B episodes, N robots, E events padded with never-active rows, D max delay)
-----------------------------------------------------------------------------------------
``state``  (B, N, 5)  float64  true ωR, ωL [rad/s], x, y [m], θ [rad]
``base``   (B, N, 5)  float64  true plant M, d, R, L, J outside events
``events`` (B, E, 9 + N)      [`EVENT_FIELDS`][]: start, end [s], M, d, R, L, J (NaN = unchanged),
                              dR, dL [rad/s²]; then the robot mask (N)
``curve``  (B, 12)            packed reference curve (10) then R, L [m] used to form wheel references
``config`` (B, 5)             [`CONFIG_FIELDS`][]: sensor std [rad/s], delay [steps], torque limit [N·m],
                              ω bound [rad/s], spacing [m]
``key``    (B,)     uint64    noise key of the episode
``step``   (B,)     int64     control steps taken
``status`` (B,)     int64     0 running; i + 1 when robot i diverged (the episode is frozen)
``hist``   (B, D + 1, N, 2)   ring buffer of measured wheel speeds
``filt``   (B, N, 4)          follower reference derivative estimate (2), previous reference (2)
``action`` (B, N, 2)          normalized action in (input), clipped to [-1, 1] for the torque
``obs``    (B, N, 8) float32  out, [`OBS_FIELDS`][]
``reward`` (B, N)    float64  out
``truth``  (B, N, 20)         out, [`TRUTH_FIELDS`][]: the true state, ground truth, the reward's
                              target and the reference curve's wheel speeds [rad/s]
``const``  (8,)               control_dt, physics_dt, substeps, deriv filter T_f [s], effort weight,
                              nominal a11, a12 [(rad/s²)/(N·m)], spare
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numba import njit, prange

from envs.dynamics import coriolis, model_coefficients, rk4_wheels
from envs.kernel_cache import keyed_cache_dir
from envs.reference import reference_pose, wheel_reference

OBS_FIELDS = ("omega_R", "omega_L", "ref_R", "ref_L", "ref_dot_R", "ref_dot_L", "last_action_R", "last_action_L")
TRUTH_FIELDS = ("omega_R", "omega_L", "x", "y", "theta", "b_R", "b_L", "lumped_R", "lumped_L", "dist_R", "dist_L",
                "M", "d", "R", "L", "J", "target_R", "target_L", "curve_R", "curve_L")
CONFIG_FIELDS = ("sensor_noise", "measurement_delay", "torque_limit", "omega_max", "spacing")
#: The columns of one ``events`` row, before its robot mask (N columns, 1.0 where the event acts):
#: the window [s], the plant parameters it sets (NaN = unchanged; envs.params.PARAM_NAMES order) and the
#: additive wheel disturbances [rad/s²].  The kernel reads them through the _EV_* indices below, core._pack
#: writes them by these names: a new perturbation is a new name here, its read in _plant_at and its write there.
EVENT_FIELDS = ("start", "end", "M", "d", "R", "L", "J", "dist_R", "dist_L")
EVENT_COLUMNS = len(EVENT_FIELDS)
_EV_START, _EV_END = EVENT_FIELDS.index("start"), EVENT_FIELDS.index("end")
_EV_M, _EV_D, _EV_R, _EV_L, _EV_J = (EVENT_FIELDS.index(n) for n in ("M", "d", "R", "L", "J"))
_EV_DIST_R, _EV_DIST_L = EVENT_FIELDS.index("dist_R"), EVENT_FIELDS.index("dist_L")
_TIME_EPS = 1e-9  # s: event windows compare against sub-step times with this tolerance


#: Observations are clipped to ±OBS_BOUND, far beyond anything physical (wheels are bounded by
#: ``omega_max``), so that the observation space is a finite Box.
OBS_BOUND = 1e6


@njit(inline="always")
def _clip_obs(x: float) -> float:
    return min(OBS_BOUND, max(-OBS_BOUND, x))


@njit(inline="always")
def _splitmix64(z: np.uint64) -> np.uint64:
    z = z + np.uint64(0x9E3779B97F4A7C15)
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return z ^ (z >> np.uint64(31))


@njit(inline="always")
def _gauss_pair(key: np.uint64, counter: np.int64) -> tuple[float, float]:
    """Two standard normals from a counter-based generator (splitmix64 + Box–Muller).

    Counter-based so that a sample depends only on (episode key, step, robot): a batch of
    episodes draws exactly what the same episodes draw one at a time.
    """
    c = np.uint64(counter) * np.uint64(2)
    u1 = (float(_splitmix64(key ^ _splitmix64(c)) >> np.uint64(11)) + 1.0) * (1.0 / 9007199254740992.0)
    u2 = float(_splitmix64(key ^ _splitmix64(c + np.uint64(1))) >> np.uint64(11)) * (1.0 / 9007199254740992.0)
    r = np.sqrt(-2.0 * np.log(u1))
    return r * np.cos(2.0 * np.pi * u2), r * np.sin(2.0 * np.pi * u2)


@njit(inline="always")
def _plant_at(events: np.ndarray, base: np.ndarray, i: int, t: float) -> tuple[float, ...]:
    """True (M, d, R, L, J, dR, dL) of robot i at time t: base values with the active events applied."""
    M, d, R, L, J = base[0], base[1], base[2], base[3], base[4]
    dR = 0.0
    dL = 0.0
    for e in range(events.shape[0]):
        ev = events[e]
        if ev[EVENT_COLUMNS + i] > 0.5 and ev[_EV_START] <= t + _TIME_EPS and t + _TIME_EPS < ev[_EV_END]:
            if not np.isnan(ev[_EV_M]):
                M = ev[_EV_M]
            if not np.isnan(ev[_EV_D]):
                d = ev[_EV_D]
            if not np.isnan(ev[_EV_R]):
                R = ev[_EV_R]
            if not np.isnan(ev[_EV_L]):
                L = ev[_EV_L]
            if not np.isnan(ev[_EV_J]):
                J = ev[_EV_J]
            dR += ev[_EV_DIST_R]
            dL += ev[_EV_DIST_L]
    return M, d, R, L, J, dR, dL


@njit(inline="always")
def _constant_over(events: np.ndarray, i: int, t0: float, t1: float) -> bool:
    """True if no event acting on robot i starts or ends strictly inside (t0, t1)."""
    for e in range(events.shape[0]):
        ev = events[e]
        if ev[EVENT_COLUMNS + i] > 0.5:
            for edge in (ev[_EV_START], ev[_EV_END]):
                if t0 + _TIME_EPS < edge and edge < t1 - _TIME_EPS:
                    return False
    return True


@njit(inline="always")
def _write_truth(truth_bi: np.ndarray, state_bi: np.ndarray, events: np.ndarray, base_bi: np.ndarray,
                 i: int, t: float, lumped_R: float, lumped_L: float) -> None:
    M, d, R, L, J, dR, dL = _plant_at(events, base_bi, i, t)
    m1, m2, c, _, _ = model_coefficients(M, d, R, L, J)
    b1, b2 = coriolis(state_bi[0], state_bi[1], m1, m2, c)
    for f in range(5):
        truth_bi[f] = state_bi[f]
    truth_bi[5] = b1
    truth_bi[6] = b2
    truth_bi[7] = lumped_R
    truth_bi[8] = lumped_L
    truth_bi[9] = dR
    truth_bi[10] = dL
    truth_bi[11] = M
    truth_bi[12] = d
    truth_bi[13] = R
    truth_bi[14] = L
    truth_bi[15] = J


@njit(inline="always")
def _measure(b: int, k: int, state: np.ndarray, config: np.ndarray, key: np.ndarray, hist: np.ndarray,
             first: bool) -> None:
    """Write the measured wheel speeds of step k (true + noise) into the delay ring buffer (all slots at reset)."""
    n_robots = state.shape[1]
    slots = hist.shape[1]
    sigma = config[b, 0]
    for i in range(n_robots):
        zR, zL = 0.0, 0.0
        if sigma > 0.0:
            zR, zL = _gauss_pair(key[b], np.int64(k) * n_robots + i)
        mR = state[b, i, 0] + sigma * zR
        mL = state[b, i, 1] + sigma * zL
        if first:
            for s in range(slots):
                hist[b, s, i, 0] = mR
                hist[b, s, i, 1] = mL
        else:
            hist[b, k % slots, i, 0] = mR
            hist[b, k % slots, i, 1] = mL


@njit(inline="always")
def _observe(b: int, k: int, state: np.ndarray, curve: np.ndarray, config: np.ndarray, key: np.ndarray,
             hist: np.ndarray, filt: np.ndarray, action: np.ndarray, obs: np.ndarray, reward: np.ndarray,
             truth: np.ndarray, const: np.ndarray, first: bool) -> None:
    """Measurement, references, reward and targets of episode b after k steps (or at reset when ``first``)."""
    n_robots = state.shape[1]
    slots = hist.shape[1]
    delay = int(config[b, 1])
    dt = const[0]
    t = k * dt
    _measure(b, k, state, config, key, hist, first)
    seen = (k - delay) % slots
    alpha = dt / (const[3] + dt)
    weight = const[4]
    cR, cL = 0.0, 0.0
    for i in range(n_robots):
        if i == 0:
            rR, rL, rdR, rdL = wheel_reference(t, curve[b], curve[b, 10], curve[b, 11])
            tR, tL = rR, rL
            cR, cL = rR, rL
        else:
            rR, rL = hist[b, seen, i - 1, 0], hist[b, seen, i - 1, 1]
            if first:
                filt[b, i, 0] = 0.0
                filt[b, i, 1] = 0.0
            else:
                filt[b, i, 0] += alpha * ((rR - filt[b, i, 2]) / dt - filt[b, i, 0])
                filt[b, i, 1] += alpha * ((rL - filt[b, i, 3]) / dt - filt[b, i, 1])
            filt[b, i, 2] = rR
            filt[b, i, 3] = rL
            rdR, rdL = filt[b, i, 0], filt[b, i, 1]
            tR, tL = state[b, i - 1, 0], state[b, i - 1, 1]
        aR = min(1.0, max(-1.0, action[b, i, 0]))
        aL = min(1.0, max(-1.0, action[b, i, 1]))
        o = obs[b, i]
        o[0] = _clip_obs(hist[b, seen, i, 0])
        o[1] = _clip_obs(hist[b, seen, i, 1])
        o[2] = _clip_obs(rR)
        o[3] = _clip_obs(rL)
        o[4] = _clip_obs(rdR)
        o[5] = _clip_obs(rdL)
        o[6] = aR
        o[7] = aL
        eR = state[b, i, 0] - tR
        eL = state[b, i, 1] - tL
        reward[b, i] = -(eR * eR + eL * eL) - weight * (aR * aR + aL * aL)
        truth[b, i, 16] = tR
        truth[b, i, 17] = tL
        truth[b, i, 18] = cR
        truth[b, i, 19] = cL


def _reset_impl(mask: np.ndarray, state: np.ndarray, base: np.ndarray, events: np.ndarray, curve: np.ndarray,
                config: np.ndarray, key: np.ndarray, step: np.ndarray, status: np.ndarray, hist: np.ndarray,
                filt: np.ndarray, action: np.ndarray, obs: np.ndarray, reward: np.ndarray, truth: np.ndarray,
                const: np.ndarray) -> None:
    """Put the masked episodes at t = 0: wheels on the reference, robots spaced behind the leader."""
    for b in prange(state.shape[0]):
        if not mask[b]:
            continue
        x0, y0, th0 = reference_pose(0.0, curve[b])
        wR, wL, _, _ = wheel_reference(0.0, curve[b], curve[b, 10], curve[b, 11])
        spacing = config[b, 4]
        for i in range(state.shape[1]):
            state[b, i, 0] = wR
            state[b, i, 1] = wL
            state[b, i, 2] = x0 - i * spacing * np.cos(th0)
            state[b, i, 3] = y0 - i * spacing * np.sin(th0)
            state[b, i, 4] = th0
            action[b, i, 0] = 0.0
            action[b, i, 1] = 0.0
        step[b] = 0
        status[b] = 0
        _observe(b, 0, state, curve, config, key, hist, filt, action, obs, reward, truth, const, True)
        for i in range(state.shape[1]):
            M, d, R, L, J, dR, dL = _plant_at(events[b], base[b, i], i, 0.0)
            m1, m2, c, _, _ = model_coefficients(M, d, R, L, J)
            b1, b2 = coriolis(state[b, i, 0], state[b, i, 1], m1, m2, c)
            _write_truth(truth[b, i], state[b, i], events[b], base[b, i], i, 0.0, b1 + dR, b2 + dL)
            reward[b, i] = 0.0


#: Rows of a chunk's lane array (one column per robot of the chunk's episodes).
_WR, _WL, _GR, _GL, _M1, _M2, _CC, _PR, _PL, _SCALE, _TR, _TL = 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11
_DTH_MID, _DTH_END, _V_MID, _V0, _V_END, _RADIUS = 12, 13, 14, 15, 16, 17
_LANES = 18

#: Episodes integrated in lock-step by one thread: their robots' RK4 chains interleave, which
#: keeps the CPU's pipelines full (one robot alone is latency-bound).
CHUNK = 8


@njit(inline="always")
def _integrate_slow(events_b: np.ndarray, base_bi: np.ndarray, i: int, k: int, n_sub: int, h: float,
                    tauR: float, tauL: float, wR: float, wL: float) -> tuple[float, ...]:
    """RK4 sub-steps of one robot with the plant re-read at every sub-step (an event edge inside the step).

    Returns (ωR, ωL, Δθ at the middle sub-step boundary, Δθ at the end, v at the middle).
    """
    half = n_sub // 2
    dth = 0.0
    dth_mid = 0.0
    v_mid = 0.0
    for j in range(n_sub):
        M, d, R, L, J, dR, dL = _plant_at(events_b, base_bi, i, (k * n_sub + j) * h)
        m1, m2, c, a11, a12 = model_coefficients(M, d, R, L, J)
        wR, wL, pR, pL = rk4_wheels(wR, wL, a11 * tauR + a12 * tauL + dR, a12 * tauR + a11 * tauL + dL, m1, m2, c, h)
        dth += R * (pR - pL) / (2.0 * L)
        if j + 1 == half:
            dth_mid = dth
            v_mid = R * (wR + wL) / 2.0
    return wR, wL, dth_mid, dth, v_mid


@njit(inline="always")
def _load_lanes(b0: int, nl: int, n_robots: int, lane: np.ndarray, slow: np.ndarray, state: np.ndarray,
                base: np.ndarray, events: np.ndarray, config: np.ndarray, step: np.ndarray, action: np.ndarray,
                const: np.ndarray) -> None:
    """Fill the lanes of one chunk: torques, wheel speeds, the plant at the step's start, input terms."""
    dt, h, n_sub = const[0], const[1], int(const[2])
    for q in range(nl):
        b = b0 + q // n_robots
        i = q % n_robots
        limit = config[b, 2]
        lane[_TR, q] = min(1.0, max(-1.0, action[b, i, 0])) * limit
        lane[_TL, q] = min(1.0, max(-1.0, action[b, i, 1])) * limit
        lane[_WR, q] = state[b, i, 0]
        lane[_WL, q] = state[b, i, 1]
        t0 = step[b] * n_sub * h
        M, d, R, L, J, dR, dL = _plant_at(events[b], base[b, i], i, t0)
        lane[_M1, q], lane[_M2, q], lane[_CC, q], a11, a12 = model_coefficients(M, d, R, L, J)
        lane[_GR, q] = a11 * lane[_TR, q] + a12 * lane[_TL, q] + dR
        lane[_GL, q] = a12 * lane[_TR, q] + a11 * lane[_TL, q] + dL
        lane[_SCALE, q] = R / (2.0 * L)
        lane[_RADIUS, q] = R
        lane[_V0, q] = R * (lane[_WR, q] + lane[_WL, q]) / 2.0
        lane[_PR, q] = 0.0
        lane[_PL, q] = 0.0
        slow[q] = not _constant_over(events[b], i, t0, t0 + dt)


@njit(inline="always")
def _integrate_lanes(nl: int, lane: np.ndarray, slow: np.ndarray, b0: int, n_robots: int, state: np.ndarray,
                     base: np.ndarray, events: np.ndarray, step: np.ndarray, const: np.ndarray) -> None:
    """RK4 sub-steps of every lane in lock-step; lanes with an event edge inside the step redone slowly."""
    h, n_sub = const[1], int(const[2])
    half = n_sub // 2
    for j in range(n_sub):
        for q in range(nl):
            nR, nL, qR, qL = rk4_wheels(lane[_WR, q], lane[_WL, q], lane[_GR, q], lane[_GL, q], lane[_M1, q],
                                        lane[_M2, q], lane[_CC, q], h)
            lane[_WR, q] = nR
            lane[_WL, q] = nL
            lane[_PR, q] += qR
            lane[_PL, q] += qL
        if j + 1 == half:
            for q in range(nl):
                lane[_DTH_MID, q] = lane[_SCALE, q] * (lane[_PR, q] - lane[_PL, q])
                lane[_V_MID, q] = lane[_RADIUS, q] * (lane[_WR, q] + lane[_WL, q]) / 2.0
    for q in range(nl):
        if slow[q]:
            b = b0 + q // n_robots
            i = q % n_robots
            lane[_WR, q], lane[_WL, q], lane[_DTH_MID, q], lane[_DTH_END, q], lane[_V_MID, q] = _integrate_slow(
                events[b], base[b, i], i, step[b], n_sub, h, lane[_TR, q], lane[_TL, q], state[b, i, 0],
                state[b, i, 1])
            lane[_RADIUS, q] = _plant_at(events[b], base[b, i], i, (step[b] * n_sub + n_sub - 1) * h)[2]
        else:
            lane[_DTH_END, q] = lane[_SCALE, q] * (lane[_PR, q] - lane[_PL, q])
        lane[_V_END, q] = lane[_RADIUS, q] * (lane[_WR, q] + lane[_WL, q]) / 2.0


@njit(inline="always")
def _commit(b: int, b0: int, n_robots: int, lane: np.ndarray, state: np.ndarray, base: np.ndarray,
            events: np.ndarray, curve: np.ndarray, config: np.ndarray, key: np.ndarray, step: np.ndarray,
            status: np.ndarray, hist: np.ndarray, filt: np.ndarray, action: np.ndarray, obs: np.ndarray,
            reward: np.ndarray, truth: np.ndarray, const: np.ndarray) -> None:
    """Episode b after its lanes were integrated: divergence check, pose, lumped truth, measurement."""
    dt, n_sub = const[0], int(const[2])
    an11, an12 = const[5], const[6]
    bound = config[b, 3]
    for i in range(n_robots):
        q = (b - b0) * n_robots + i
        wR, wL = lane[_WR, q], lane[_WL, q]
        if not (np.isfinite(wR) and np.isfinite(wL) and abs(wR) <= bound and abs(wL) <= bound):
            status[b] = i + 1
    if status[b] != 0:
        return
    for i in range(n_robots):
        q = (b - b0) * n_robots + i
        th0 = state[b, i, 4]
        th_m, th_e = th0 + lane[_DTH_MID, q], th0 + lane[_DTH_END, q]
        v0, vm, ve = lane[_V0, q], lane[_V_MID, q], lane[_V_END, q]
        if n_sub % 2 == 1:  # no sub-step boundary at the middle: trapezoid
            vm, th_m = 0.5 * (v0 + ve), 0.5 * (th0 + th_e)
        # Simpson's rule over the control step for ẋ = v cos θ, ẏ = v sin θ (4th order in dt).
        state[b, i, 2] += dt / 6.0 * (v0 * np.cos(th0) + 4.0 * vm * np.cos(th_m) + ve * np.cos(th_e))
        state[b, i, 3] += dt / 6.0 * (v0 * np.sin(th0) + 4.0 * vm * np.sin(th_m) + ve * np.sin(th_e))
        # Mean lumped uncertainty over the step: what ω̇ − An τ was on average (docs/model.md §6).
        truth[b, i, 7] = (lane[_WR, q] - state[b, i, 0]) / dt - (an11 * lane[_TR, q] + an12 * lane[_TL, q])
        truth[b, i, 8] = (lane[_WL, q] - state[b, i, 1]) / dt - (an12 * lane[_TR, q] + an11 * lane[_TL, q])
        state[b, i, 0] = lane[_WR, q]
        state[b, i, 1] = lane[_WL, q]
        state[b, i, 4] = th_e
    k = step[b]
    step[b] = k + 1
    _observe(b, k + 1, state, curve, config, key, hist, filt, action, obs, reward, truth, const, False)
    t1 = (k + 1) * dt
    for i in range(n_robots):
        _write_truth(truth[b, i], state[b, i], events[b], base[b, i], i, t1, truth[b, i, 7], truth[b, i, 8])


def _step_impl(state: np.ndarray, base: np.ndarray, events: np.ndarray, curve: np.ndarray, config: np.ndarray,
               key: np.ndarray, step: np.ndarray, status: np.ndarray, hist: np.ndarray, filt: np.ndarray,
               action: np.ndarray, obs: np.ndarray, reward: np.ndarray, truth: np.ndarray,
               const: np.ndarray) -> int:
    """Advance every running episode by one control step (zero-order hold of the torques).

    Returns the number of robots whose action is not finite; if it is not 0 nothing was changed.

    Within a control step the plant is read at every RK4 sub-step start (events act on the
    physics grid); when no event edge falls inside the step it is read once.  Episodes go by
    chunks of [`CHUNK`][] (one thread each), their robots' lanes integrated in lock-step.
    """
    bad = 0
    for b in range(action.shape[0]):
        for i in range(action.shape[1]):
            if not (np.isfinite(action[b, i, 0]) and np.isfinite(action[b, i, 1])):
                bad += 1
    if bad:
        return bad
    n_eps, n_robots = state.shape[0], state.shape[1]
    n_chunks = (n_eps + CHUNK - 1) // CHUNK
    for ch in prange(n_chunks):
        b0 = ch * CHUNK
        nl = (min(n_eps, b0 + CHUNK) - b0) * n_robots
        lane = np.empty((_LANES, nl))
        slow = np.zeros(nl, dtype=np.bool_)
        _load_lanes(b0, nl, n_robots, lane, slow, state, base, events, config, step, action, const)
        _integrate_lanes(nl, lane, slow, b0, n_robots, state, base, events, step, const)
        for b in range(b0, min(n_eps, b0 + CHUNK)):
            if status[b] == 0:
                _commit(b, b0, n_robots, lane, state, base, events, curve, config, key, step, status, hist, filt,
                        action, obs, reward, truth, const)
    return 0


# error_model="numpy": a division by zero gives inf/NaN (caught by the divergence check) instead
# of a Python exception, and saves a branch per division.  cache=True: every build is kept on disk (numba's
# cache, in a folder keyed by every source the kernel is built from: envs/kernel_cache.py), so only the first
# process after a change pays the JIT (the multi-threaded build: about 30 s of CPU).  numba's cache index tells builds
# apart by the Python function and its argument types, not by ``parallel``: a second njit of
# ``_step_impl`` with parallel=True would load the serial build from disk (one thread, 2.5x slower, the
# mistake behind "the parallel kernels are not cached" up to issue 21).  So the multi-threaded build is
# its own function, ``_step_threads``, which inlines ``_step_impl`` (prange included) at numba's IR level.
_OPTIONS = {"nogil": True, "error_model": "numpy", "cache": True}
# The disk cache is keyed by every source the kernel inlines, not by this file alone (envs/kernel_cache.py).
with keyed_cache_dir(__file__):
    reset_serial = njit(_reset_impl, parallel=False, **_OPTIONS)
    step_serial = njit(_step_impl, parallel=False, **_OPTIONS)
_step_inlined = njit(_step_impl, inline="always")


def _step_threads(state: np.ndarray, base: np.ndarray, events: np.ndarray, curve: np.ndarray, config: np.ndarray,
                  key: np.ndarray, step: np.ndarray, status: np.ndarray, hist: np.ndarray, filt: np.ndarray,
                  action: np.ndarray, obs: np.ndarray, reward: np.ndarray, truth: np.ndarray,
                  const: np.ndarray) -> int:
    """`_step_impl` under its own name, for the multi-threaded build's own entry in numba's disk cache."""
    return _step_inlined(state, base, events, curve, config, key, step, status, hist, filt, action, obs,  # type: ignore[no-any-return]
                         reward, truth, const)


with keyed_cache_dir(__file__):
    step_parallel = njit(_step_threads, parallel=True, **_OPTIONS)


def _types(args: tuple[np.ndarray, ...]) -> tuple[Any, ...]:
    """The numba argument types of ``args``: the signature a call with them compiles or finds."""
    import numba

    return tuple(numba.typeof(a) for a in args)


def entry_point(dispatcher: Any, args: tuple[np.ndarray, ...]) -> Any:
    """``dispatcher``'s compiled function for the types of ``args``, called past numba's type dispatch.

    Saves about 0.3 µs of a single env's 2.3 µs kernel call (the dispatch of 15 arrays is about 1 µs); compiles
    or loads from disk if needed.  Every later call must pass arrays of exactly these types (dtype, dimensions,
    C layout): the core binds it to its own arrays and binds again when it reallocates them.  Anything that is
    not a numba dispatcher is returned as it is.
    """
    if not (hasattr(dispatcher, "compile") and hasattr(dispatcher, "overloads")):
        return dispatcher
    return dispatcher.compile(_types(args))


def on_disk(dispatcher: Any, args: tuple[np.ndarray, ...]) -> bool:
    """Whether ``dispatcher``'s build for ``args`` is in this process or loads from numba's disk cache.

    Loads it (a few ms) when it is on disk, so that the next call compiles nothing; False when a call
    would compile (no cache entry, or one for another source), or for anything that is not a cached
    numba dispatcher.  Reads numba's cache through ``Dispatcher.compile``'s own first step.
    """
    if getattr(dispatcher, "signatures", None):
        return True
    cache = getattr(dispatcher, "_cache", None)
    if cache is None or not hasattr(cache, "load_overload"):
        return False
    try:
        sig = _types(args)
        if cache.load_overload(sig, dispatcher.targetctx) is None:
            return False
        dispatcher.compile(sig)  # found: this loads it again (numba's own path), with no JIT
    except Exception:  # noqa: BLE001 - numba's cache internals: any surprise means "would compile"
        return False
    return bool(dispatcher.signatures)
