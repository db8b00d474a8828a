"""The formation task: followers keep separation–bearing slots (geometry in [`envs.formation`][]).

Its scenario section is ``formation`` (schema in [`envs.formation`][]); its observation appends the
9 fields of [`envs.formation_sensor.FORMATION_OBS_FIELDS`][] (the ``tracking`` interface adds the
slot error and slot velocity in the follower's frame, [`follower_frame`][]); its truth is the 8
fields of [`FORMATION_TRUTH_FIELDS`][envs.formation_sensor.FORMATION_TRUTH_FIELDS] (info key ``formation``); at reset
the
followers are placed off their slots; after every step [`envs.formation_sensor.observe`][] measures,
records the slot errors and overwrites the followers' reward with the formation reward.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

import numpy as np

from envs import formation_sensor, kernel
from envs.fields import FORMATION_OBS, FORMATION_TRUTH, TRUTH
from envs.formation import FormationTask, place, task_from_mapping
from envs.tasks.base import Core, ScenarioT, Task
from envs.tasks.registry import register_task

#: σ of the log reward of the formation task [m]: the slot error where it is steepest.
FORMATION_SIGMA = 0.02


class FormationKeeping(Task):
    """The separation–bearing formation task (module docstring)."""

    name = "formation"
    summary = "keep separation–bearing slots behind the robots ahead"
    section = "formation"
    obs_fields = formation_sensor.FORMATION_OBS_FIELDS
    truth_fields = formation_sensor.FORMATION_TRUTH_FIELDS
    info_key = "formation"
    tracking_fields = 4
    min_followers = 1

    def section_from_mapping(self, spec: Any, followers: int, agents: Sequence[str], where: str) -> Any:
        """The scenario's [`FormationTask`][envs.formation.FormationTask] ([`envs.formation.task_from_mapping`][])."""
        return task_from_mapping(spec, followers, agents, where)

    def section_as_dict(self, scenario: ScenarioT) -> dict[str, Any]:
        """``task`` and the ``formation`` section's schema form."""
        assert scenario.formation is not None
        return {"task": self.name, "formation": scenario.formation.as_dict(scenario.agents)}

    def check_scenario(self, scenario: ScenarioT, where: str) -> dict[str, Any]:
        """The section (the default wedge if none) and the formation events resized for the chain."""
        if scenario.followers < 1:
            raise ValueError(f"{where}: task formation needs at least one follower")
        formation = scenario.formation
        if formation is None:
            formation = task_from_mapping(None, scenario.followers, scenario.agents)
        if not isinstance(formation, FormationTask):
            raise ValueError(f"{where}: formation must be a FormationTask, got {formation!r}")
        try:
            resized = formation.resized(scenario.followers)
            events = tuple(dataclasses.replace(e, formation=f.resized(scenario.followers))
                           if (f := getattr(e, "formation", None)) is not None else e for e in scenario.events)
        except ValueError as err:
            raise ValueError(f"{where}: {err}") from None
        return {"formation": resized, "events": events}

    def event_changes(self, scenario: ScenarioT) -> int:
        """The events that change the formation."""
        return sum(e.formation is not None for e in scenario.events)

    def state_floats(self, scenario: ScenarioT) -> int:
        """The schedule rows, the delayed poses, and per robot the sensor's fields and the joint observation."""
        robots, delay = scenario.followers + 1, scenario.measurement_delay + 1
        changes = 1 + self.event_changes(scenario)
        per_robot = len(self.obs_fields) + len(self.truth_fields) + \
            (len(kernel.OBS_FIELDS) + 2 * len(self.obs_fields)) // 2 + 1
        return changes * (formation_sensor.SCHEDULE_COLUMNS + 4 * robots) + delay * robots * 3 + robots * per_robot

    def control_offset(self, scenario: ScenarioT) -> float:
        """The section's reference-point offset d [m]."""
        return float(scenario.formation.offset) if scenario.formation is not None else 0.1

    def bind(self, core: Core) -> FormationState:
        """The formation sensor's arrays for ``core``."""
        return FormationState(core)

    def tracking_features(self, task_obs: np.ndarray) -> list[np.ndarray]:
        """The slot error and slot velocity in the follower's frame ([`follower_frame`][])."""
        return [follower_frame(task_obs)]

    def log_reward(self, scaled: np.ndarray, task_truth: np.ndarray) -> None:
        """The followers' log reward is on their slot error [m]: ‖q_i − s_i‖²/σ_f², σ_f = [`FORMATION_SIGMA`][]."""
        slot = task_truth[:, 1:, FORMATION_TRUTH.slot_error]
        scaled[:, 1:] = np.sum(slot * slot, axis=-1) / FORMATION_SIGMA**2


class FormationState:
    """The formation sensor's arrays bound to one core ([`envs.formation_sensor`][] names them).

    ``sched`` (B, K, 2 + 4N), ``fconst`` (B, 3), ``poses`` (B, D + 1, N, 3), ``obs`` (B, N, 9) float32,
    ``truth`` (B, N, 8), ``observation`` (B, N, 17) float32.
    """

    def __init__(self, core: Core) -> None:
        self.core = core
        B, N, D = core.num_envs, core.num_robots, core.hist.shape[1] - 1
        K = 1 + max(sum(e.formation is not None for e in s.events) for s in core.scenarios)
        self.sched = np.zeros((B, K, formation_sensor.SCHEDULE_COLUMNS + 4 * N))
        self.fconst = np.zeros((B, 3))
        self.poses = np.zeros((B, D + 1, N, 3))
        self.obs = np.zeros((B, N, len(formation_sensor.FORMATION_OBS_FIELDS)), dtype=np.float32)
        self.truth = np.zeros((B, N, len(formation_sensor.FORMATION_TRUTH_FIELDS)))
        self.observation = np.zeros((B, N, core.obs.shape[2] + self.obs.shape[2]), dtype=np.float32)

    def pack(self, b: int, s: ScenarioT) -> None:
        """Write the formation schedule and sensor constants of scenario ``s`` into row b."""
        core, task = self.core, s.formation
        assert task is not None
        rows = [(0.0, np.inf, np.ones(core.num_robots, dtype=bool), task.formation)]
        rows += [(e.start, e.end, e.mask(s.agents), e.formation) for e in s.events if e.formation is not None]
        if len(rows) > self.sched.shape[1]:
            self.sched = np.concatenate([self.sched, np.zeros((core.num_envs, len(rows) - self.sched.shape[1],
                                                               self.sched.shape[2]))], axis=1)
        self.sched[b] = 0.0
        self.sched[b, :, 0:2] = np.inf
        for r, (start, end, mask, formation) in enumerate(rows):
            row = self.sched[b, r]
            row[0], row[1] = start, end
            table = formation.table()
            for i in range(1, core.num_robots):
                c = formation_sensor.SCHEDULE_COLUMNS + 4 * i
                row[c] = float(mask[i])
                row[c + 1:c + 4] = table[i - 1]
        self.fconst[b] = [task.offset, task.noise[0], np.radians(task.noise[1])]

    def reset(self, rows: np.ndarray) -> None:
        """Place the followers of episodes ``rows`` off their slots, then take their first measurement."""
        for b in rows:
            self._place(int(b))
        self._sense(rows, True)

    def sense(self, rows: np.ndarray) -> None:
        """Measure, score and reward episodes ``rows`` after their step."""
        self._sense(rows, False)

    def _place(self, b: int) -> None:
        """Put the followers of episode b off their slots (the leader is where the kernel put it)."""
        core = self.core
        task = core.scenarios[b].formation
        assert task is not None
        for i, slot in enumerate(task.formation.slots, start=1):
            core.state[b, i, 2:5] = place(core.state[b, slot.leader, 2:5], slot, task.offset, task.start)
        core.truth[b, :, TRUTH.pose] = core.state[b, :, 2:5]

    def _sense(self, rows: np.ndarray, first: bool) -> None:
        core = self.core
        if self.poses.shape[1] != core.hist.shape[1]:  # the core's _pack grew the delay buffer
            self.poses = np.zeros((core.num_envs,) + core.hist.shape[1:3] + (3,))
            first_all = np.arange(core.num_envs, dtype=np.int64)
            formation_sensor.observe(first_all, True, *self._sensor_args)
        formation_sensor.observe(rows, first, *self._sensor_args)
        np.concatenate([core.obs, self.obs], axis=-1, out=self.observation)  # once per step, for every view

    @property
    def _sensor_args(self) -> tuple[Any, ...]:
        c, n = self.core, self.core.nominal
        return (c.step_count, c.state, c.hist, c.config, c.key, self.sched, self.fconst, self.poses,
                self.obs, self.truth, c.reward, c.action, c._const, float(n.R), float(n.L))


def follower_frame(formation_obs: np.ndarray) -> np.ndarray:
    """Slot error and slot velocity in the follower's frame ``(..., 4)`` [m, m, m/s, m/s] of formation fields (..., 9).

    In the leader's frame the follower's reference point is l u(ψ) and its slot l_d u(ψ_d) (u(a) =
    (cos a, sin a)); the slot moves with the leader, at (v_j, 0) + ω_j l_d u(ψ_d + π/2); both are
    turned into the follower's frame by β = θ_j − θ_i.  A follower that commands its reference point's
    velocity to be the slot's velocity less k times the error keeps its slot: these four numbers make
    formation keeping linear, which is what a learned policy is given (``tracking``, [`envs.interface`][]).
    """
    f = np.asarray(formation_obs, dtype=float)
    F = FORMATION_OBS
    sep, psi, beta = f[..., F.separation], f[..., F.bearing], f[..., F.relative_heading]
    v_j, w_j = f[..., F.leader_speed], f[..., F.leader_turn_rate]
    l_d, psi_d = f[..., F.separation_ref], f[..., F.bearing_ref]
    ex, ey = sep * np.cos(psi) - l_d * np.cos(psi_d), sep * np.sin(psi) - l_d * np.sin(psi_d)
    vx, vy = v_j - w_j * l_d * np.sin(psi_d), w_j * l_d * np.cos(psi_d)
    c, s = np.cos(beta), np.sin(beta)
    return np.stack([c * ex - s * ey, s * ex + c * ey, c * vx - s * vy, s * vx + c * vy], axis=-1)


FORMATION = register_task(FormationKeeping())
