"""How fast a formation's slots move: the wheel speeds an ideal follower needs to sit exactly on its slot.

An *ideal follower* is a kinematic unicycle whose reference point q_i = p_i + d (cos θ_i, sin θ_i)
([`envs.formation`][]) stays exactly on its slot s_i = p_j + l_d (cos(θ_j + ψ_d), sin(θ_j + ψ_d)) at all
times, the leader exactly on its reference.  Inverting q̇_i = ṡ_i for the unicycle gives

    v_i = cos θ_i ṡx + sin θ_i ṡy,     ω_i = θ̇_i = (−sin θ_i ṡx + cos θ_i ṡy) / d,

integrated from θ_i(0) = θ_j(0), and the wheel speeds (v_i ± L ω_i) / R [rad/s].  No controller can do
better than this follower; when its peak wheel speed exceeds the separation–bearing law's cap
([`controllers.formation.DEFAULTS`][] ``max_wheel_speed``, 20 rad/s) the slot moves faster than a capped
robot can follow (the 4-follower Lissajous episodes of ``formation-stress``, [`evaluation.suites`][]).
Formation changes are not modelled: the slots are the scenario's base formation throughout.
"""

from __future__ import annotations

import math

import numpy as np

from envs.reference import reference_pose
from envs.scenarios import Scenario

#: The first seconds are the followers' start transient (they start off their slots): not counted.
START_SKIP = 5.0


def ideal_follower_wheel_speeds(scenario: Scenario, dt: float = 0.002) -> np.ndarray:
    """Peak |wheel speed| [rad/s] of each ideal follower after [`START_SKIP`][], ``(N,)`` for followers 1 … N.

    ``dt`` [s] is the integration step of the followers' headings (explicit Euler; slot velocities by
    central differences).  ``ValueError`` for a scenario without a formation.
    """
    if scenario.formation is None:
        raise ValueError(f"scenario {scenario.name!r} has no formation (task: formation) to follow")
    R, L = float(scenario.params.R), float(scenario.params.L)
    d = float(scenario.formation.offset)
    table = scenario.formation.formation.table()
    steps = int(round(scenario.duration / dt))
    t = np.arange(steps + 1) * dt
    x, y, theta = reference_pose(t, scenario.reference.curve(R, L))
    pos, heading = [np.stack([x, y], axis=1)], [np.asarray(theta, dtype=float)]
    counted = t >= START_SKIP - 1e-9
    peaks = []
    for leader, separation, bearing in table:
        j = int(leader)
        angle = heading[j] + bearing
        slot = pos[j] + separation * np.stack([np.cos(angle), np.sin(angle)], axis=1)
        vel = np.gradient(slot, dt, axis=0)
        th = np.empty(steps + 1)
        th[0] = heading[j][0]
        for k in range(steps):  # the heading's ODE, one step at a time: each step needs the last
            th[k + 1] = th[k] + dt * (-math.sin(th[k]) * vel[k, 0] + math.cos(th[k]) * vel[k, 1]) / d
        v = np.cos(th) * vel[:, 0] + np.sin(th) * vel[:, 1]
        w = (-np.sin(th) * vel[:, 0] + np.cos(th) * vel[:, 1]) / d
        wheels = np.maximum(np.abs(v + L * w), np.abs(v - L * w)) / R
        peaks.append(float(wheels[counted].max()) if counted.any() else float("nan"))
        heading.append(th)
        pos.append(slot - d * np.stack([np.cos(th), np.sin(th)], axis=1))
    return np.array(peaks)
