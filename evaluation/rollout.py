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

``failed`` (B,) marks episodes that diverged (or whose policy raised), with ``reason`` (B,)
and ``valid_steps`` (B,): entries past an episode's end or failure are NaN.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence

import numpy as np

from controllers.base import Controller
from envs.core import LeaderFollowerCore
from envs.fields import CONFIG, OBS, TRUTH
from envs.scenarios import Scenario

_PAIRS = ("omega", "target", "ref", "curve", "tau", "estimate", "lumped", "identifier")
#: float32 values logged per robot and control step: the (R, L) pairs above and the pose (x, y, θ).
LOGGED_FLOATS_PER_ROBOT = 2 * len(_PAIRS) + 3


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


def rollout(policy: Controller, scenarios: Sequence[Scenario], seeds: Sequence[int] | None = None,
            progress: Callable[[int, int], None] | None = None) -> Trajectory:
    """Run ``policy`` on ``scenarios`` (one episode each, seeded by ``seeds``, default the scenarios' own).

    A policy that returns non-finite actions or raises marks its episodes failed; the run
    itself never raises for that (a diverging policy is a result, not an error).
    """
    scenarios = list(scenarios)
    B = len(scenarios)
    seeds = [s.seed for s in scenarios] if seeds is None else [int(s) for s in seeds]
    core = LeaderFollowerCore(scenarios, B)
    core.reset(seeds=seeds)
    policy.reset()
    T = int(core.num_steps.max())
    N = core.num_robots
    shape = (T + 1, B, N, 2)
    log = {k: np.full(shape, np.nan, np.float32) for k in _PAIRS}
    pose = np.full((T + 1, B, N, 3), np.nan, np.float32)
    failed = np.zeros(B, dtype=bool)
    reason = [""] * B
    valid = np.zeros(B, dtype=np.int64)
    dt = core.control_dt

    def record(k: int, live: np.ndarray) -> None:
        truth = core.truth[live]
        log["omega"][k, live] = truth[..., TRUTH.omega]
        log["target"][k, live] = truth[..., TRUTH.target]
        log["curve"][k, live] = truth[:, :1, TRUTH.curve]  # the chain's reference, as the leader tracks it
        log["ref"][k, live] = core.obs[live][..., OBS.ref]
        pose[k, live] = truth[..., TRUTH.pose]
        if k > 0:
            log["lumped"][k, live] = truth[..., TRUTH.lumped]

    record(0, np.ones(B, dtype=bool))
    for k in range(T):
        live = (~failed) & (k < core.num_steps)
        if not live.any():
            break
        try:
            with np.errstate(all="ignore"):  # a policy blowing up is caught below as a failure, not a warning
                action = np.asarray(policy.act(core.obs, core.truth if policy.uses_ground_truth else None),
                                    dtype=float)
        except Exception as err:  # noqa: BLE001 - a policy's crash is scored as its failure
            failed[live] = True
            for b in np.flatnonzero(live):
                reason[b] = f"policy raised at t = {k * dt:.2f} s: {type(err).__name__}: {err}"
            break
        bad = ~np.isfinite(action).all(axis=(1, 2))
        if bad.any():
            for b in np.flatnonzero(bad & live):
                reason[b] = f"policy returned a non-finite action at t = {k * dt:.2f} s"
            failed |= bad & live
            action = np.where(bad[:, None, None], 0.0, action)
        estimate = getattr(policy, "estimate", None)
        ident = getattr(policy, "identifier_state", None)
        if ident is not None:
            with np.errstate(all="ignore"):
                log["identifier"][k, live] = np.asarray(ident)[live]
        core.step(action)
        step_live = live & ~failed
        limit = core.config[:, CONFIG.torque_limit, None, None]
        log["tau"][k + 1, step_live] = (np.clip(action, -1, 1) * limit)[step_live]  # the kernel's rule
        if estimate is not None:
            with np.errstate(all="ignore"):
                log["estimate"][k + 1, step_live] = np.asarray(estimate)[step_live]
        diverged = step_live & (core.status != 0)
        for b in np.flatnonzero(diverged):
            reason[b] = core.divergence_reason(int(b))
        failed |= diverged
        ok = step_live & ~diverged
        record(k + 1, ok)
        valid[ok] = k + 1
        if progress is not None:
            progress(k + 1, T)
    return Trajectory(scenarios, seeds, list(core.agents), np.arange(T + 1) * dt, log["omega"], log["target"],
                      log["ref"], log["curve"], log["tau"], log["estimate"], log["lumped"], pose, log["identifier"],
                      failed, reason, valid)
