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
``task_log`` what the scenario's task logs of its truth
([`evaluation.tasks.TaskScoring.log`][evaluation.tasks.base.TaskScoring.log]), None if
             nothing: for the formation task (also named ``formation``) ``(T + 1, B, N, 4)``, the true separation
             error l − l_d [m], bearing error ψ − ψ_d wrapped [rad] and slot error q_i − s_i (x, y) [m] (zeros
             for the leader)

``failed`` (B,) marks episodes that diverged (or whose policy raised, returned anything but finite
actions ``(B, n, 2)`` or an ``estimate`` other than None or ``(B, n, 2)``), with ``reason`` (B,) and
``valid_steps`` (B,): entries past an episode's end or failure are NaN.

[`check_runnable`][] is what the evaluation runs before anything is simulated
([`policies.checks.check_policies`][] names the policies): a policy made for another task (the
formation task) on a wheel-speed scenario is refused, and every plug-in is built and asked for one action
on a real observation batch, so that one that cannot act is a one-line error naming it.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterable, Sequence
from typing import Any

import numpy as np

from controllers.base import ControlContext, Controller, observation_for
from envs.core import LeaderFollowerCore
from envs.fields import CONFIG, OBS, TRUTH
from envs.scenarios import Scenario
from evaluation.tasks import get_scoring

_PAIRS = ("omega", "target", "ref", "curve", "tau", "estimate", "lumped", "identifier")
#: float32 values logged per robot and control step: the (R, L) pairs above and the pose (x, y, θ) (a task
#: logs [`evaluation.tasks.TaskScoring.log_fields`][evaluation.tasks.base.TaskScoring.log_fields] more).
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
    task_log: np.ndarray | None = None

    @property
    def formation(self) -> np.ndarray | None:
        """[`task_log`][] by the formation task's name (``(T + 1, B, N, 4)``, module docstring)."""
        return self.task_log


class _Log:
    """The arrays a rollout fills (see the module docstring), and where each value comes from."""

    def __init__(self, core: LeaderFollowerCore) -> None:
        self.core = core
        T, B, N = int(core.num_steps.max()), core.num_envs, core.num_robots
        self.arrays = {k: np.full((T + 1, B, N, 2), np.nan, np.float32) for k in _PAIRS}
        self.pose = np.full((T + 1, B, N, 3), np.nan, np.float32)
        self.scoring = get_scoring(core.task)
        self.task_log = self.scoring.new_log(T, B, N)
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
        if self.task_log is not None:
            self.scoring.log(self.task_log, k, live, self.core.task_truth)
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
        """The finished log as a [`Trajectory`][]."""
        log, T = self.arrays, self.pose.shape[0] - 1
        return Trajectory(scenarios, seeds, list(self.core.agents), np.arange(T + 1) * self.core.control_dt,
                          log["omega"], log["target"], log["ref"], log["curve"], log["tau"], log["estimate"],
                          log["lumped"], self.pose, log["identifier"], self.failed, self.reason, self.valid,
                          self.task_log)


def as_action(raw: Any, shape: tuple[int, ...]) -> np.ndarray:
    """What ``act`` returned as float64 actions shaped ``shape`` = (B, n, 2); ``ValueError`` saying why not.

    The shape is checked before anything is converted (a policy returning a huge array is not copied).
    """
    if raw is None:
        raise ValueError(f"act() returned None, expected actions shaped (B episodes, n robots, 2) = {shape}")
    got = raw.shape if isinstance(raw, np.ndarray) else np.shape(raw)
    if tuple(got) != shape:
        raise ValueError(f"act() returned shape {tuple(got)}, expected (B episodes, n robots, 2) = {shape}")
    try:
        return np.asarray(raw, dtype=float)
    except (TypeError, ValueError) as err:
        raise ValueError(f"act() returned {type(raw).__name__} values that are not numbers ({err})") from None


def check_estimate(estimate: Any, shape: tuple[int, ...]) -> Any:
    """A policy's ``estimate``, None or shaped ``shape`` = (B, n, 2); ``ValueError`` if it is anything else."""
    if estimate is not None and (not isinstance(estimate, np.ndarray) or estimate.shape != shape):
        got = estimate.shape if isinstance(estimate, np.ndarray) else type(estimate).__name__
        raise ValueError(f"its estimate is {got}, expected None or an array (B episodes, n robots, 2) = {shape}")
    return estimate


def _act(policy: Controller, core: LeaderFollowerCore, log: _Log, k: int,
         live: np.ndarray) -> tuple[np.ndarray, Any] | None:
    """The policy's actions and estimate for step k, with its failures recorded; None if it failed (the run ends).

    A policy that raises, returns anything but actions ``(B, n, 2)`` or a malformed ``estimate`` fails
    every live episode (its reason says which); non-finite actions fail the episodes they belong to.
    """
    t = k * core.control_dt
    shape = (core.num_envs, core.num_robots, 2)
    try:
        with np.errstate(all="ignore"):  # a policy blowing up is caught below as a failure, not a warning
            obs = observation_for(policy, core.observation)
            raw = policy.act(obs, core.truth if policy.uses_ground_truth else None)
            estimate = getattr(policy, "estimate", None)
    except Exception as err:  # noqa: BLE001 - a policy's crash is scored as its failure
        log.fail(live, f"policy raised at t = {t:.2f} s: {type(err).__name__}: {err}")
        return None
    try:
        action = as_action(raw, shape)
        check_estimate(estimate, shape)
    except ValueError as err:
        log.fail(live, f"policy broke the Controller Protocol at t = {t:.2f} s: {err}")
        return None
    bad = ~np.isfinite(action).all(axis=(1, 2))
    if bad.any():
        log.fail(bad & live, f"policy returned a non-finite action at t = {t:.2f} s")
        action = np.where(bad[:, None, None], 0.0, action)
    ident = getattr(policy, "identifier_state", None)
    if ident is not None and np.shape(ident) == shape:  # not of the Protocol: a malformed one is not logged
        with np.errstate(all="ignore"):
            log.arrays["identifier"][k, live] = np.asarray(ident)[live]
    return action, estimate


def rollout(policy: Controller, scenarios: Sequence[Scenario], seeds: Sequence[int] | None = None,
            progress: Callable[[int, int], None] | None = None) -> Trajectory:
    """Run ``policy`` on ``scenarios`` (one episode each, seeded by ``seeds``, default the scenarios' own).

    A policy that returns non-finite or malformed actions or raises (in ``reset`` or ``act``) marks
    its episodes failed; the run itself never raises for that (a diverging policy is a result, not an
    error).
    """
    scenarios = list(scenarios)
    seeds = [s.seed for s in scenarios] if seeds is None else [int(s) for s in seeds]
    core = LeaderFollowerCore(scenarios, len(scenarios))
    core.reset(seeds=seeds)
    log = _Log(core)
    T = int(core.num_steps.max())
    log.state(0, np.ones(core.num_envs, dtype=bool))
    try:
        policy.reset()
    except Exception as err:  # noqa: BLE001 - a policy's crash is scored as its failure
        log.fail(np.ones(core.num_envs, dtype=bool), f"policy raised in reset(): {type(err).__name__}: {err}")
        T = 0
    for k in range(T):
        live = (~log.failed) & (k < core.num_steps)
        if not live.any():
            break
        acted = _act(policy, core, log, k, live)
        if acted is None:
            break
        action, estimate = acted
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


def check_runnable(policies: Iterable[tuple[str, str, Callable[[ControlContext], Controller] | None]],
                   scenarios: Sequence[Scenario]) -> None:
    """Refuse, before anything is simulated, a policy that cannot run on ``scenarios``: ``ValueError`` naming it.

    ``policies``: (name, the task it was made for, a builder ``build(context)`` for a plug-in or None),
    checked in their order (an iterable: the caller may resolve each name as it comes).
    A policy made for a task other than the wheel-speed one (``formation:NAME``, a model trained for the
    formation task) has nothing of its task in a scenario of another task (no formation to keep in a
    wheel-speed scenario) and would fail every episode: refused.  (A wheel controller on a formation
    scenario is the wheel-replay baseline of the README, and runs.)  Every plug-in (one with a builder) is
    built for each distinct context of ``scenarios`` (control period, torque limit, chain length, task,
    the task's offset), reset, and asked for one action on a real observation batch of two episodes: it
    must return finite actions ``(2, n, 2)`` and an ``estimate`` of None or that shape, each call within
    ``--plugin-timeout``.
    """
    contexts: dict[tuple[Any, ...], Scenario] = {}
    for s in scenarios:
        contexts.setdefault((s.control_dt, s.torque_limit, s.followers, s.task,
                             ControlContext.from_scenario(s).formation_offset), s)
    for name, task, build in policies:
        other = next((s for s in scenarios if task != "wheel_speed" and s.task != task), None)
        if other is not None:
            kind = other.task.replace("_", "-")
            raise ValueError(f"policy {name!r} is made for the {task} task; scenario {other.name!r} is a "
                             f"{kind} scenario (task: {other.task}), where it would fail every episode: evaluate "
                             f"it on {task} scenarios (--suite {task}) or use the wheel controller alone")
        if build is None:
            continue
        for scenario in contexts.values():
            _probe(name, build(ControlContext.from_scenario(scenario)), scenario)


def _probe(name: str, policy: Controller, scenario: Scenario) -> None:
    """Reset ``policy`` and ask it for one action on two episodes of ``scenario``; ``ValueError`` naming the fault."""
    core = LeaderFollowerCore([scenario, scenario], 2)
    core.reset(seeds=[0, 1])
    shape = (core.num_envs, core.num_robots, 2)
    where = f"policy {name!r} on scenario {scenario.name!r}"
    try:
        policy.reset()
    except Exception as err:  # noqa: BLE001 - the user's code failing is their one-line error
        raise ValueError(f"{where}: reset() raised {type(err).__name__}: {err}") from None
    try:
        with np.errstate(all="ignore"):
            raw = policy.act(observation_for(policy, core.observation), core.truth if policy.uses_ground_truth
                             else None)
            estimate = getattr(policy, "estimate", None)
    except Exception as err:  # noqa: BLE001 - the user's code failing is their one-line error
        raise ValueError(f"{where}: act() raised {type(err).__name__}: {err}") from None
    try:
        action = as_action(raw, shape)
        check_estimate(estimate, shape)
    except ValueError as err:
        raise ValueError(f"{where}: {err}") from None
    if not np.isfinite(action).all():
        raise ValueError(f"{where}: act() returned non-finite actions on the first observation")
