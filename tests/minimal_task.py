"""A third task made through the task seam alone, for the tests: followers hold the heading of the robot ahead.

Nothing in the project names it: :func:`register` adds its environment side (:class:`HeadingTask`, an
:class:`envs.tasks.Task`) and its scoring side (:class:`HeadingScoring`, an
:class:`evaluation.tasks.TaskScoring`) under the name ``heading``, :func:`unregister` removes both.

* scenario section ``heading: {start: RAD}`` (the scenario's ``task_options``, a :class:`HeadingSection`);
* placement: every follower starts turned by the section's ``start`` (default :data:`START_HEADING`);
* observation: one field after the 8 wheel fields, ``heading_error`` = wrap(θ_ahead − θ_i) [rad]
  (0 for the leader), measured without noise;
* truth: the same field (info key ``heading``);
* reward of a follower: −heading_error² − c‖a‖² (c the core's effort weight, a the clipped action);
* score: the followers' mean RMS heading error [rad]; success within ``tolerance`` × 1 rad; a diverged
  episode counts as π rad.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from envs.fields import TRUTH
from envs.scenarios import Scenario
from envs.tasks import Task, register_task, unregister_task
from evaluation import metrics as m
from evaluation.episode_figures import EPISODE_FIGURES, register_figures
from evaluation.tasks import TaskScoring, register_scoring, unregister_scoring

NAME = "heading"

#: How far each follower starts turned from the kernel's start pose [rad].
START_HEADING = 0.1


@dataclasses.dataclass(frozen=True)
class HeadingSection:
    """The task's scenario section."""

    start: float = START_HEADING
    """How far each follower starts turned from the kernel's start pose [rad]."""


class HeadingState:
    """The task's arrays for one core: ``obs`` (B, N, 1) float32, ``truth`` (B, N, 1), ``observation`` (B, N, 9)."""

    def __init__(self, core: Any) -> None:
        self.core = core
        B, N = core.num_envs, core.num_robots
        self.obs = np.zeros((B, N, 1), dtype=np.float32)
        self.truth = np.zeros((B, N, 1))
        self.observation = np.zeros((B, N, core.obs.shape[2] + 1), dtype=np.float32)
        self.start = np.zeros(B)

    def pack(self, b: int, scenario: Scenario) -> None:
        """Keep the section's start heading of episode b."""
        self.start[b] = scenario.task_options.start

    def reset(self, rows: np.ndarray) -> None:
        """Turn the followers of episodes ``rows`` by their section's ``start`` (placement), then measure them."""
        core = self.core
        core.state[rows, 1:, 4] += self.start[rows, None]
        for b in rows:
            core.truth[b, :, TRUTH.pose] = core.state[b, :, 2:5]
        self._measure(rows)

    def sense(self, rows: np.ndarray) -> None:
        """Measure episodes ``rows`` and overwrite their followers' reward."""
        self._measure(rows)
        core = self.core
        e = self.truth[rows, 1:, 0]
        a = np.clip(core.action[rows, 1:], -1.0, 1.0)
        core.reward[rows, 1:] = -e * e - core.effort_weight * np.sum(a * a, axis=-1)

    def _measure(self, rows: np.ndarray) -> None:
        theta = self.core.state[rows, :, 4]
        error = np.zeros_like(theta)
        error[:, 1:] = np.arctan2(np.sin(theta[:, :-1] - theta[:, 1:]), np.cos(theta[:, :-1] - theta[:, 1:]))
        self.truth[rows, :, 0] = error
        self.obs[rows, :, 0] = error
        np.concatenate([self.core.obs, self.obs], axis=-1, out=self.observation)


class HeadingTask(Task):
    """The environment side (module docstring)."""

    name = NAME
    summary = "hold the heading of the robot ahead"
    obs_fields = ("heading_error",)
    truth_fields = ("heading_error",)
    info_key = "heading"
    min_followers = 1
    section = NAME

    def section_from_mapping(self, spec: Any, followers: int, agents: Sequence[str], where: str) -> HeadingSection:
        """``{start: RAD}`` (unknown keys refused by name)."""
        if not isinstance(spec, Mapping) or set(spec) - {"start"}:
            raise ValueError(f"{where} must be a mapping with the key 'start' [rad], got {spec!r}")
        return HeadingSection(float(spec.get("start", START_HEADING)))

    def section_as_dict(self, scenario: Scenario) -> dict[str, Any]:
        """``task`` and the section."""
        return {"task": NAME, NAME: {"start": scenario.task_options.start}}

    def check_scenario(self, scenario: Scenario, where: str) -> dict[str, Any]:
        """The default section if none is given."""
        super().check_scenario(scenario, where)
        options = scenario.task_options if scenario.task_options is not None else HeadingSection()
        if not isinstance(options, HeadingSection):
            raise ValueError(f"{where}: task_options must be a HeadingSection, got {options!r}")
        return {"task_options": options}

    def bind(self, core: Any) -> HeadingState:
        """The task's arrays for ``core``."""
        return HeadingState(core)

    def state_floats(self, scenario: Scenario) -> int:
        """obs (half), truth and the joint observation (half) per robot."""
        return (scenario.followers + 1) * 6


class HeadingScoring(TaskScoring):
    """The scoring side (module docstring)."""

    name = NAME
    unit = "rad"
    score_text = "mean RMS heading error [rad] of the followers against the robot ahead; lower is better"
    default_tolerance = 0.5
    log_fields = 1

    def log(self, log: np.ndarray, k: int, live: np.ndarray, task_truth: np.ndarray | None) -> None:
        """The heading error of entry k."""
        assert task_truth is not None
        log[k, live] = task_truth[live]

    def episode_score(self, scenario: Scenario, time: np.ndarray, log: np.ndarray | None, pose: np.ndarray,
                      agents: list[str], records: dict[str, Any],
                      events: list[dict[str, Any]]) -> tuple[float, list[float], int]:
        """Each follower's ``heading_rmse`` [rad]; their mean; no collisions counted."""
        assert log is not None
        whole = m.window_mask(time, 0.0, scenario.duration + 0.5 * scenario.control_dt)
        err = log[:, :, 0].astype(float)
        for i, name in enumerate(agents[1:], start=1):
            records[name]["heading_rmse"] = float(m.rmse(err[:, i], whole))
        per_follower = [records[a]["heading_rmse"] for a in agents[1:]]
        norms = np.sqrt(np.nansum(err[whole, 1:] ** 2, axis=0))
        return float(np.mean(per_follower)), [float(v) for v in m.string_stability(norms)], 0

    def scale(self, record: dict[str, Any]) -> float:
        """1 rad."""
        return 1.0

    def cap(self, record: dict[str, Any]) -> float:
        """π rad."""
        return float(np.pi)

    def cap_text(self) -> str:
        """How a diverged episode counts."""
        return "a diverged episode counts as π rad"


def heading_figure(traj: Any, b: int, out_dir: Path, policy: str) -> list[Path]:
    """The task's episode "figure": its followers' heading errors as text (no plotting: the tests stay fast)."""
    path = Path(out_dir) / "heading.txt"
    assert traj.task_log is not None
    path.write_text(" ".join(f"{v:.4f}" for v in traj.task_log[-1, b, :, 0]))
    return [path]


def register() -> None:
    """Register both sides of the task (``replace``: a test may register it again), and its episode figure."""
    register_task(HeadingTask(), replace=True)
    register_scoring(HeadingScoring(), replace=True)
    register_figures(NAME, heading_figure)


def unregister() -> None:
    """Remove both sides and the figure."""
    unregister_task(NAME)
    unregister_scoring(NAME)
    EPISODE_FIGURES.pop(NAME, None)
