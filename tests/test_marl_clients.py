"""The multi-agent clients users plug the PettingZoo env into: TorchRL, SuperSuit + SB3, RLlib, PettingZoo's tests.

Each client's tests skip cleanly when it is not installed (``pip install -c constraints.txt '.[marl]'``).
"""


import importlib
from pathlib import Path

import numpy as np
import pytest
from pettingzoo.test import max_cycles_test

from envs import leader_follower
from envs.leader_follower import parallel_env
from envs.scenarios import Event, paper_scenario

pytestmark = [pytest.mark.filterwarnings("ignore:We recommend agents to be named"),
              pytest.mark.filterwarnings("ignore:PettingZoo in TorchRL is tested using version"),
              pytest.mark.filterwarnings("ignore:The `render_mode` attribute is not defined")]

LEARNABLE = {"observation": "tracking", "action": "accel", "reward": "log"}


def blow_up(followers: int = 1, duration: float = 1.0, noise: bool = False):
    """A short scenario whose follower_1 diverges at 0.5 s (a huge disturbance), with noise and delay if asked."""
    sc = paper_scenario().replace(followers=followers, events=(Event(0.5, 5.0, ("follower_1",), (), (1e5, -1e5)),))
    if noise:
        sc = sc.replace(sensor_noise=0.02, measurement_delay=2)
    return sc.truncate(duration)


def rollout_infos(env, steps: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    _, infos = env.reset(seed=seed)
    seen = [infos]
    for _ in range(steps):
        acts = {a: rng.uniform(-1, 1, 2).astype(np.float32) for a in env.agents}
        _, _, term, trunc, infos = env.step(acts)
        seen.append(infos)
        if all(term.values()) or all(trunc.values()):
            _, infos = env.reset()
            seen.append(infos)
    return seen


# --- the infos contract --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("mode", ["full", "minimal"])
def test_infos_have_the_same_keys_shapes_and_float32_at_reset_and_every_step(mode):
    env = parallel_env(scenario=blow_up(3), infos=mode)
    seen = rollout_infos(env, 120)
    first = seen[0]["leader"]
    layout = {k: np.shape(v) for k, v in first.items()}
    assert ("omega" in layout) == (mode == "full") and {"diverged", "TimeLimit.truncated"} <= layout.keys()
    for infos in seen:
        assert infos.keys() == set(env.possible_agents)
        for info in infos.values():
            assert {k: np.shape(v) for k, v in info.items()} == layout
            assert all(np.asarray(v).dtype == np.float32 for v in info.values())
    diverged = [infos["leader"]["diverged"] for infos in seen]
    assert diverged[0] == 0.0 and 1.0 in diverged and set(diverged) == {0.0, 1.0}


@pytest.mark.parametrize("mode", ["full", "minimal"])
def test_info_shapes_is_the_contract_of_both_tasks(mode):
    from envs.agent_infos import info_shapes

    for scenario in ("paper", "formation"):
        env = parallel_env(scenario=scenario, infos=mode)
        for infos in rollout_infos(env, 5):
            assert all({k: np.shape(v) for k, v in info.items()} == info_shapes(env.core, mode)
                       for info in infos.values())
        assert ("formation" in info_shapes(env.core, mode)) == (scenario == "formation" and mode == "full")


def test_diverged_is_numeric_and_the_reason_is_an_attribute():
    env = parallel_env(scenario=blow_up(1))
    env.reset(seed=0)
    assert env.divergence_reason == ""
    for _ in range(100):
        _, _, term, _, infos = env.step({a: np.zeros(2, np.float32) for a in env.agents})
        if all(term.values()):
            break
    assert all(term.values()) and all(info["diverged"] == 1.0 for info in infos.values())
    assert "follower_1 diverged at t = " in env.divergence_reason
    _, infos = env.reset()
    assert env.divergence_reason == "" and infos["leader"]["diverged"] == 0.0


def test_minimal_infos_leave_reward_and_observation_unchanged():
    runs = []
    for mode in ("full", "minimal"):
        env = parallel_env(scenario=blow_up(2, noise=True), infos=mode)
        obs, _ = env.reset(seed=3)
        rows = [obs]
        for _ in range(30):
            o, r, _, _, _ = env.step({a: np.full(2, 0.3, np.float32) for a in env.agents})
            rows.append((o, r))
        runs.append(rows)
    assert str(runs[0]) == str(runs[1])


@pytest.mark.parametrize("bad", [0, -3, 2.5, True, "10"])
def test_max_cycles_must_be_a_positive_integer(bad):
    with pytest.raises(ValueError, match="max_cycles must be a positive integer"):
        parallel_env(max_cycles=bad)


def test_infos_option_is_checked():
    with pytest.raises(ValueError, match=r"infos must be one of \['full', 'minimal'\], got 'none'"):
        parallel_env(infos="none")


# --- truncation: max_cycles and TimeLimit.truncated ---------------------------------------------------------------


def test_pettingzoo_max_cycles_test():
    max_cycles_test(leader_follower)


@pytest.mark.parametrize("mode", ["full", "minimal"])
def test_every_pettingzoo_test_passes_with_the_new_options(mode, monkeypatch):
    from pettingzoo.test import api_test, parallel_api_test, parallel_seed_test, render_test, seed_test

    monkeypatch.setenv("MPLBACKEND", "Agg")
    noisy = paper_scenario().replace(followers=2, sensor_noise=0.02, measurement_delay=2)
    parallel_api_test(parallel_env(scenario=noisy, infos=mode, max_cycles=120), num_cycles=150)
    api_test(leader_follower.raw_env(scenario=noisy, infos=mode, max_cycles=30), num_cycles=40)
    parallel_seed_test(lambda: parallel_env(scenario=noisy, infos=mode, max_cycles=60), num_cycles=80)
    seed_test(lambda: leader_follower.raw_env(scenario=noisy, infos=mode, max_cycles=20), num_cycles=30)
    render_test(lambda render_mode=None: leader_follower.raw_env(scenario=noisy.truncate(1.0), infos=mode,
                                                                 render_mode=render_mode))


def test_max_cycles_truncates_and_sets_timelimit_truncated_until_the_next_step():
    env = parallel_env(followers=2, max_cycles=7)
    _, infos = env.reset(seed=0)
    assert infos["leader"]["TimeLimit.truncated"] == 0.0
    for k in range(7):
        _, _, term, trunc, infos = env.step({a: np.zeros(2, np.float32) for a in env.agents})
        assert all(trunc.values()) == (k == 6) and not any(term.values())
        assert all(info["TimeLimit.truncated"] == float(k == 6) for info in infos.values())
    assert env.agents == []
    _, infos = env.reset()  # a reset keeps the flag (SuperSuit merges the reset's infos over the final step's)
    assert infos["leader"]["TimeLimit.truncated"] == 1.0
    _, _, _, _, infos = env.step({a: np.zeros(2, np.float32) for a in env.agents})
    assert infos["leader"]["TimeLimit.truncated"] == 0.0


def test_max_cycles_longer_than_the_duration_truncates_at_the_duration():
    env = parallel_env(scenario=paper_scenario().truncate(0.05), max_cycles=1000)
    env.reset(seed=0)
    for _ in range(5):
        _, _, _, trunc, infos = env.step({a: np.zeros(2, np.float32) for a in env.agents})
    assert all(trunc.values()) and infos["leader"]["TimeLimit.truncated"] == 1.0


def test_divergence_is_not_a_truncation():
    env = parallel_env(scenario=blow_up(1))
    env.reset(seed=0)
    for _ in range(100):
        _, _, term, trunc, infos = env.step({a: np.zeros(2, np.float32) for a in env.agents})
        if all(term.values()):
            break
    assert not any(trunc.values()) and infos["leader"]["TimeLimit.truncated"] == 0.0


# --- TorchRL --------------------------------------------------------------------------------------------------------

GROUP_MAPS = {"default": None, "custom": "leader_followers", "all": "all_in_one"}


def torchrl_env(followers: int, group_map: str, noise: bool, duration: float = 1.0, **kwargs):
    from torchrl.envs.libs.pettingzoo import PettingZooWrapper
    from torchrl.envs.utils import MarlGroupMapType

    names = [f"follower_{i}" for i in range(1, followers + 1)]
    groups = {"default": None, "custom": {"leader": ["leader"], "followers": names},
              "all": MarlGroupMapType.ALL_IN_ONE_GROUP}[group_map]
    return PettingZooWrapper(parallel_env(scenario=blow_up(followers, duration, noise), **kwargs), group_map=groups,
                             seed=0)


@pytest.mark.parametrize("followers", [1, 3])
@pytest.mark.parametrize("group_map", ["default", "custom", "all"])
@pytest.mark.parametrize("noise", [False, True])
def test_torchrl_check_env_specs_and_a_rollout_through_divergence(followers, group_map, noise):
    pytest.importorskip("torchrl")
    from torchrl.envs.utils import check_env_specs

    env = torchrl_env(followers, group_map, noise)
    check_env_specs(env)
    td = env.rollout(120, break_when_any_done=False)  # diverges at 0.5 s (step 50), resets, diverges again
    group = next(iter(env.group_map))
    diverged = td["next", group, "info", "diverged"]
    assert diverged.dtype.is_floating_point and diverged.max() == 1.0 and td["next", "done"].sum() >= 2
    assert td["next", group, "observation"].isfinite().all() and td["next", group, "reward"].isfinite().all()


@pytest.mark.slow
@pytest.mark.parametrize(("followers", "group_map", "noise"),  # every pair of the three factors' levels (L4 array)
                         [(1, "default", False), (1, "custom", True), (3, "default", True), (3, "custom", False)])
def test_torchrl_10000_step_random_rollout(followers, group_map, noise):
    pytest.importorskip("torchrl")
    env = torchrl_env(followers, group_map, noise, duration=3.0)
    td = env.rollout(10_000, break_when_any_done=False)
    assert td.batch_size[0] == 10_000 and td["next", "done"].sum() >= 10_000 // 300
    group = next(iter(env.group_map))
    assert td["next", group, "observation"].isfinite().all() and td["next", group, "reward"].isfinite().all()


def test_torchrl_minimal_infos_give_two_info_keys():
    pytest.importorskip("torchrl")
    env = torchrl_env(1, "default", False, infos="minimal")
    assert set(env.observation_spec["leader", "info"].keys()) == {"diverged", "TimeLimit.truncated"}


# --- SuperSuit + SB3 ------------------------------------------------------------------------------------------------


def supersuit_vec_env(followers: int = 2, duration: float = 0.05, **kwargs):
    ss = pytest.importorskip("supersuit")
    env = ss.pettingzoo_env_to_vec_env_v1(parallel_env(scenario=paper_scenario().replace(followers=followers)
                                                       .truncate(duration), **kwargs))
    return ss.concat_vec_envs_v1(env, 4, num_cpus=1, base_class="stable_baselines3")


def test_supersuit_recipe_marks_the_time_limit_so_sb3_bootstraps():
    venv = supersuit_vec_env(interface=LEARNABLE)
    venv.reset()
    assert venv.num_envs == 4 * 3
    for k in range(5):  # 0.05 s = 5 control steps
        _, _, dones, infos = venv.step(np.zeros((venv.num_envs, 2), np.float32))
        assert dones.all() == (k == 4)
    # SB3's rule (OnPolicyAlgorithm.collect_rollouts): bootstrap where done, terminal_observation and truncated
    assert all(info.get("terminal_observation") is not None and info.get("TimeLimit.truncated", False)
               for info in infos)
    _, _, dones, infos = venv.step(np.zeros((venv.num_envs, 2), np.float32))
    assert not dones.any() and not any(info["TimeLimit.truncated"] for info in infos)


def test_supersuit_recipe_does_not_mark_a_divergence_as_truncated():
    ss = pytest.importorskip("supersuit")
    env = ss.pettingzoo_env_to_vec_env_v1(parallel_env(scenario=blow_up(1)))
    venv = ss.concat_vec_envs_v1(env, 2, num_cpus=1, base_class="stable_baselines3")
    venv.reset()
    for _ in range(100):
        _, _, dones, infos = venv.step(np.zeros((venv.num_envs, 2), np.float32))
        if dones.all():
            break
    assert dones.all() and not any(info.get("TimeLimit.truncated", False) for info in infos)


def test_sb3_ppo_learns_through_the_supersuit_recipe():
    from stable_baselines3 import PPO

    venv = supersuit_vec_env(duration=0.1, interface=LEARNABLE)
    model = PPO("MlpPolicy", venv, n_steps=16, batch_size=64, n_epochs=1, verbose=0)
    model.learn(2 * 16 * venv.num_envs)
    assert model.num_timesteps == 2 * 16 * venv.num_envs


# --- the examples: each trains for a few iterations, writes policy.pt, which lf-evaluate scores -------------------

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def example(name: str):
    import sys

    if str(EXAMPLES) not in sys.path:
        sys.path.insert(0, str(EXAMPLES))
    return importlib.import_module(name)


def test_the_adapter_acts_as_the_trained_sb3_model_in_its_training_env(tmp_path):
    pytest.importorskip("supersuit")
    from stable_baselines3 import PPO

    ss_example, marl = example("supersuit_ppo"), example("marl_policy")
    path = ss_example.train(ss_example.parse(["--minutes", "0.01", "--n-envs", "2", "--n-steps", "16",
                                              "--out", str(tmp_path)]))
    model = PPO.load(tmp_path / "model.zip", device="cpu")
    policy = marl.MarlPolicy(None, path)
    norm = policy.obs_norm
    env = parallel_env(scenario=paper_scenario().truncate(0.5), interface=ss_example.LEARNABLE)
    obs, _ = env.reset(seed=1)
    for _ in range(40):
        x = np.stack([obs[a] for a in env.possible_agents]).astype(float)
        x = np.clip((x - norm["mean"]) / np.sqrt(norm["var"] + norm["epsilon"]), -norm["clip"], norm["clip"])
        u, _ = model.predict(x.astype(np.float32), deterministic=True)
        policy.act(env.core.obs)
        np.testing.assert_allclose(policy.io.previous[0], np.clip(u, -1, 1), atol=1e-5)
        obs, *_ = env.step(dict(zip(env.possible_agents, np.clip(u, -1, 1).astype(np.float32), strict=True)))


def lf_evaluate(runs: Path, policies: str):
    import os
    import subprocess
    import sys

    env = {**os.environ, "PYTHONPATH": str(EXAMPLES), "LF_MARL_RUNS": str(runs)}
    return subprocess.run([str(Path(sys.executable).with_name("lf-evaluate")), "--policy", policies, "--scenario",
                           "paper", "--quiet", "--out", str(runs / "eval")], env=env, capture_output=True, text=True,
                          timeout=300, cwd=runs)


@pytest.mark.slow
def test_supersuit_and_torchrl_examples_train_and_lf_evaluate_scores_them_beside_nominal_fl(tmp_path):
    pytest.importorskip("supersuit")
    pytest.importorskip("torchrl")
    ss_example, trl_example = example("supersuit_ppo"), example("torchrl_mappo")
    ss_example.main(["--minutes", "0.01", "--n-envs", "2", "--n-steps", "16", "--scenario", "paper",
                     "--out", str(tmp_path / "supersuit_ppo")])
    trl_example.main(["--minutes", "0.01", "--frames-per-batch", "100", "--minibatch", "50", "--epochs", "1",
                      "--scenario", "paper", "--out", str(tmp_path / "torchrl_mappo")])
    proc = lf_evaluate(tmp_path, "marl_policy:SuperSuitPPO,marl_policy:TorchRLMAPPO,nominal-fl")
    assert proc.returncode == 0, proc.stderr
    rows = [line for line in proc.stdout.splitlines() if "│" in line]
    for name in ("marl_policy:SuperSuitPPO", "marl_policy:TorchRLMAPPO", "nominal-fl"):
        assert any(name in row and "follower_1" in row for row in rows), proc.stdout


def test_torchrl_example_trains_and_writes_a_policy_per_group(tmp_path):
    pytest.importorskip("torchrl")
    trl_example, marl = example("torchrl_mappo"), example("marl_policy")
    path = trl_example.train(trl_example.parse(["--minutes", "0.01", "--frames-per-batch", "100", "--minibatch", "50",
                                                "--epochs", "1", "--critic", "local", "--scenario", "paper",
                                                "--out", str(tmp_path)]))
    policy = marl.MarlPolicy(None, path)
    assert policy.agents == {"leader": "leader", "follower_1": "followers"} and policy.output == "tanh"
    action = policy.act(np.full((2, 3, 8), 3.0, np.float32))  # a longer chain: follower_2 uses the followers' net
    assert action.shape == (2, 3, 2) and np.all(np.abs(action) <= 1.0)


def test_a_missing_or_foreign_policy_file_is_one_value_error(tmp_path, monkeypatch):
    import policies

    marl = example("marl_policy")
    monkeypatch.setattr(marl.RLlibPPO, "path", tmp_path / "nothing.pt")
    with pytest.raises(ValueError, match="nothing.pt: no such policy file"):
        policies.make("marl_policy:RLlibPPO")
    (tmp_path / "foreign.pt").write_bytes(b"not a torch file")
    with pytest.raises(ValueError, match="foreign.pt: not a policy file"):
        marl.MarlPolicy(None, tmp_path / "foreign.pt")


@pytest.mark.parametrize("share", [True, False])
def test_torchrl_actor_export_is_the_multiagent_mlp(share):
    torch = pytest.importorskip("torch")
    pytest.importorskip("torchrl")
    from torchrl.modules import MultiAgentMLP

    trl_example, marl = example("torchrl_mappo"), example("marl_policy")
    net = MultiAgentMLP(n_agent_inputs=5, n_agent_outputs=4, n_agents=3, centralised=False, share_params=share,
                        depth=2, num_cells=8, activation_class=torch.nn.Tanh)
    x = torch.randn(7, 3, 5)
    with torch.no_grad():
        y = net(x).double().numpy()
    for i in range(3):
        layers = [(layer[0], *(t.numpy() for t in layer[1:])) for layer in trl_example.agent_layers(net, i)]
        np.testing.assert_allclose(marl.forward(layers, x[:, i].double().numpy()), y[:, i], rtol=1e-5, atol=1e-6)


@pytest.mark.slow
def test_rllib_example_trains_one_policy_per_robot_and_lf_evaluate_scores_it(tmp_path):
    pytest.importorskip("ray.rllib")
    rllib_example, marl = example("rllib_ppo"), example("marl_policy")
    path = rllib_example.train(rllib_example.parse(["--minutes", "0.01", "--iterations", "1", "--batch", "400",
                                                    "--minibatch", "200", "--epochs", "1", "--scenario", "paper",
                                                    "--out", str(tmp_path / "rllib_ppo")]))
    assert set(marl.load_policy(path)["nets"]) == {"leader", "follower_1"}
    proc = lf_evaluate(tmp_path, "marl_policy:RLlibPPO,nominal-fl")
    assert proc.returncode == 0 and "marl_policy:RLlibPPO" in proc.stdout, proc.stderr


def test_the_examples_train_with_the_interface_the_env_docstring_names():
    interfaces = [example(name).LEARNABLE for name in ("supersuit_ppo", "torchrl_mappo", "rllib_ppo")]
    assert all(i == LEARNABLE for i in interfaces)
    assert 'interface={"observation": "tracking", "action": "accel", "reward": "log"}' in leader_follower.__doc__
