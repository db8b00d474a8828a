"""The formation task: schema, geometry, the l–ψ law against its analytic solution, the core's sensing,
batching, metrics, the views and the registry's ``formation:NAME``."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

import controllers
from controllers.base import ControlContext
from controllers.formation import separation_bearing_law
from envs.core import LeaderFollowerCore
from envs.formation import Formation, Slot, place, separation_bearing, slot_error, wrap
from envs.formation_sensor import FORMATION_OBS_FIELDS, REWARD_SCALE
from envs.scenarios import Scenario, load_scenario
from evaluation import formation_metrics as fm
from evaluation.rollout import rollout
from evaluation.scoring import episode_metrics


def formation_scenario(**changes: object) -> Scenario:
    spec = {"name": "f", "duration": 10.0, "task": "formation", "followers": 1,
            "reference": {"kind": "line", "speed": 0.2}, "formation": {"shape": "column", "spacing": 0.6}}
    spec.update(changes)
    return Scenario.from_dict(spec)


# --- schema -------------------------------------------------------------------------------------------------

def test_named_shapes_and_their_leaders() -> None:
    wedge = Formation.shape("wedge", 0.6, 4)
    assert [(s.bearing, s.leader) for s in wedge.slots] == [(150.0, 0), (210.0, 0), (150.0, 1), (210.0, 2)]
    column = Formation.shape("column", 0.5, 3)
    assert [(s.bearing, s.leader, s.separation) for s in column.slots] == [(180.0, 0, 0.5), (180.0, 1, 0.5),
                                                                         (180.0, 2, 0.5)]
    line = Formation.shape("line", 0.6, 2)
    assert [s.bearing for s in line.slots] == [90.0, 270.0]


def test_scenario_schema_round_trips_and_resizes() -> None:
    s = load_scenario("formation")
    assert s.task == "formation" and s.formation is not None and len(s.formation.formation.slots) == 2
    again = Scenario.from_dict(json.loads(json.dumps(s.as_dict())))
    assert again == s
    four = s.replace(followers=4)
    assert four.formation is not None and len(four.formation.formation.slots) == 4  # a named shape re-forms
    explicit = formation_scenario(followers=2, formation={"slots": [{"separation": 0.5, "bearing": 135.0},
                                                                    {"separation": 0.7, "bearing": 225.0,
                                                                     "leader": "leader"}]})
    assert explicit.formation is not None
    assert [s.leader for s in explicit.formation.formation.slots] == [0, 0]
    assert Scenario.from_dict(explicit.as_dict()) == explicit
    with pytest.raises(ValueError, match="explicit slot"):
        explicit.replace(followers=3)
    # the wheel-speed task's schema form is unchanged (so its scenario hashes are the first round's)
    assert "task" not in load_scenario("paper").as_dict()


@pytest.mark.parametrize(("change", "message"), [
    ({"formation": {"shape": "wedge", "spacing": 0.6, "colour": 1}}, r"formation: unknown key\(s\) \['colour'\]"),
    ({"formation": {"shape": "star"}}, "unknown formation shape 'star'"),
    ({"formation": {"slots": [{"separation": 0.6, "bearing": 180, "tilt": 2}]}},
     r"slots\[0\]: unknown key\(s\) \['tilt'\]"),
    ({"formation": {"slots": [{"separation": 0.6, "bearing": 180}] * 2}}, "2 slot\\(s\\) for 1 follower"),
    ({"formation": {"slots": [{"separation": -0.6, "bearing": 180}]}}, "separation must be a positive"),
    ({"formation": {"slots": [{"separation": 0.6, "bearing": 180, "leader": "follower_1"}]}},
     "must be a robot ahead"),
    ({"formation": {"shape": "column", "start": {"yaw": 1}}}, r"start: unknown key\(s\) \['yaw'\]"),
    ({"formation": {"shape": "column", "offset": 0.0}}, "offset d must be a positive"),
    ({"task": "dance"}, "task must be one of wheel_speed, formation"),
    ({"task": "wheel_speed"}, "formation section needs task: formation"),
    ({"followers": 0}, "at least one follower"),
    ({"events": [{"start": 1, "end": 2, "formation": {"shape": "line", "spacing": 0.5, "x": 1}}]},
     r"events\[0\].formation: unknown key\(s\) \['x'\]"),
])
def test_bad_formation_input_is_refused_by_name(change: dict[str, object], message: str) -> None:
    with pytest.raises(ValueError, match=message):
        formation_scenario(**change)


def test_formation_event_needs_the_formation_task() -> None:
    spec = {"name": "w", "events": [{"start": 1, "end": 2, "formation": {"shape": "line", "spacing": 0.5}}]}
    with pytest.raises(ValueError, match="needs task: formation"):
        Scenario.from_dict(spec)


# --- geometry ------------------------------------------------------------------------------------------------

def test_separation_bearing_geometry() -> None:
    # a follower straight behind a leader heading +x, its reference point 0.6 m behind the leader
    sep, brg, rel = separation_bearing(0.0, 0.0, 0.0, -0.7, 0.0, 0.0, 0.1)
    assert sep == pytest.approx(0.6) and abs(wrap(brg - math.pi)) < 1e-12 and rel == 0.0
    # to the leader's left (90°), the leader heading +y: the follower is at -x
    sep, brg, rel = separation_bearing(0.0, 0.0, math.pi / 2, -0.5, -0.1, math.pi / 2, 0.1)
    assert sep == pytest.approx(0.5) and brg == pytest.approx(math.pi / 2) and rel == pytest.approx(0.0)
    ex, ey = slot_error(0.0, 0.0, 0.3, *place(np.array([0.0, 0.0, 0.3]), Slot(0.6, 150.0, 0), 0.1, (0, 0, 0)),
                        0.1, 0.6, math.radians(150.0))
    assert abs(ex) < 1e-12 and abs(ey) < 1e-12


def test_place_puts_a_follower_off_its_slot_by_the_start_error() -> None:
    pose = place(np.array([1.0, 2.0, 0.4]), Slot(0.6, 150.0, 0), 0.1, (0.1, 10.0, 5.0))
    sep, brg, rel = separation_bearing(1.0, 2.0, 0.4, *pose, 0.1)
    assert sep == pytest.approx(0.7) and brg == pytest.approx(math.radians(160.0))
    assert rel == pytest.approx(math.radians(-5.0))


# --- the law against its analytic solution -------------------------------------------------------------------

def _formation_obs(leader: np.ndarray, follower: np.ndarray, d: float, l_d: float, psi_d: float,
                   v_j: float, w_j: float) -> np.ndarray:
    sep, brg, rel = separation_bearing(*leader, *follower, d)
    return np.array([sep, brg, sep - l_d, wrap(brg - psi_d), rel, v_j, w_j, l_d, psi_d])


@pytest.mark.parametrize("w_j", [0.0, 0.15])  # a straight-line and a constant-curvature leader
def test_law_gives_the_prescribed_exponential_rates_with_exact_wheels(w_j: float) -> None:
    """Unicycles integrated with RK4 (h = 1 ms) under the law: l − l_d and ψ − ψ_d are e0·e^(−k t)."""
    d, l_d, psi_d, v_j, k_l, k_psi = 0.1, 0.6, math.radians(150.0), 0.2, 1.0, 0.7
    leader = np.array([0.0, 0.0, 0.0])
    follower = place(leader, Slot(l_d, 150.0, 0), d, (0.15, 12.0, 8.0))
    obs0 = _formation_obs(leader, follower, d, l_d, psi_d, v_j, w_j)

    def rates(state: np.ndarray) -> np.ndarray:
        lead, foll = state[:3], state[3:]
        v, w = separation_bearing_law(_formation_obs(lead, foll, d, l_d, psi_d, v_j, w_j), d, k_l, k_psi)
        return np.array([v_j * math.cos(lead[2]), v_j * math.sin(lead[2]), w_j,
                         float(v) * math.cos(foll[2]), float(v) * math.sin(foll[2]), float(w)])

    state, h = np.concatenate([leader, follower]), 1e-3
    for step in range(1, 4001):
        k1 = rates(state)
        k2 = rates(state + h / 2 * k1)
        k3 = rates(state + h / 2 * k2)
        k4 = rates(state + h * k3)
        state = state + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        if step % 500 == 0:
            t = step * h
            obs = _formation_obs(state[:3], state[3:], d, l_d, psi_d, v_j, w_j)
            assert obs[2] == pytest.approx(obs0[2] * math.exp(-k_l * t), abs=1e-9)
            assert obs[3] == pytest.approx(obs0[3] * math.exp(-k_psi * t), abs=1e-9)


@pytest.mark.parametrize("reference", [{"kind": "line", "speed": 0.2},
                                       {"kind": "circle", "radius": 1.0, "angular_rate": 0.2}])
def test_oracle_wheels_under_the_law_follow_the_analytic_decay_on_the_plant(reference: dict[str, object]) -> None:
    """The real plant, the oracle tracking the law's wheel references: the decay is e^(−t) up to the wheel loop's lag.

    The wheels follow the law's command through the oracle's loop (k = 20 s⁻¹) and the 0.05 s derivative
    filter: about 0.1 s of lag against the law's 1 s time constant, so up to 8 % of the start error.
    """
    s = formation_scenario(reference=reference, formation={"shape": "wedge", "spacing": 0.6,
                                                           "start": {"separation": 0.1, "bearing": 10.0}})
    policy = controllers.make("formation:oracle", ControlContext.from_scenario(s), k_separation=1.0, k_bearing=1.0)
    traj = rollout(policy, [s])
    assert not traj.failed[0] and traj.formation is not None
    e = traj.formation[:, 0, 1, :2].astype(float)
    t = traj.time
    for col, e0 in ((0, 0.1), (1, math.radians(10.0))):
        analytic = e0 * np.exp(-t)
        early = t <= 6.0
        assert np.max(np.abs(e[early, col] - analytic[early])) < 0.08 * e0
        # the measured rate between 1 s and 4 s is the law's k = 1 s⁻¹ within 5 %
        i1, i4 = int(round(1.0 / s.control_dt)), int(round(4.0 / s.control_dt))
        rate = math.log(e[i1, col] / e[i4, col]) / 3.0
        assert rate == pytest.approx(1.0, rel=0.05)


# --- the paper's wedge ---------------------------------------------------------------------------------------

@pytest.mark.slow  # end to end, seconds long: the slow tier (.ci/run runs it)
def test_formation_neurorobust_keeps_the_papers_wedge_within_2_cm() -> None:
    s = load_scenario("formation")
    context = ControlContext.from_scenario(s)
    kept = episode_metrics(rollout(controllers.make("formation:neurorobust", context), [s]), 0)
    replay = episode_metrics(rollout(controllers.make("neurorobust", context), [s]), 0)
    for name in ("follower_1", "follower_2"):
        assert kept["agents"][name]["formation_rmse"] < 0.02
        assert kept["agents"][name]["collisions"] == 0
        # the wheel-replay followers of the wheel-speed task drift by far more
        assert replay["agents"][name]["formation_rmse"] > 10 * kept["agents"][name]["formation_rmse"]
    assert kept["score"] < 0.02 and not kept["failed"]


# --- the core's sensing --------------------------------------------------------------------------------------

def test_measurements_are_delayed_and_noisy_as_the_scenario_says() -> None:
    delayed = formation_scenario(measurement_delay=2)
    core = LeaderFollowerCore(delayed, 1)
    core.reset(seeds=[0])
    seps = []
    for _ in range(30):
        core.step(np.full((1, 2, 2), 0.3))
        seps.append((float(core.formation_obs[0, 1, 0]), float(core.formation_truth[0, 1, 0])))
    measured, true = np.array(seps).T
    np.testing.assert_allclose(measured[2:], true[:-2], atol=1e-6)  # float32 observation
    noisy = formation_scenario(formation={"shape": "column", "spacing": 0.6,
                                          "noise": {"separation": 0.01, "bearing": 1.0}})
    core = LeaderFollowerCore(noisy, 1)
    core.reset(seeds=[3])
    errs = []
    for _ in range(400):
        core.step(np.full((1, 2, 2), 0.3))
        errs.append(core.formation_obs[0, 1, [0, 1]] - core.formation_truth[0, 1, [0, 1]])
    std = np.std(np.array(errs, dtype=float), axis=0)
    assert std[0] == pytest.approx(0.01, rel=0.15) and std[1] == pytest.approx(math.radians(1.0), rel=0.15)


def test_formation_reward_and_fields() -> None:
    core = LeaderFollowerCore(formation_scenario(), 1)
    core.reset(seeds=[0])
    core.step(np.zeros((1, 2, 2)))
    ex, ey = core.formation_truth[0, 1, 5:7]
    assert core.reward[0, 1] == pytest.approx(-(ex**2 + ey**2) / REWARD_SCALE**2)
    assert core.observation.shape == (1, 2, 8 + len(FORMATION_OBS_FIELDS))
    assert np.all(core.formation_obs[0, 0] == 0)  # the leader has no formation leader


def test_batched_formation_episodes_equal_their_single_runs_bit_for_bit() -> None:
    base = load_scenario("formation").truncate(12.0)
    scenarios = [
        base,
        base.replace(name="noisy", sensor_noise=0.03, measurement_delay=2,
                     formation=dataclass_replace_noise(base)),
        base.replace(name="change", events=(base.events[0].__class__(3.0, 8.0, "all",
                                                                     formation=Formation.shape("line", 0.5, 2)),)),
    ]
    policy = controllers.make("formation:pid", ControlContext.from_scenario(base))
    batch = rollout(policy, scenarios, [5, 6, 7])
    assert batch.formation is not None
    for b, s in enumerate(scenarios):
        alone = rollout(controllers.make("formation:pid", ControlContext.from_scenario(s)), [s], [5 + b])
        assert alone.formation is not None
        assert np.array_equal(batch.formation[:, b], alone.formation[:, 0], equal_nan=True)
        assert np.array_equal(batch.pose[:, b], alone.pose[:, 0], equal_nan=True)
        assert np.array_equal(batch.tau[:, b], alone.tau[:, 0], equal_nan=True)


def dataclass_replace_noise(s: Scenario) -> object:
    import dataclasses

    assert s.formation is not None
    return dataclasses.replace(s.formation, noise=(0.005, 0.5))


def test_formation_change_moves_the_set_point_on_its_window() -> None:
    s = formation_scenario(followers=2, duration=6.0, formation={"shape": "wedge", "spacing": 0.6},
                           events=[{"start": 2.0, "end": 4.0, "agents": "all",
                                    "formation": {"shape": "column", "spacing": 0.5}}])
    core = LeaderFollowerCore(s, 1)
    core.reset(seeds=[0])
    rows = []
    for _ in range(600):
        core.step(np.zeros((1, 3, 2)))
        rows.append(core.formation_truth[0, 2, [3, 4, 7]].copy())
    refs = np.array(rows)  # rows: t = 0.01 … 6.00 s
    assert np.allclose(refs[100], [0.6, math.radians(-150.0), 0])  # t = 1.01 s: the wedge
    assert np.allclose(refs[300], [0.5, math.pi, 1])  # t = 3.01 s: a column behind follower_1
    assert np.allclose(refs[500], [0.6, math.radians(-150.0), 0])


# --- metrics -------------------------------------------------------------------------------------------------

def test_scored_mask_skips_the_start_and_each_change() -> None:
    t = np.arange(0, 30.001, 0.5)
    mask = fm.scored_mask(t, 30.0, [10.0, 20.0])
    assert not mask[t < 5].any() and not mask[(t >= 10) & (t < 15)].any() and not mask[(t >= 20) & (t < 25)].any()
    assert mask[(t >= 5) & (t < 10)].all() and mask[(t >= 15) & (t < 20)].all() and mask[(t >= 25) & (t < 30)].all()


def test_collisions_count_entries_into_contact() -> None:
    d = np.array([[1.0], [0.1], [0.1], [1.0], [0.05], [1.0]])
    assert fm.collisions(d, 0.1) == 2
    assert fm.collisions(np.array([[0.1], [0.1]]), 0.1) == 1
    pose = np.array([[[0, 0, 0], [3, 4, 0], [0, 1, 0]]], dtype=float)
    np.testing.assert_allclose(fm.pair_distances(pose), [[5.0, 1.0, math.sqrt(18)]])


# --- views, registry, evaluation -----------------------------------------------------------------------------

def test_views_observe_the_formation_fields_and_reward_formation() -> None:
    from pettingzoo.test import parallel_api_test

    from envs.gym_env import LeaderFollowerEnv
    from envs.leader_follower import parallel_env

    env = parallel_env(scenario=load_scenario("formation").truncate(3.0))
    assert env.observation_space("follower_1").shape == (17,)
    parallel_api_test(env, num_cycles=50)
    obs, _ = env.reset(seed=0)
    _, rewards, *_ = env.step({a: np.zeros(2, dtype=np.float32) for a in env.agents})
    ex, ey = env.core.formation_truth[0, 1, 5:7]
    assert rewards["follower_1"] == pytest.approx(-(ex**2 + ey**2) / REWARD_SCALE**2)
    gym_env = LeaderFollowerEnv(scenario=load_scenario("formation").truncate(3.0))
    first, _ = gym_env.reset(seed=0)
    assert first.shape == gym_env.observation_space.shape


def test_registry_composes_the_law_by_name() -> None:
    from policies import registry

    name = registry.resolve("formation:pid")
    assert registry.kind(name) == "classical under the l–ψ law"
    assert registry.members(registry.resolve("formation:ppo")) == [f"formation:ppo@seed{k}" for k in range(3)]
    with pytest.raises(ValueError, match="not another formation law"):
        registry.resolve("formation:formation:pid")
    with pytest.raises(ValueError, match="unknown policy 'nope'"):
        registry.resolve("formation:nope")
    policy = controllers.make("formation:pid")
    with pytest.raises(ValueError, match="task: formation"):
        policy.act(np.zeros((1, 2, 8)))


def test_evaluate_writes_formation_records_and_leaderboard(tmp_path: object,
                                                        capsys: pytest.CaptureFixture[str]) -> None:
    from pathlib import Path

    from harness.cli import main

    out = Path(str(tmp_path)) / "out"
    spec = load_scenario("formation").truncate(12.0).as_dict()  # the mass event starts at 10 s
    path = Path(str(tmp_path)) / "f.json"
    path.write_text(json.dumps(spec))
    assert main(["--policy", "formation:pid,pid", "--scenario", str(path), "--out", str(out), "--quiet",
                 "--figures", "none"]) == 0
    data = json.loads((out / "results.json").read_text())
    follower = [r for r in data["records"] if r["agent"] == "follower_1" and r["policy"] == "formation:pid"][0]
    for key in ("formation_rmse", "separation_rmse", "bearing_rmse", "min_distance", "collisions", "peak_slot_error",
                "peak_separation_error", "peak_bearing_error"):
        assert key in follower["metrics"]
    assert follower["task"] == "formation"
    assert follower["events"] and all("formation_settling_time" in e for e in follower["events"])
    board = (out / "leaderboard.md").read_text()
    assert "mean slot position error [m]" in board and "collisions" in board
    assert data["leaderboards"]["scenarios"][0]["policy"] == "formation:pid"  # the law beats wheel replay
    assert "slot RMSE" in capsys.readouterr().out  # the per-agent table shows the formation metrics


def test_formation_figures_are_written(tmp_path: object, monkeypatch: pytest.MonkeyPatch) -> None:
    """The three figures, the animation cut to 6 frames (each of its 120 frames is a full redraw)."""
    import evaluation.formation_figures

    monkeypatch.setattr(evaluation.formation_figures, "GIF_FRAMES", 6)
    _formation_figures_are_written(tmp_path)


@pytest.mark.slow
def test_formation_figures_are_written_with_every_frame(tmp_path: object) -> None:
    _formation_figures_are_written(tmp_path)


def _formation_figures_are_written(tmp_path: object) -> None:
    from pathlib import Path

    from evaluation.formation_figures import formation_figures

    s = load_scenario("formation").truncate(3.0)
    traj = rollout(controllers.make("formation:pid", ControlContext.from_scenario(s)), [s])
    paths = formation_figures(traj, 0, Path(str(tmp_path)), "formation:pid")
    assert [p.name for p in paths] == ["formation_paths.png", "formation_errors.png", "formation.gif"]
    for p in paths:
        assert p.stat().st_size > 1000
    assert paths[2].read_bytes()[:6] == b"GIF89a"


def test_formation_all_is_the_law_over_every_wheel_controller() -> None:
    from harness.cli import resolve_policies
    from policies import registry

    names = resolve_policies("formation:all,neurorobust")
    assert "formation:neurorobust" in names and "formation:oracle" in names and names[-1] == "neurorobust"
    assert all(registry.task(n) == "formation" for n in names[:-1])
    assert not [n for n in resolve_policies("all") if n.startswith("formation")]


def test_a_zero_command_residual_is_its_formation_base_exactly() -> None:
    from agents.vec_env import AgentVecEnv

    s = load_scenario("formation").truncate(2.0)
    env = AgentVecEnv(2, s, "follower", driver="pid", residual="formation:pid", residual_level="command",
                      residual_scale=0.2, interface={"observation": "tracking"})
    obs = env.reset()
    assert obs.shape == (4, env.interface.obs_dim("formation"))  # no base-action fields at the command level
    for _ in range(50):
        env.step(np.zeros((4, 2), dtype=np.float32))
    alone = rollout(controllers.make("formation:pid", ControlContext.from_scenario(s)), [s, s], [0, 1])
    np.testing.assert_array_equal(env.core.state[:, :, 2:5].astype(np.float32), alone.pose[50])


def test_command_level_needs_a_formation_base_and_followers() -> None:
    from agents.training import TrainConfig, _plan
    from agents.vec_env import AgentVecEnv

    s = load_scenario("formation").truncate(2.0)
    with pytest.raises(ValueError, match="needs a formation layer"):
        AgentVecEnv(1, s, "follower", driver="pid", residual="pid", residual_level="command")
    with pytest.raises(ValueError, match="followers only"):
        AgentVecEnv(1, s, "shared", residual="formation:pid", residual_level="command")
    with pytest.raises(ValueError, match="residual level must be one of"):
        AgentVecEnv(1, s, "follower", driver="pid", residual="formation:pid", residual_level="wheel")
    with pytest.raises(ValueError, match="action=torque"):
        _plan(TrainConfig(algo="ppo", residual="formation:pid", residual_level="command", task="formation",
                          interface={"action": "accel"}))


def test_velocity_layer_commands_what_it_is_given() -> None:
    """``velocity:pid`` with the law off: the followers' wheel references are exactly the commanded (v, ω)."""
    from controllers.formation import FormationController, wheel_speeds

    s = load_scenario("formation")
    policy = controllers.make("velocity:pid", ControlContext.from_scenario(s))
    assert isinstance(policy, FormationController)
    core = LeaderFollowerCore(s, 1)
    core.reset(seeds=[0])
    policy.correction = np.array([[[0.2, 0.5], [0.1, -0.5]]])
    refs = policy.references(core.observation.astype(float))
    np.testing.assert_allclose(refs[0], wheel_speeds(np.array([0.2, 0.1]), np.array([0.5, -0.5]), 0.03, 0.0975))
    assert policy.correction is None  # used once


def test_follower_frame_features_are_the_slot_error_and_velocity() -> None:
    from envs.interface import follower_frame

    s = formation_scenario(reference={"kind": "circle", "radius": 1.0, "angular_rate": 0.2},
                           formation={"shape": "wedge", "spacing": 0.6, "start": {"heading": 20.0}})
    core = LeaderFollowerCore(s, 1)
    core.reset(seeds=[0])
    core.step(np.full((1, 2, 2), 0.2))
    f = follower_frame(core.formation_obs[0, 1].astype(float))
    th = core.state[0, 1, 4]
    ex, ey = core.formation_truth[0, 1, 5:7]  # world frame
    np.testing.assert_allclose(f[:2], [np.cos(th) * ex + np.sin(th) * ey, -np.sin(th) * ex + np.cos(th) * ey],
                               atol=1e-5)
    np.testing.assert_allclose(follower_frame(np.zeros(9)), np.zeros(4))


def test_a_linear_policy_on_the_follower_frame_features_keeps_the_wedge() -> None:
    """The learned-policy features suffice: v = ṡ_x − 2 e_x, d ω = ṡ_y − 2 e_y, through the training env's commands."""
    from agents.vec_env import AgentVecEnv
    from controllers.formation import COMMAND_SCALE

    s = load_scenario("formation").truncate(8.0)
    env = AgentVecEnv(1, s, "follower", driver="pid", residual="velocity:pid", residual_level="command",
                      residual_scale=1.0, interface={"observation": "tracking"})
    obs = np.asarray(env.reset())
    frame = slice(obs.shape[1] - 4, obs.shape[1])
    for _ in range(700):
        f = obs[:, frame].astype(float)
        v, w = f[:, 2] - 2.0 * f[:, 0], (f[:, 3] - 2.0 * f[:, 1]) / 0.1
        step = env.step(np.stack([v / COMMAND_SCALE[0], w / COMMAND_SCALE[1]], axis=-1).astype(np.float32))
        obs = np.asarray(step[0])
    assert np.all(np.hypot(*env.core.formation_truth[0, 1:, 5:7].T) < 1e-3)
