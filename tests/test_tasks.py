"""The task seam: every registered task is complete, and a third task is added through the seam alone.

``tests/minimal_task.py`` makes a ``heading`` task (its own observation field, reward and score) with no
edit to the project: registered here, it is stepped in the PettingZoo view, rolled out, scored, judged
and sized like the built-in tasks.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import minimal_task
import numpy as np
import pytest
from pettingzoo.test import parallel_api_test

import controllers
from controllers.base import ControlContext, observation_for
from envs.core import LeaderFollowerCore
from envs.interface import Interface
from envs.leader_follower import parallel_env
from envs.reference_kinds import Line
from envs.scenarios import Scenario
from envs.tasks import Task, get_task, task_names
from evaluation import memory
from evaluation.episode_figures import episode_figures
from evaluation.leaderboard import markdown
from evaluation.rollout import rollout
from evaluation.scoring import episode_metrics
from evaluation.success import capped_score, succeeded, threshold
from evaluation.suites import Suite, SuiteEntry
from evaluation.tasks import TaskScoring, get_scoring, scored_tasks
from harness.runner import RunConfig, Runner


@pytest.fixture
def heading() -> Iterator[None]:
    """The minimal task, registered for one test."""
    minimal_task.register()
    yield
    minimal_task.unregister()


def traj_core(s: Scenario) -> LeaderFollowerCore:
    """A reset core of one episode of ``s``."""
    core = LeaderFollowerCore(s, 1)
    core.reset(seeds=[0])
    return core


def _scenario(task: str, **changes: Any) -> Scenario:
    followers = max(2, get_task(task).min_followers)
    spec: dict[str, Any] = {"name": f"t-{task}", "task": task, "followers": followers, "duration": 1.0,
                            "reference": Line(speed=0.2), **changes}
    return Scenario(**spec)


@pytest.mark.usefixtures("heading")
def test_every_registered_task_is_complete() -> None:
    assert task_names()[:2] == ("wheel_speed", "formation") and minimal_task.NAME in task_names()
    assert set(scored_tasks()) == set(task_names())  # every task has both sides
    for name in task_names():
        task, scoring = get_task(name), get_scoring(name)
        assert isinstance(task, Task) and isinstance(scoring, TaskScoring)
        assert task.name == scoring.name == name and task.summary
        assert (task.info_key is None) == (not task.truth_fields)
        assert scoring.unit and scoring.score_text and 0 < scoring.default_tolerance
        assert (scoring.log_fields > 0) == bool(task.truth_fields)
        s = _scenario(name)
        assert Scenario.from_dict(s.as_dict()) == s
        assert ("task" in s.as_dict()) == (name != "wheel_speed")  # the wheel task's form is the first round's
        core = LeaderFollowerCore([s, s], 2)
        core.reset(seeds=[0, 1])
        fields = len(task.obs_fields)
        assert core.observation.shape == (2, s.followers + 1, 8 + fields)
        assert Interface().obs_dim(name) == 8 + fields
        assert Interface(observation="tracking").obs_dim(name) == Interface(observation="tracking").obs_dim() \
            + fields + task.tracking_fields
        if core.task_state is None:
            assert not fields and not task.truth_fields and task.state_floats(s) == 0
        else:
            assert core.task_state.truth.shape == (2, s.followers + 1, len(task.truth_fields))
            assert task.state_floats(s) > 0
            assert set(core.agent_infos(0)[1]) >= {task.info_key}


def test_an_unknown_task_is_refused_by_name() -> None:
    with pytest.raises(ValueError, match=r"task must be one of wheel_speed, formation, got 'heading'"):
        Scenario(name="t", task=minimal_task.NAME, followers=2)


@pytest.mark.usefixtures("heading")
def test_a_new_task_through_the_seam_alone(tmp_path: Path) -> None:
    s = _scenario(minimal_task.NAME, duration=2.0)
    assert s.as_dict()["task"] == minimal_task.NAME and Scenario.from_dict(s.as_dict()) == s
    # its scenario section: parsed, written back, refused elsewhere
    spec = {**s.as_dict(), "heading": {"start": 0.2}}
    assert Scenario.from_dict(spec).task_options == minimal_task.HeadingSection(0.2)
    assert Scenario.from_dict(spec).as_dict()["heading"] == {"start": 0.2}
    with pytest.raises(ValueError, match="a heading section needs task: heading"):
        Scenario.from_dict({**spec, "task": "wheel_speed"})
    with pytest.raises(ValueError, match=r"heading must be a mapping with the key 'start'"):
        Scenario.from_dict({**spec, "heading": {"begin": 1.0}})
    # the PettingZoo view: its observation field, its info, its reward
    env = parallel_env(scenario=s)
    obs, infos = env.reset(seed=0)
    assert obs["follower_1"].shape == env.observation_space("follower_1").shape == (9,)
    assert infos["follower_1"]["heading"].shape == (1,)
    zero = {a: np.zeros(2, dtype=np.float32) for a in env.agents}
    obs, rewards, *_ = env.step(zero)
    truth = env.core.task_truth
    assert truth is not None
    e = truth[0, 1:, 0]
    np.testing.assert_allclose([rewards[a] for a in env.agents[1:]], -e * e)
    assert obs["follower_2"][8] == np.float32(e[1])
    parallel_api_test(parallel_env(scenario=s), num_cycles=20)
    # a rollout, its score and its success
    policy = controllers.make("pid", ControlContext.from_scenario(s))
    traj = rollout(policy, [s])
    assert traj.task_log is not None and traj.task_log.shape == (s.num_steps + 1, 1, 3, 1)
    ep = episode_metrics(traj, 0)
    assert not ep["failed"] and math.isfinite(ep["score"])
    followers = [ep["agents"][a]["heading_rmse"] for a in ("follower_1", "follower_2")]
    assert ep["score"] == pytest.approx(np.mean(followers))
    record = {"failed": ep["failed"], "score": ep["score"], "reference_rms": ep["reference_rms"],
              "episode_collisions": ep["collisions"], "task": s.task, "scenario_spec": s.as_dict()}
    assert threshold(record) == 0.5 and succeeded(record) == (ep["score"] <= 0.5)
    assert capped_score({**record, "failed": True}) == pytest.approx(np.pi)
    assert observation_for(type("P", (), {"observes_task": True})(), traj_core(s).observation).shape[-1] == 9
    assert observation_for(policy, traj_core(s).observation).shape[-1] == 8  # a wheel controller: its 8 fields
    assert episode_figures(traj, 0, tmp_path, "pid") == [tmp_path / "heading.txt"]  # the task's own figure
    wheel = s.replace(task="wheel_speed", task_options=None)
    assert memory.episode_bytes(s) > memory.episode_bytes(wheel)  # its log and its state are counted


@pytest.mark.usefixtures("heading")
def test_a_new_task_runs_through_the_evaluation() -> None:
    """The harness runs, scores and ranks a suite of the new task, and its tables say its score, with no edit."""
    s = _scenario(minimal_task.NAME, duration=1.0)
    suite = Suite(minimal_task.NAME, 1, "the heading task", (SuiteEntry(s), SuiteEntry(s.replace(name="t2", seed=1))))
    runner = Runner(RunConfig(["pid", "nominal-fl"], [suite]))
    runner.run()
    rows = runner.leaderboards()[minimal_task.NAME]
    assert [r["task"] for r in rows] == [minimal_task.NAME] * 2 and rows[0]["tolerance"] == 0.5
    assert rows[0]["success_rate"] == 1.0 and 0 < rows[0]["iqm"] < 0.5  # the followers start 0.1 rad off
    md = markdown(rows, minimal_task.NAME)
    assert minimal_task.HeadingScoring.score_text in md and "π rad" in md and "peak" in md
