"""The agent interface (envs.interface): each option changes what it says, in every view, as in training."""

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import parallel_api_test

from envs.dynamics import input_matrix
from envs.fields import OBS, TRUTH
from envs.interface import AgentInterface, Interface, reward
from envs.params import PlantParams
from envs.scenarios import paper_scenario

TRACKING = {"observation": "tracking", "action": "accel", "reward": "log"}


def _obs(omega, ref, B=1, N=1):
    obs = np.zeros((B, N, OBS.size), np.float32)
    obs[..., OBS.omega] = omega
    obs[..., OBS.ref] = ref
    return obs


def test_tracking_observation_holds_the_error_its_leaky_integral_history_and_command():
    it = Interface(observation="tracking", history=2, integral_time=1.0, integral_limit=10.0)
    io = AgentInterface(it, 1, 1, 0.01, 0.05)
    f0 = io.observe(_obs([1.0, 2.0], [1.5, 1.0]), np.array([0]))
    assert f0.shape == (1, 1, it.obs_dim()) == (1, 1, 8 + 2 + 2 + 4 + 2)
    np.testing.assert_allclose(f0[0, 0, 8:10], [0.5, -1.0])  # e = ref − ω
    np.testing.assert_allclose(f0[0, 0, 10:12], 0.0)  # the integral starts at zero
    np.testing.assert_allclose(f0[0, 0, 12:16], [0.5, -1.0, 0.5, -1.0])  # history: the first error
    io.command(np.array([[[0.3, -0.2]]]))
    f1 = io.observe(_obs([1.0, 2.0], [1.2, 2.0]))
    np.testing.assert_allclose(f1[0, 0, 8:10], [0.2, 0.0], atol=1e-6)
    np.testing.assert_allclose(f1[0, 0, 10:12], [0.01 * 0.2, 0.0], atol=1e-7)  # z·(1 − dt/T) + dt·e, z = 0
    np.testing.assert_allclose(f1[0, 0, 12:16], [0.5, -1.0, 0.5, -1.0])  # the previous errors
    np.testing.assert_allclose(f1[0, 0, 16:18], [0.3, -0.2])  # the last command
    f2 = io.observe(_obs([1.0, 2.0], [1.2, 2.0]))
    np.testing.assert_allclose(f2[0, 0, 10], 0.002 * 0.99 + 0.002, rtol=1e-6)
    np.testing.assert_allclose(f2[0, 0, 12:16], [0.2, 0.0, 0.5, -1.0], atol=1e-6)


def test_the_integral_is_clipped():
    io = AgentInterface(Interface(observation="tracking", integral_limit=0.1), 1, 1, 0.01, 0.05)
    io.observe(_obs([0, 0], [5, -5]), np.array([0]))
    for _ in range(100):
        f = io.observe(_obs([0, 0], [5, -5]))
    np.testing.assert_allclose(f[0, 0, 10:12], [0.1, -0.1])


def test_a_restart_clears_only_its_episodes():
    io = AgentInterface(Interface(observation="tracking"), 2, 1, 0.01, 0.05)
    io.observe(_obs([0, 0], [1, 1], B=2), np.array([0, 1]))
    io.command(np.ones((2, 1, 2)))
    io.observe(_obs([0, 0], [1, 1], B=2))
    f = io.observe(_obs([0, 0], [1, 1], B=2), np.array([1]))
    assert f[0, 0, 10] > 0 and f[1, 0, 10] == 0 and f[0, 0, -1] == 1 and f[1, 0, -1] == 0


def test_accel_action_goes_through_the_nominal_decoupling():
    io = AgentInterface(Interface(action="accel", accel_scale=50.0), 1, 1, 0.01, 0.05)
    u = np.array([[[0.2, -0.1]]])
    a = io.command(u)
    An = input_matrix(PlantParams.paper_nominal())
    np.testing.assert_allclose(An @ (0.05 * a[0, 0]), 50.0 * u[0, 0], rtol=1e-12)  # An τ = a_max u
    big = io.command(np.array([[[1.0, 1.0]]]))
    assert np.abs(big).max() <= 1.0  # clipped to the torque box


def test_incremental_action_integrates_the_command():
    io = AgentInterface(Interface(incremental=True, increment=0.05), 1, 1, 0.01, 0.05)
    np.testing.assert_allclose(io.command(np.array([[[1.0, -1.0]]])), [[[0.05, -0.05]]])
    np.testing.assert_allclose(io.command(np.array([[[1.0, 0.0]]])), [[[0.10, -0.05]]])
    for _ in range(40):
        out = io.command(np.array([[[1.0, 0.0]]]))
    np.testing.assert_allclose(out, [[[1.0, -0.05]]])  # the command saturates at the torque limit


def test_log_reward_on_a_hand_computed_state():
    truth = np.zeros((1, 2, TRUTH.size))
    truth[0, :, TRUTH.omega] = [[1.0, 2.0], [3.0, 3.0]]
    truth[0, :, TRUTH.target] = [[1.1, 2.0], [3.0, 2.9]]
    action = np.array([[[0.5, 2.0], [0.0, 0.0]]])  # 2.0 is clipped to 1 as in the kernel
    r = reward(Interface(reward="log", sigma=0.05), np.zeros((1, 2)), truth, action, 1e-3)
    np.testing.assert_allclose(r, [[-np.log(1 + 0.01 / 0.0025) - 1e-3 * 1.25, -np.log(1 + 0.01 / 0.0025)]])
    q = reward(Interface(), np.full((1, 2), -7.0), truth, action, 1e-3)
    np.testing.assert_array_equal(q, -7.0)  # quadratic: the kernel's, untouched


def test_bad_options_are_refused_by_name():
    with pytest.raises(ValueError, match="unknown interface option 'obs'"):
        Interface.from_mapping({"obs": "tracking"})
    with pytest.raises(ValueError, match="observation must be one of raw, tracking"):
        Interface(observation="pixels")
    with pytest.raises(ValueError, match="sigma must be a positive number"):
        Interface(sigma=0.0)
    with pytest.raises(ValueError, match="history must be an integer"):
        Interface(history=-1)
    with pytest.raises(ValueError, match="lumped needs observation: tracking"):
        Interface(lumped=True)
    with pytest.raises(ValueError, match="lumped must be true or false, got 'yes'"):
        Interface(observation="tracking", lumped="yes")


def test_the_measured_lumped_uncertainty_is_the_true_one_without_noise_or_delay():
    """β_k a_max = (ω_k − ω_{k−1})/dt − An τ_{k−1} equals the kernel's truth (float32 observations), through
    the paper's mass change and disturbance; 0 at an episode's start and after a restart."""
    from envs.core import LeaderFollowerCore
    from envs.interface import CoreInterface

    it = Interface(observation="tracking", action="accel", lumped=True)
    assert it.obs_dim() == Interface(observation="tracking").obs_dim() + 2
    core = LeaderFollowerCore(paper_scenario().truncate(40.0), 2)
    core.reset(seeds=[0, 1])
    io = CoreInterface(it, core)
    where = slice(OBS.size + 6 + 2 * it.history, OBS.size + 8 + 2 * it.history)
    np.testing.assert_array_equal(io.start()[..., where], 0.0)
    rng = np.random.default_rng(0)
    for k in range(4000):  # 40 s: both events of the paper's schedule
        io.apply(rng.uniform(-0.3, 0.3, (2, 2, 2)))
        core.advance()
        beta = io.observe()[..., where].astype(float) * it.accel_scale
        np.testing.assert_allclose(beta, core.truth[..., TRUTH.lumped], rtol=0, atol=2e-3, err_msg=f"step {k}")
    assert np.abs(core.truth[..., TRUTH.lumped]).max() > 1.0  # not a trivial agreement
    core.reset(indices=[1])
    out = io.restart(np.array([1]))
    np.testing.assert_array_equal(out[1, :, where], 0.0)
    assert np.all(out[0, :, where] != 0.0)


def _run_views(interface, steps=40):
    """The same episode through every view; each returns per-step (obs (N, F), rewards (N,))."""
    from envs.gym_env import LeaderFollowerEnv
    from envs.leader_follower import LeaderFollowerParallelEnv
    from envs.sb3_vec_env import LeaderFollowerSB3VecEnv
    from envs.vector_env import LeaderFollowerVectorEnv

    scenario = paper_scenario().truncate(0.3)  # 30 steps: the vector views restart within the run
    actions = np.random.default_rng(0).uniform(-1, 1, (steps, 2, 2))
    out = {}
    pz = LeaderFollowerParallelEnv(scenario, interface=interface)
    obs, _ = pz.reset(seed=5)
    rows = [(np.stack(list(obs.values())), None)]
    for k in range(steps):
        if not pz.agents:
            break
        obs, rew, *_ = pz.step({a: actions[k, i] for i, a in enumerate(pz.possible_agents)})
        rows.append((np.stack(list(obs.values())), np.array(list(rew.values()))))
    out["pettingzoo"] = rows
    gym_env = LeaderFollowerEnv(scenario, interface=interface)
    o, _ = gym_env.reset(seed=5)
    rows = [(o.reshape(2, -1), None)]
    for k in range(len(out["pettingzoo"]) - 1):
        o, _, _, _, info = gym_env.step(actions[k].reshape(-1))
        rows.append((o.reshape(2, -1), info["rewards"]))
    out["gymnasium"] = rows
    vec = LeaderFollowerVectorEnv(1, scenario, interface=interface)
    o, _ = vec.reset(seed=5)
    rows = [(o.reshape(2, -1), None)]
    for k in range(len(out["pettingzoo"]) - 1):
        o, _, _, _, info = vec.step(actions[k].reshape(1, -1))
        rows.append((o.reshape(2, -1), info["rewards"][0]))
    out["vector"] = rows
    sb3 = LeaderFollowerSB3VecEnv(1, scenario, interface=interface)
    sb3.seed(5)
    o = sb3.reset()
    rows = [(o.reshape(2, -1), None)]
    for k in range(len(out["pettingzoo"]) - 1):
        o, _, done, infos = sb3.step(actions[k].reshape(1, -1))
        last = infos[0].get("terminal_observation", o[0])
        rows.append((np.asarray(last).reshape(2, -1), None))
    out["sb3"] = rows
    return out


@pytest.mark.parametrize("interface", [None, TRACKING, {**TRACKING, "incremental": True}, {**TRACKING, "lumped": True}])
def test_every_view_gives_the_same_observations_and_rewards(interface):
    out = _run_views(interface)
    ref = out["pettingzoo"]
    assert ref[0][0].shape[1] == Interface.from_mapping(interface).obs_dim()
    for view, rows in out.items():
        assert len(rows) == len(ref), view
        for k, ((o, r), (o_ref, r_ref)) in enumerate(zip(rows, ref, strict=True)):
            np.testing.assert_array_equal(o, o_ref, err_msg=f"{view} obs at step {k}")
            if r is not None and r_ref is not None:
                np.testing.assert_allclose(r, r_ref, rtol=0, atol=0, err_msg=f"{view} reward at step {k}")


def test_the_tracking_views_pass_the_api_checkers():
    from envs.gym_env import LeaderFollowerEnv
    from envs.leader_follower import LeaderFollowerParallelEnv

    parallel_api_test(LeaderFollowerParallelEnv(paper_scenario().truncate(0.5), interface=TRACKING), num_cycles=60)
    check_env(LeaderFollowerEnv(paper_scenario().truncate(0.5), interface=TRACKING), skip_render_check=True)


def test_training_observations_are_what_the_evaluation_adapter_computes():
    """AgentVecEnv (training) and SB3Policy (scoring) apply one AgentInterface to the same episode."""
    from agents.policy import SB3Policy
    from agents.vec_env import AgentVecEnv
    from controllers.base import ControlContext
    from envs.core import LeaderFollowerCore

    scenario = paper_scenario().truncate(0.2)
    it = Interface.from_mapping({**TRACKING, "incremental": True})
    venv = AgentVecEnv(1, [scenario], "shared", seed=4, interface=it)
    seen: list[np.ndarray] = []

    class Recorder:
        def predict(self, obs, deterministic=True):
            seen.append(obs.copy())
            return np.full((obs.shape[0], 2), 0.3, np.float32), None

    policy = SB3Policy("probe", Recorder(), None, "shared", None, None, 0.0, ControlContext(), it)
    core = LeaderFollowerCore([scenario], 1)
    core.reset(seeds=[4])
    policy.reset()
    obs = venv.reset()
    for _ in range(25):  # 20-step episodes: the training env restarts once
        a = policy.act(core.obs)
        np.testing.assert_array_equal(seen[-1], obs)
        obs, _, done, _ = venv.step(np.full((2, 2), 0.3, np.float32))
        core.step(a)
        if core.truncated.any():
            core.reset(indices=[0])
            policy.reset([0])
        np.testing.assert_array_equal(venv.core.action, core.action)
