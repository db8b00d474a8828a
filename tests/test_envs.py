"""API checkers, determinism, batch equivalence and bad input for every env view."""

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from pettingzoo.test import parallel_api_test, parallel_seed_test
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import envs  # noqa: F401  (registers LeaderFollower-v0)
from envs.core import LeaderFollowerCore
from envs.gym_env import LeaderFollowerEnv
from envs.leader_follower import parallel_env, raw_env
from envs.randomize import RandomScenarioSpec, sample_scenario
from envs.sb3_vec_env import LeaderFollowerSB3VecEnv
from envs.scenarios import Event, paper_scenario
from envs.vector_env import LeaderFollowerVectorEnv

# PettingZoo suggests names like "player_0"; the issue fixes "leader", "follower_1", ...
pytestmark = pytest.mark.filterwarnings("ignore:We recommend agents to be named")


@pytest.mark.parametrize("followers", [1, 3])
def test_pettingzoo_parallel_api_and_seed(followers):
    parallel_api_test(parallel_env(followers=followers), num_cycles=300)
    scenario = paper_scenario().replace(followers=followers, sensor_noise=0.02)
    parallel_seed_test(lambda: parallel_env(scenario=scenario), num_cycles=300)


def test_aec_view_runs():
    from pettingzoo.test import api_test

    api_test(raw_env(followers=1), num_cycles=50)


@pytest.mark.parametrize("followers", [1, 3])
def test_gymnasium_and_sb3_checkers(followers):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the checkers must have nothing to complain about
        gym_check_env(gym.make("LeaderFollower-v0", followers=followers).unwrapped, skip_render_check=True)
    sb3_check_env(LeaderFollowerEnv(followers=followers))


def test_make_vec_returns_native_batched_env():
    v = gym.make_vec("LeaderFollower-v0", num_envs=5, vectorization_mode="vector_entry_point")
    assert isinstance(v, LeaderFollowerVectorEnv)
    obs, _ = v.reset(seed=3)
    assert obs.shape == (5, 16) and obs.dtype == np.float32
    assert v.observation_space.contains(obs)


def _rollout(env, seed, steps, actions):
    obs, info = env.reset(seed=seed)
    out = [obs]
    for k in range(steps):
        obs, *_ = env.step(actions[k])
        out.append(obs)
    return np.array(out)


def test_two_rollouts_from_one_seed_are_identical_bit_for_bit():
    scenario = paper_scenario().replace(sensor_noise=0.05, measurement_delay=2)
    acts = np.random.default_rng(0).uniform(-0.1, 0.1, size=(500, 4)).astype(np.float32)
    a = _rollout(LeaderFollowerEnv(scenario), 11, 500, acts)
    b = _rollout(LeaderFollowerEnv(scenario), 11, 500, acts)
    assert np.array_equal(a, b)
    c = _rollout(LeaderFollowerEnv(scenario), 12, 500, acts)
    assert not np.array_equal(a, c)  # another seed, another noise


def test_batch_equals_single_episodes():
    scenarios = [sample_scenario(s).truncate(3.0, measurement_delay=s % 3) for s in range(6)]
    acts = np.random.default_rng(1).uniform(-0.3, 0.3, size=(300, 6, 4)).astype(np.float32)
    vec = LeaderFollowerVectorEnv(6, scenarios)
    obs, _ = vec.reset(seed=[100 + s for s in range(6)])
    batch = [obs]
    states = []
    for k in range(300):
        obs, *_ = vec.step(acts[k])
        batch.append(obs)
        states.append(vec.core.state.copy())
    batch = np.array(batch)
    for b, s in enumerate(scenarios):
        single = LeaderFollowerEnv(s)
        o, _ = single.reset(seed=100 + b)
        assert np.array_equal(o, batch[0, b])
        for k in range(300):
            o, *_ = single.step(acts[k, b])
            assert np.array_equal(o, batch[k + 1, b]), (b, k)
            assert np.array_equal(single.core.state[0], states[k][b])


@pytest.mark.slow  # the multi-threaded kernel's JIT: about 30 s of CPU in the first process after a change
def test_parallel_kernel_equals_serial_kernel():
    spec = RandomScenarioSpec()  # the default ranges, built once (each build parses paper.yaml)
    scenarios = [sample_scenario(s, spec).truncate(1.0) for s in range(300)]
    acts = np.random.default_rng(2).uniform(-0.2, 0.2, size=(100, 300, 2, 2))
    from envs import core

    core.set_threads(core.max_threads())  # 'auto' would step on one thread until the threads' JIT pays
    try:
        big = LeaderFollowerCore(scenarios, 300)  # above the threshold: multi-threaded kernel
    finally:
        core.set_threads(None)
    assert big._step_kernel is not LeaderFollowerCore(scenarios[:1], 1)._step_kernel
    big.reset(seeds=list(range(300)))
    small = [LeaderFollowerCore(scenarios[b], 1) for b in range(0, 300, 37)]
    for c, b in zip(small, range(0, 300, 37), strict=True):
        c.reset(seeds=[b])
    for k in range(100):
        big.step(acts[k])
        for c, b in zip(small, range(0, 300, 37), strict=True):
            c.step(acts[k, b:b + 1])
            assert np.array_equal(c.state[0], big.state[b])
            assert np.array_equal(c.obs[0], big.obs[b])


def test_paper_zero_torque_disturbance_accelerates_right_wheel():
    from envs.dynamics import drift, wheel_accel

    env = LeaderFollowerEnv("paper")
    env.reset(seed=0)
    zero = np.zeros(4, np.float32)
    for _ in range(3000):  # to t = 30.00 s; the window is [30, 40)
        _, _, _, _, info = env.step(zero)
    w0 = env.core.state[0, 0, :2].copy()
    assert w0[0] == pytest.approx(w0[1], abs=1e-9)  # zero torque from equal speeds: b = 0, nothing moved
    np.testing.assert_allclose(info["truth"]["leader"]["disturbance"], [7.5, 0.0])
    # At the window's start the acceleration is exactly d (b = 0 at equal speeds) ...
    np.testing.assert_allclose(wheel_accel(w0, np.zeros(2), paper_scenario().params, (7.5, 0.0)), [7.5, 0.0])
    # ... and over the first control step the simulated wheels follow it.
    # Over the first control step the drift couples the wheels at second order:
    # ω(h) = ω0 + h d + h²/2 (∂b/∂ω) d + O(h³), with d = (7.5, 0).
    _, _, _, _, info = env.step(zero)
    h, d = 0.01, np.array([7.5, 0.0])
    jac_d = (drift(w0 + 1e-6 * d, paper_scenario().params) - drift(w0 - 1e-6 * d, paper_scenario().params)) / 2e-6
    expect = w0 + h * d + h * h / 2 * jac_d
    acc = (env.core.state[0, 0, :2] - w0) / h
    np.testing.assert_allclose(env.core.state[0, 0, :2], expect, atol=1e-4)  # O(h³) left
    np.testing.assert_allclose(acc, d, atol=0.2)  # the right wheel gains 7.5 rad/s², the left ~0
    np.testing.assert_allclose(info["truth"]["leader"]["lumped"], acc, rtol=1e-9)
    for _ in range(999):  # to t = 40.00 s
        _, _, _, _, info = env.step(zero)
    np.testing.assert_array_equal(info["truth"]["leader"]["disturbance"], [0.0, 0.0])


def test_follower_reference_is_leader_measurement_and_filtered_derivative():
    scenario = paper_scenario().replace(followers=2, sensor_noise=0.0)
    env = parallel_env(scenario=scenario)
    obs, _ = env.reset(seed=0)
    acts = {a: np.array([0.01, -0.01], np.float32) for a in env.agents}
    prev = obs["follower_1"][2:4].copy()
    dprev = obs["follower_1"][4:6].astype(float)
    for _ in range(20):
        obs, _, _, _, infos = env.step(acts)
        np.testing.assert_array_equal(obs["follower_1"][2:4], obs["leader"][0:2])
        np.testing.assert_array_equal(obs["follower_2"][2:4], obs["follower_1"][0:2])
        alpha = 0.01 / (0.05 + 0.01)
        expect = dprev + alpha * ((obs["follower_1"][2:4].astype(float) - prev) / 0.01 - dprev)
        np.testing.assert_allclose(obs["follower_1"][4:6], expect, rtol=1e-4, atol=1e-4)
        prev, dprev = obs["follower_1"][2:4].astype(float), obs["follower_1"][4:6].astype(float)


def test_measurement_delay_and_noise():
    delay = 3
    scenario = paper_scenario().truncate(20.0, measurement_delay=delay)
    core = LeaderFollowerCore(scenario, 1)
    core.reset(seeds=[0])
    true_hist, seen = [core.state[0, 0, :2].copy()], []
    for _ in range(50):
        core.step(np.full((1, 2, 2), 0.05))
        true_hist.append(core.state[0, 0, :2].copy())
        seen.append(core.obs[0, 0, :2].astype(float))
    for k in range(delay, 50):
        np.testing.assert_allclose(seen[k], true_hist[k + 1 - delay], rtol=1e-6)
    noisy = LeaderFollowerCore(paper_scenario().replace(sensor_noise=0.1), 1)
    noisy.reset(seeds=[0])
    err = []
    for _ in range(1500):
        noisy.step(np.zeros((1, 2, 2)))
        err.append(noisy.obs[0, :, :2].astype(float) - noisy.state[0, :, :2])
    err = np.array(err)
    assert abs(err.mean()) < 0.01 and abs(err.std() - 0.1) < 0.005
    assert abs(np.corrcoef(err[:, 0, 0], err[:, 0, 1])[0, 1]) < 0.1  # wheels independent


@pytest.mark.parametrize("bad, message", [
    (np.array([np.nan, 0.0], np.float32), "NaN"),
    (np.array([np.inf, 0.0]), "NaN or inf"),
    (np.zeros(3, np.float32), "shape"),
    (np.zeros(2, np.int64), "dtype"),
    ("go", "must be an array"),
    ([[0.0, 0.0], [0.0]], "must be an array"),
])
def test_bad_actions_raise_and_leave_state(bad, message):
    env = parallel_env()
    env.reset(seed=0)
    good = np.zeros(2, np.float32)
    env.step({"leader": good, "follower_1": good})
    before = (env.core.state.copy(), env.core.obs.copy(), env.core.step_count.copy(), env.core.filt.copy())
    with pytest.raises(ValueError, match=f"^follower_1: .*{message}"):
        env.step({"leader": good, "follower_1": bad})
    after = (env.core.state, env.core.obs, env.core.step_count, env.core.filt)
    for x, y in zip(before, after, strict=True):
        assert np.array_equal(x, y)
    env.step({"leader": good, "follower_1": good})  # still usable


def test_aec_refuses_a_bad_action_at_the_step_of_the_agent_that_acts():
    from envs.leader_follower import raw_env

    env = raw_env()
    env.reset(seed=0)
    assert env.agent_selection == "leader"
    with pytest.raises(ValueError, match="^leader: action contains NaN"):
        env.step(np.array([np.nan, 0.0], np.float32))
    assert env.agent_selection == "leader"  # nothing was buffered: the leader acts again
    good = np.zeros(2, np.float32)
    env.step(good)
    env.step(good)  # the follower's step runs the cycle; no stale NaN surfaces here
    assert env.agent_selection == "leader" and np.isfinite(env.observe("follower_1")).all()


def test_parallel_step_takes_a_dict_only():
    env = parallel_env()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="must be a dict"):
        env.step([np.zeros(2, np.float32)] * 2)


def test_batched_nan_names_the_env_index():
    from envs.sb3_vec_env import LeaderFollowerSB3VecEnv
    from envs.vector_env import LeaderFollowerVectorEnv

    venv = LeaderFollowerVectorEnv(4)
    venv.reset(seed=0)
    actions = np.zeros((4, 4), np.float32)
    actions[2, 1] = np.nan
    with pytest.raises(ValueError, match="env 2 contains NaN"):
        venv.step(actions)
    sb3 = LeaderFollowerSB3VecEnv(4)
    sb3.reset()
    with pytest.raises(ValueError, match="env 2 contains NaN"):
        sb3.step(actions)


def test_unknown_or_missing_agent_is_named():
    env = parallel_env()
    env.reset(seed=0)
    good = np.zeros(2, np.float32)
    with pytest.raises(ValueError, match="follower_9"):
        env.step({"leader": good, "follower_1": good, "follower_9": good})
    with pytest.raises(ValueError, match="follower_1"):
        env.step({"leader": good})
    with pytest.raises(ValueError, match="unknown agent"):
        env.observation_space("nobody")


def test_gym_and_vector_bad_input():
    env = LeaderFollowerEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="NaN"):
        env.step(np.array([0, 0, np.nan, 0], np.float32))
    vec = LeaderFollowerVectorEnv(3)
    vec.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        vec.step(np.zeros((2, 4), np.float32))
    bad = np.zeros((3, 4), np.float32)
    bad[1, 2] = np.nan
    state = vec.core.state.copy()
    with pytest.raises(ValueError, match="NaN"):
        vec.step(bad)
    assert np.array_equal(state, vec.core.state)


def test_step_after_end_raises():
    env = parallel_env(scenario=paper_scenario().truncate(0.05))
    env.reset(seed=0)
    acts = {a: np.zeros(2, np.float32) for a in env.agents}
    for _ in range(5):
        _, _, term, trunc, _ = env.step(acts)
    assert all(trunc.values()) and not any(term.values()) and env.agents == []
    with pytest.raises(RuntimeError, match="reset"):
        env.step(acts)
    genv = LeaderFollowerEnv(paper_scenario().truncate(0.02))
    with pytest.raises(RuntimeError, match="reset"):
        genv.step(np.zeros(4, np.float32))


def test_divergence_terminates_with_reason_and_no_nan():
    blow_up = paper_scenario().replace(events=(Event(0.5, 5.0, ("follower_1",), (), (1e5, -1e5)),))
    env = parallel_env(scenario=blow_up)
    env.reset(seed=0)
    acts = {a: np.zeros(2, np.float32) for a in env.agents}
    for _ in range(200):
        obs, rew, term, trunc, infos = env.step(acts)
        if any(term.values()):
            break
    assert all(term.values()) and not any(trunc.values())
    assert "follower_1 diverged" in env.divergence_reason
    assert all(info["diverged"] == 1.0 and info["diverged"].dtype == np.float32 for info in infos.values())
    assert all(np.all(np.isfinite(o)) for o in obs.values())
    assert all(np.isfinite(r) for r in rew.values())
    assert np.all(np.isfinite(env.core.state)) and np.all(np.abs(env.core.state[0, :, :2]) <= 100.0)


def test_vector_env_autoreset_next_step_and_sb3_same_step():
    short = paper_scenario().truncate(0.03)
    vec = LeaderFollowerVectorEnv(2, short)
    first, _ = vec.reset(seed=0)
    a = np.zeros((2, 4), np.float32)
    for _ in range(3):
        obs, rew, term, trunc, _ = vec.step(a)
    assert trunc.all()
    obs, rew, term, trunc, _ = vec.step(a)  # next-step autoreset
    assert np.array_equal(obs, first) and np.all(rew == 0) and not trunc.any()
    sb3 = LeaderFollowerSB3VecEnv(2, short)
    sb3.seed(0)
    first = sb3.reset()
    for _ in range(3):
        obs, rew, dones, infos = sb3.step(a)
    assert dones.all() and infos[0]["TimeLimit.truncated"]
    assert infos[0]["terminal_observation"].shape == (8 * 2,)
    assert np.array_equal(obs, first)


def test_rgb_render_draws_the_plane():
    env = parallel_env(render_mode="rgb_array")
    env.reset(seed=0)
    acts = {a: np.zeros(2, np.float32) for a in env.agents}
    for _ in range(50):
        env.step(acts)
    img = env.render()
    assert img.ndim == 3 and img.shape[2] == 3 and img.dtype == np.uint8
    assert img.std() > 5  # something is drawn
    env.close()


def test_ground_truth_lumped_is_mean_of_omega_dot_minus_An_tau():
    env = LeaderFollowerEnv()
    env.reset(seed=0)
    a = np.array([0.1, -0.05, 0.02, 0.0], np.float32)
    w0 = env.core.state[0, :, :2].copy()
    _, _, _, _, info = env.step(a)
    w1 = env.core.state[0, :, :2]
    from envs.dynamics import input_matrix

    An = input_matrix(paper_scenario().params)
    tau = a.reshape(2, 2).astype(float) * 0.05
    expect = (w1 - w0) / 0.01 - tau @ An.T
    np.testing.assert_allclose(info["truth"]["leader"]["lumped"], expect[0], rtol=1e-12)
    np.testing.assert_allclose(info["truth"]["follower_1"]["lumped"], expect[1], rtol=1e-12)


def test_gym_view_renders_too():
    env = LeaderFollowerEnv(render_mode="rgb_array")
    env.reset(seed=0)
    for _ in range(20):
        env.step(np.zeros(4, np.float32))
    img = env.render()
    assert img.shape[2] == 3 and img.std() > 5
    assert LeaderFollowerEnv().render() is None
    env.close()


def test_the_named_fields_are_what_the_kernel_writes():
    from envs.fields import OBS, TRUTH
    from envs.reference import wheel_reference

    scenario = paper_scenario().replace(followers=2, sensor_noise=0.0)
    core = LeaderFollowerCore(scenario, 1)
    core.reset(seeds=[0])
    rng = np.random.default_rng(0)
    for _ in range(25):
        core.step(rng.uniform(-0.2, 0.2, (1, 3, 2)))
    t = core.time[0]
    truth, obs, state = core.truth[0], core.obs[0], core.state[0]
    curve = np.array(wheel_reference(t, core.curve[0], core.curve[0, 10], core.curve[0, 11])[:2])
    np.testing.assert_allclose(truth[0, TRUTH.target], curve, rtol=1e-12)  # the leader tracks the curve
    np.testing.assert_array_equal(truth[1:, TRUTH.target], state[:-1, 0:2])  # a follower the robot ahead
    np.testing.assert_allclose(truth[:, TRUTH.curve], np.broadcast_to(curve, (3, 2)), rtol=1e-12)
    np.testing.assert_array_equal(truth[:, TRUTH.omega], state[:, 0:2])
    np.testing.assert_array_equal(truth[:, TRUTH.pose], state[:, 2:5])
    np.testing.assert_array_equal(obs[:, OBS.omega], state[:, 0:2].astype(np.float32))  # no noise, no delay
    np.testing.assert_allclose(obs[0, OBS.ref], curve, rtol=1e-6)
    err = state[:, 0:2] - truth[:, TRUTH.target]
    effort = 1e-3 * np.sum(obs[:, OBS.last_action].astype(float) ** 2, axis=-1)
    np.testing.assert_allclose(core.reward[0], -np.sum(err ** 2, axis=-1) - effort, rtol=1e-5)


def test_the_scalar_end_flags_follow_the_array_rule():
    scenarios = [paper_scenario().truncate(d) for d in (0.05, 0.1, 0.2)]
    wild = np.ones((3, 2, 2))
    wild[1] = [[1.0, -1.0], [1.0, -1.0]]  # spins episode 1 up until it diverges (low omega_max below)
    core = LeaderFollowerCore([s.replace(omega_max=12.0) for s in scenarios], 3)
    core.reset(seeds=[0, 1, 2])
    seen = set()
    for _ in range(20):
        flags = [core.ended(b) for b in range(3)]
        assert flags == list(zip(core.terminated.tolist(), core.truncated.tolist(), strict=True))
        seen.update(flags)
        live = ~(core.terminated | core.truncated)
        core.step(np.where(live[:, None, None], wild * (np.arange(3) == 1)[:, None, None], 0.0))
    assert {(True, False), (False, True)} <= seen  # both kinds of end were checked
