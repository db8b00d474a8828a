"""Run one policy on a batch of scenarios through the batched core and log what scoring needs.

All episodes of a batch run in lock-step (one kernel call per control step); a batch may mix
scenarios of different durations, each logged up to its own end.  Logged arrays are float32
``(T + 1, B, N, 2)`` with T the longest episode's steps (entry 0 is the reset), except
``time`` (T + 1,) [s]:

``omega``    true wheel speeds [rad/s]
``target``   what each robot must track [rad/s]: the reference curve (leader) or the robot
             ahead's true speeds (follower) — the reward's target
``ref``      the reference the policy observed (a follower's is the leader's measurement)
``curve``    the reference curve's wheel speeds (the chain's original reference) [rad/s]
``tau``      torque applied during the step that ends at this entry [N·m] (entry 0 is 0)
``estimate`` the policy's lumped-uncertainty estimate for that step [rad/s²] (NaN if none)
``lumped``   the true mean lumped uncertainty over that step [rad/s²]
``pose``     (x, y, θ) ``(T + 1, B, N, 3)``
``identifier`` the policy's identifier state at each entry (the RHONN's x̂ ≈ ω) [rad/s], NaN if none
``formation`` (formation task only, else None) ``(T + 1, B, N, 4)``: the true separation error l − l_d [m],
             bearing error ψ − ψ_d wrapped [rad] and slot error q_i − s_i (x, y) [m] (zeros for the leader)

``failed`` (B,) marks episodes that diverged (or whose policy raised), with ``reason`` (B,)
and ``valid_steps`` (B,): entries past an episode's end or failure are NaN.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from controllers.base import Controller, observation_for
from envs.core import LeaderFollowerCore
from envs.fields import CONFIG, FORMATION_TRUTH, OBS, TRUTH
from envs.formation import wrap
from envs.scenarios import Scenario

_PAIRS = ("omega", "target", "ref", "curve", "tau", "estimate", "lumped", "identifier")
#: float32 values logged per robot and control step: the (R, L) pairs above and the pose (x, y, θ).
LOGGED_FLOATS_PER_ROBOT = 2 * len(_PAIRS) + 3
#: More float32 values per robot and step for the formation task (``formation``).
FORMATION_FLOATS_PER_ROBOT = 4


@dataclasses.dataclass
class Trajectory:
    """Logged batch of episodes (see the module docstring for the fields and units)."""

    scenarios: list[Scenario]
    seeds: list[int]
    agents: list[str]
    time: np.ndarray
    omega: np.ndarray
    target: np.ndarray
    ref: np.ndarray
    curve: np.ndarray
    tau: np.ndarray
    estimate: np.ndarray
    lumped: np.ndarray
    pose: np.ndarray
    identifier: np.ndarray
    failed: np.ndarray
    reason: list[str]
    valid_steps: np.ndarray
    formation: np.ndarray | None = None


class _Log:
    """The arrays a rollout fills (see the module docstring), and where each value comes from."""

    def __init__(self, core: LeaderFollowerCore) -> None:
        self.core = core
        T, B, N = int(core.num_steps.max()), core.num_envs, core.num_robots
        self.arrays = {k: np.full((T + 1, B, N, 2), np.nan, np.float32) for k in _PAIRS}
        self.pose = np.full((T + 1, B, N, 3), np.nan, np.float32)
        self.formation = np.full((T + 1, B, N, 4), np.nan, np.float32) if core.formation else None
        self.failed = np.zeros(B, dtype=bool)
        self.reason = [""] * B
        self.valid = np.zeros(B, dtype=np.int64)

    def state(self, k: int, live: np.ndarray) -> None:
        """Entry k of the episodes ``live``: the state after k steps, as the kernel reports it."""
        truth = self.core.truth[live]
        log = self.arrays
        log["omega"][k, live] = truth[..., TRUTH.omega]
        log["target"][k, live] = truth[..., TRUTH.target]
        log["curve"][k, live] = truth[:, :1, TRUTH.curve]  # the chain's reference, as the leader tracks it
        log["ref"][k, live] = self.core.obs[live][..., OBS.ref]
        self.pose[k, live] = truth[..., TRUTH.pose]
        if self.formation is not None:
            f, F = self.core.formation_truth[live], FORMATION_TRUTH
            self.formation[k, live, ..., 0] = f[..., F.separation] - f[..., F.separation_ref]
            self.formation[k, live, ..., 1] = wrap(f[..., F.bearing] - f[..., F.bearing_ref])
            self.formation[k, live, ..., 2:4] = f[..., F.slot_error]
        if k > 0:
            log["lumped"][k, live] = truth[..., TRUTH.lumped]

    def step(self, k: int, action: np.ndarray, estimate: Any, live: np.ndarray) -> None:
        """What the policy did in step k (ending at entry k + 1): torque and estimate."""
        limit = self.core.config[:, CONFIG.torque_limit, None, None]
        self.arrays["tau"][k + 1, live] = (np.clip(action, -1, 1) * limit)[live]  # the kernel's rule
        if estimate is not None:
            with np.errstate(all="ignore"):
                self.arrays["estimate"][k + 1, live] = np.asarray(estimate)[live]

    def fail(self, which: np.ndarray, why: str) -> None:
        """Mark the episodes ``which`` failed with ``why`` (those already failed keep their first reason)."""
        for b in np.flatnonzero(which & ~self.failed):
            self.reason[b] = why if why else self.core.divergence_reason(int(b))
        self.failed |= which

    def trajectory(self, scenarios: list[Scenario], seeds: list[int]) -> Trajectory:
        """The finished log as a :class:`Trajectory`."""
        log, T = self.arrays, self.pose.shape[0] - 1
        return Trajectory(scenarios, seeds, list(self.core.agents), np.arange(T + 1) * self.core.control_dt,
                          log["omega"], log["target"], log["ref"], log["curve"], log["tau"], log["estimate"],
                          log["lumped"], self.pose, log["identifier"], self.failed, self.reason, self.valid,
                          self.formation)


def _act(policy: Controller, core: LeaderFollowerCore, log: _Log, k: int, live: np.ndarray) -> np.ndarray | None:
    """The policy's actions for step k, with its failures recorded; None if it raised (the run ends)."""
    t = k * core.control_dt
    try:
        with np.errstate(all="ignore"):  # a policy blowing up is caught below as a failure, not a warning
            obs = observation_for(policy, core.observation)
            action = np.asarray(policy.act(obs, core.truth if policy.uses_ground_truth else None), dtype=float)
    except Exception as err:  # noqa: BLE001 - a policy's crash is scored as its failure
        log.fail(live, f"policy raised at t = {t:.2f} s: {type(err).__name__}: {err}")
        return None
    bad = ~np.isfinite(action).all(axis=(1, 2))
    if bad.any():
        log.fail(bad & live, f"policy returned a non-finite action at t = {t:.2f} s")
        action = np.where(bad[:, None, None], 0.0, action)
    ident = getattr(policy, "identifier_state", None)
    if ident is not None:
        with np.errstate(all="ignore"):
            log.arrays["identifier"][k, live] = np.asarray(ident)[live]
    return action


def rollout(policy: Controller, scenarios: Sequence[Scenario], seeds: Sequence[int] | None = None,
            progress: Callable[[int, int], None] | None = None) -> Trajectory:
    """Run ``policy`` on ``scenarios`` (one episode each, seeded by ``seeds``, default the scenarios' own).

    A policy that returns non-finite actions or raises marks its episodes failed; the run
    itself never raises for that (a diverging policy is a result, not an error).
    """
    scenarios = list(scenarios)
    seeds = [s.seed for s in scenarios] if seeds is None else [int(s) for s in seeds]
    core = LeaderFollowerCore(scenarios, len(scenarios))
    core.reset(seeds=seeds)
    policy.reset()
    log = _Log(core)
    T = int(core.num_steps.max())
    log.state(0, np.ones(core.num_envs, dtype=bool))
    for k in range(T):
        live = (~log.failed) & (k < core.num_steps)
        if not live.any():
            break
        action = _act(policy, core, log, k, live)
        if action is None:
            break
        estimate = getattr(policy, "estimate", None)
        core.step(action)
        step_live = live & ~log.failed
        log.step(k, action, estimate, step_live)
        log.fail(step_live & (core.status != 0), "")
        ok = step_live & ~log.failed
        log.state(k + 1, ok)
        log.valid[ok] = k + 1
        if progress is not None:
            progress(k + 1, T)
    return log.trajectory(scenarios, seeds)
