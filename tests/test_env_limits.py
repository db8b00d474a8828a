"""The envs refuse what they cannot do in one line: a batch too large, a bool size, the wrong order of calls.

Issue 34, item 7 and its minor list: ``num_envs=10**9`` ran 200 s in a Python loop before an out-of-memory
traceback; ``num_envs=True`` was a batch of one; the vector env stepped before ``reset`` returned zeros;
every env stepped after ``close``; the PettingZoo env's ``render`` before ``reset`` was an IndexError.
"""

import time

import gymnasium as gym
import numpy as np
import pytest

import envs  # noqa: F401 - registers LeaderFollower-v0
from envs.core import LeaderFollowerCore
from envs.memory import MEMORY_BUDGET, check_batch, core_bytes
from envs.scenarios import paper_scenario


def test_a_huge_batch_is_refused_at_once_naming_its_size():
    started = time.perf_counter()
    with pytest.raises(ValueError, match=r"num_envs=1,000,000,000: .* GiB .* at most [\d,]+ such episodes"):
        gym.make_vec("LeaderFollower-v0", num_envs=10**9, vectorization_mode="vector_entry_point")
    assert time.perf_counter() - started < 5.0
    with pytest.raises(ValueError, match="num_envs=10,000,000"):
        LeaderFollowerCore(lambda rng: paper_scenario(), 10**7)  # a sampler: refused before sampling the rest
    most = MEMORY_BUDGET // (core_bytes(paper_scenario()) + 16)
    check_batch(paper_scenario(), most)  # the largest batch that fits is accepted
    with pytest.raises(ValueError):
        check_batch(paper_scenario(), most + 1)


@pytest.mark.parametrize("size", [True, False, 0, -1, 2.0, "2"])
def test_num_envs_must_be_a_positive_integer(size):
    with pytest.raises(ValueError, match="num_envs must be a positive integer"):
        LeaderFollowerCore(paper_scenario(), size)


def _zeros(env):
    return np.zeros(env.action_space.shape, np.float32)


def test_the_vector_env_refuses_step_before_reset_and_after_close():
    env = gym.make_vec("LeaderFollower-v0", num_envs=2, vectorization_mode="vector_entry_point")
    with pytest.raises(RuntimeError, match=r"step\(\) called before reset\(\)"):
        env.step(_zeros(env))
    env.reset(seed=0)
    env.step(_zeros(env))
    env.close()
    with pytest.raises(RuntimeError, match=r"after close\(\)"):
        env.step(_zeros(env))
    with pytest.raises(RuntimeError, match=r"after close\(\)"):
        env.reset(seed=0)


def test_the_single_envs_refuse_step_after_close_and_render_before_reset():
    from envs.gym_env import LeaderFollowerEnv
    from envs.leader_follower import parallel_env

    env = LeaderFollowerEnv()
    env.reset(seed=0)
    env.step(_zeros(env))
    env.close()
    with pytest.raises(RuntimeError, match=r"step\(\) called after close\(\)"):
        env.step(_zeros(env))
    par = parallel_env()
    par.reset(seed=0)
    par.close()
    with pytest.raises(RuntimeError, match=r"step\(\) called after close\(\)"):
        par.step({a: np.zeros(2, np.float32) for a in par.possible_agents})
    drawn = parallel_env(render_mode="rgb_array")
    with pytest.raises(RuntimeError, match=r"render\(\) called before reset\(\)"):
        drawn.render()
    drawn.close()
    single = LeaderFollowerEnv(render_mode="rgb_array")
    with pytest.raises(RuntimeError, match=r"render\(\) called before reset\(\)"):
        single.render()
    single.close()


def test_gym_make_keeps_the_documented_runtime_error():
    env = gym.make("LeaderFollower-v0")
    with pytest.raises(RuntimeError, match=r"step\(\) called on a finished episode \(or before reset\(\)\)"):
        env.step(_zeros(env))
    drawn = gym.make("LeaderFollower-v0", render_mode="rgb_array")
    with pytest.raises(RuntimeError, match=r"render\(\) called before reset\(\)"):
        drawn.render()
    env.reset(seed=0)
    env.step(_zeros(env))


def test_complex_actions_are_refused_without_a_warning():
    import warnings

    env = gym.make_vec("LeaderFollower-v0", num_envs=2, vectorization_mode="vector_entry_point")
    env.reset(seed=0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(ValueError, match="floating dtype, got complex128"):
            env.step(np.zeros(env.action_space.shape) + 1j)


def test_one_scenario_for_many_episodes_is_packed_once_and_copied_bit_for_bit():
    import dataclasses

    scenario = paper_scenario()
    shared = LeaderFollowerCore(scenario, 3)
    apart = LeaderFollowerCore([dataclasses.replace(scenario) for _ in range(3)], 3)  # three objects: packed each
    for core in (shared, apart):
        core.reset(seeds=[5, 6, 7])
    for name in ("base", "events", "curve", "config", "num_steps", "key", "state", "obs", "truth"):
        np.testing.assert_array_equal(getattr(shared, name), getattr(apart, name), err_msg=name)
    shared.reset(indices=[1], seeds=[9])
    apart.reset(indices=[1], seeds=[9])
    np.testing.assert_array_equal(shared.obs, apart.obs)
