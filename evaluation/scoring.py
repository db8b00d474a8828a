"""Per-episode metric records from a :class:`~evaluation.rollout.Trajectory`.

The primary score of the benchmark (stated once here, in the README and in every table):
**mean tracking RMSE [rad/s] over every robot of the chain and both wheels, over the whole
episode, each robot against its own target** (the reference curve for the leader, the true
speeds of the robot ahead for a follower).  Lower is better.  A failed (diverged) episode
has no score (NaN); tables count it in the failure rate and rank by failure rate first.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from evaluation import formation_metrics as fm
from evaluation import metrics as m
from evaluation.rollout import Trajectory

PRIMARY_SCORE = "score"
PRIMARY_SCORE_TEXT = ("mean tracking RMSE [rad/s] over all robots and both wheels, each robot against its target "
                      "(reference for the leader, robot ahead for followers); lower is better")
#: The primary score of a formation-task episode (``task: formation``).
FORMATION_SCORE_TEXT = ("mean slot position error [m] over the followers (RMS of ‖q_i − s_i‖ after the first 5 s, "
                        "less the 5 s after each formation change); lower is better")

#: After an event ends, recovery is measured over this long [s] (or until the next event or the end).
RELEASE_WINDOW = 5.0


def _pair(x: np.ndarray) -> list[float]:
    return [float(v) for v in np.asarray(x).ravel()]


def episode_metrics(traj: Trajectory, b: int) -> dict[str, Any]:
    """Every metric of episode b: ``{"failed", "reason", "score", "reference_rms", "collisions", "agents", "events"}``.

    ``reference_rms`` is the RMS of the leader's reference wheel speeds over the episode [rad/s] (the
    scale of the success rule, :mod:`evaluation.success`); ``collisions`` the entries into contact of
    the whole chain (formation task; 0 otherwise); ``agents`` maps each robot to its metrics and
    ``events`` lists each event's windowed metrics.
    """
    scenario = traj.scenarios[b]
    dt = scenario.control_dt
    time = traj.time
    end = scenario.duration + 0.5 * dt  # entries 0 … num_steps
    whole = m.window_mask(time, 0.0, end)
    after_start = m.window_mask(time, m.PEAK_SKIP, end)
    e_all = (traj.omega[:, b] - traj.target[:, b]).astype(float)  # (T+1, N, 2)
    e_curve = (traj.omega[:, b] - traj.curve[:, b]).astype(float)
    tau = traj.tau[:, b].astype(float)
    est_err = (traj.estimate[:, b] - traj.lumped[:, b]).astype(float)
    failed = bool(traj.failed[b])
    agents: dict[str, Any] = {}
    rmse_all = m.rmse(e_all, whole)  # (N, 2)
    for i, name in enumerate(traj.agents):
        e = e_all[:, i]
        rec: dict[str, Any] = {
            "rmse": _pair(rmse_all[i]),
            "rmse_mean": float(np.mean(rmse_all[i])),
            "iae": _pair(m.iae(e, whole, dt)),
            "ise": _pair(m.ise(e, whole, dt)),
            "itae": _pair(m.itae(e, time, whole, dt)),
            "peak_error": _pair(m.peak_error(e, after_start)),
            "control_energy": float(m.control_energy(tau[:, i], whole, dt)),
            "torque_variation": _pair(m.torque_variation(tau[:, i], whole)),
            "peak_torque": float(np.nanmax(np.abs(tau[:, i]))) if np.isfinite(tau[:, i]).any() else float("nan"),
            "rmse_vs_reference": _pair(m.rmse(e_curve[:, i], whole)),
        }
        if np.isfinite(est_err[1:, i]).any():
            rec["estimate_rmse"] = _pair(m.rmse(est_err[:, i], whole & (time > 0)))
        agents[name] = rec
    norms = np.sqrt(np.nansum(e_all[whole] ** 2, axis=(0, 2)))
    events = []
    for j, ev in enumerate(scenario.events):
        onset = m.window_mask(time, ev.start, min(ev.end, end))
        nxt = min([e.start for e in scenario.events if e.start >= ev.end] + [ev.end + RELEASE_WINDOW, end])
        release = m.window_mask(time, ev.end, nxt)
        per_agent = {}
        for i, name in enumerate(traj.agents):
            e = e_all[:, i]
            per_agent[name] = {
                "rmse": _pair(m.rmse(e, onset)), "iae": _pair(m.iae(e, onset, dt)),
                "itae": _pair(m.itae(e, time, onset, dt)) if onset.any() else [float("nan")] * 2,
                "peak_error": _pair(m.peak_error(e, onset)),
                "recovery_time": _pair(m.recovery_time(e, time, ev.start, min(ev.end, end))),
                "release_recovery_time": _pair(m.recovery_time(e, time, ev.end, nxt)) if release.any()
                else [float("nan")] * 2,
            }
        events.append({"index": j, "start": ev.start, "end": ev.end, "agents": per_agent})
    score = float("nan") if failed else float(np.mean(rmse_all))
    stability = _pair(m.string_stability(norms))
    collisions = 0
    if traj.formation is not None:
        score, stability = _formation(traj, b, agents, events)
        score = float("nan") if failed else score
        collisions = sum(a["collisions"] for a in agents.values()) // 2  # each pair's entries, counted once
    return {
        "failed": failed,
        "reason": traj.reason[b],
        PRIMARY_SCORE: score,
        "string_stability": stability,
        "reference_rms": float(np.sqrt(np.nanmean(traj.curve[:, b, 0][whole].astype(float) ** 2))),
        "collisions": int(collisions),
        "agents": agents,
        "events": events,
    }


def _formation(traj: Trajectory, b: int, agents: dict[str, Any],
               events: list[dict[str, Any]]) -> tuple[float, list[float]]:
    """Add the formation metrics (:mod:`evaluation.formation_metrics`) to ``agents`` and ``events``.

    Returns the episode's score (mean ``formation_rmse`` over the followers [m]) and the
    string-stability ratios of the followers' slot-error norms along the chain.
    """
    assert traj.formation is not None
    scenario = traj.scenarios[b]
    time, end = traj.time, scenario.duration + 0.5 * scenario.control_dt
    err = traj.formation[:, b].astype(float)
    changes = [t for e in scenario.events if e.formation is not None for t in (e.start, e.end)]
    scored = fm.scored_mask(time, end, changes)
    slot = fm.slot_distance(err)
    pairs = fm.pair_distances(traj.pose[:, b])
    n = len(traj.agents)
    first, second = np.triu_indices(n, k=1)
    radius = float(scenario.params.L)
    for i, name in enumerate(traj.agents):
        mine = (first == i) | (second == i)
        rec = agents[name]
        rec["min_distance"] = float(np.nanmin(pairs[:, mine])) if np.isfinite(pairs[:, mine]).any() else float("nan")
        rec["collisions"] = fm.collisions(pairs[:, mine], radius)
        if i == 0:
            continue
        rec["formation_rmse"] = float(m.rmse(slot[:, i], scored))
        rec["separation_rmse"] = float(m.rmse(err[:, i, 0], scored))
        rec["bearing_rmse"] = float(m.rmse(err[:, i, 1], scored))
        rec["peak_slot_error"] = float(m.peak_error(slot[:, i], scored))
        rec["peak_separation_error"] = float(m.peak_error(err[:, i, 0], scored))
        rec["peak_bearing_error"] = float(m.peak_error(err[:, i, 1], scored))
    for ev, event in zip(events, scenario.events, strict=True):
        nxt = min([e.start for e in scenario.events if e.start >= event.end] + [event.end + RELEASE_WINDOW, end])
        start = fm.settling_time(err, time, event.start, min(event.end, end))
        release = fm.settling_time(err, time, event.end, nxt) if event.end < end else np.full(n, np.nan)
        for i, name in enumerate(traj.agents[1:], start=1):
            ev["agents"][name]["formation_settling_time"] = float(start[i])
            ev["agents"][name]["formation_release_settling_time"] = float(release[i])
    per_follower = np.array([agents[a]["formation_rmse"] for a in traj.agents[1:]])
    norms = np.sqrt(np.nansum(slot[scored, 1:] ** 2, axis=0))
    return float(np.mean(per_follower)), _pair(m.string_stability(norms))
