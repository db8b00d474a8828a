"""The batched PPO trainer (``train.py --trainer batched``): its rollouts are the SB3 path's, it learns, it is
deterministic for a seed, a killed run resumes, and its model loads through the verified path."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch

pytest.importorskip("rsl_rl")

from agents.batched_env import BatchedAgentEnv  # noqa: E402
from agents.batched_trainer import bootstrapped, train_batched  # noqa: E402
from agents.train_config import TrainConfig  # noqa: E402
from agents.vec_env import AgentVecEnv  # noqa: E402
from envs.scenarios import paper_scenario  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = {"observation": "tracking", "action": "accel", "reward": "log"}
GAMMA = 0.98


def _value(obs: np.ndarray) -> np.ndarray:
    """A fixed critic for the bootstrap: any function of the observation will do."""
    return 0.1 * np.tanh(obs).sum(axis=-1)


@pytest.mark.parametrize("residual", [None, "pid"])
def test_rollouts_equal_the_sb3_path_for_the_same_actions(residual: str | None) -> None:
    """The same observations, rewards, dones and truncation bootstrap as VecNormalize(AgentVecEnv) + SB3's rule."""
    from stable_baselines3.common.vec_env import VecNormalize

    scenario = paper_scenario().replace(events=(), duration=0.05)  # 5 steps: two time-outs in 12 steps
    make = lambda: AgentVecEnv(3, scenario, "shared", residual=residual, seed=4, interface=SHIPPED)  # noqa: E731
    sb3: Any = VecNormalize(make(), gamma=GAMMA, norm_obs=True, norm_reward=True)
    ours = BatchedAgentEnv(make(), {"norm_obs": True, "norm_reward": True}, GAMMA)
    np.testing.assert_allclose(ours.get_observations()["policy"].numpy(), sb3.reset(), rtol=0, atol=1e-6)
    rng = np.random.default_rng(0)
    ended = 0
    for _ in range(12):
        actions = rng.uniform(-1.3, 1.3, (sb3.num_envs, 2)).astype(np.float32)  # some outside [-1, 1]: clipped
        obs, rew, dones, infos = sb3.step(actions)
        # SB3's collect_rollouts: a truncated slot's reward gets γ V(its normalized terminal observation)
        for i, done in enumerate(dones):
            if done and infos[i].get("TimeLimit.truncated", False):
                rew[i] += GAMMA * _value(infos[i]["terminal_observation"])
        o, r, d, extras = ours.step(torch.from_numpy(actions))
        r = bootstrapped(r, extras, lambda x: torch.from_numpy(_value(x.numpy())), GAMMA)
        np.testing.assert_allclose(o["policy"].numpy(), obs, rtol=0, atol=1e-6)
        np.testing.assert_allclose(r.numpy(), rew, rtol=1e-5, atol=1e-6)
        np.testing.assert_array_equal(d.numpy(), dones)
        truncated = np.array([info.get("TimeLimit.truncated", False) for info in infos])
        np.testing.assert_array_equal(extras["time_outs"].numpy().astype(bool), truncated)
        ended += int(dones.sum())
    assert ended == 2 * sb3.num_envs  # both time-outs were compared
    np.testing.assert_allclose(ours.normalizer.obs_rms.var, sb3.obs_rms.var, rtol=1e-6)
    np.testing.assert_allclose(ours.normalizer.ret_rms.var, sb3.ret_rms.var, rtol=1e-6)


def test_a_diverged_slot_is_not_bootstrapped() -> None:
    """Only time-outs get γ V(terminal): a terminated slot's return ends with its reward."""
    reward = torch.tensor([1.0, 2.0, 3.0])
    extras = {"terminal_obs": torch.ones(3, 4), "time_outs": torch.tensor([0.0, 1.0, 0.0])}
    out = bootstrapped(reward, extras, lambda x: torch.full((len(x),), 10.0), 0.5)
    assert out.tolist() == [1.0, 7.0, 3.0]
    assert bootstrapped(reward, {"terminal_obs": None, "time_outs": torch.zeros(3)}, None, 0.5) is reward


def _config(tmp_path: Path, name: str, **kw: object) -> TrainConfig:
    base = dict(interface=SHIPPED, n_envs=32, timesteps=8192, eval_freq=0, checkpoint_freq=0, out=tmp_path,
                name=name, tensorboard=False, progress_bar=False, print_validation=False, trainer="batched",
                hyperparams={"num_steps_per_env": 64, "num_mini_batches": 2, "num_learning_epochs": 2})
    base.update(kw)
    return TrainConfig(**base)  # type: ignore[arg-type]


def _weights(run: Path) -> dict[str, np.ndarray]:
    from stable_baselines3 import PPO

    model = PPO.load(run / "model.zip", device="cpu")
    return {k: v.numpy().copy() for k, v in model.policy.state_dict().items()}


def test_deterministic_for_a_seed(tmp_path: Path) -> None:
    """Two runs from one seed end with the same weights and statistics; another seed does not."""
    runs = [train_batched(_config(tmp_path, f"r{i}", seed=s)) for i, s in enumerate((3, 3, 4))]
    a, b, c = (_weights(r) for r in runs)
    assert all(np.array_equal(a[k], b[k]) for k in a)
    assert not all(np.array_equal(a[k], c[k]) for k in a)
    assert (runs[0] / "vecnormalize.json").read_bytes() == (runs[1] / "vecnormalize.json").read_bytes()


@pytest.mark.slow  # end to end, seconds long: the slow tier (.ci/run runs it)
def test_a_short_run_learns_and_scores_through_the_verified_path(tmp_path: Path) -> None:
    """Validation improves over a short run, and ``ppo:RUN`` loads the model by its hashes and acts with it."""
    from controllers.base import ControlContext
    from policies import make

    run = train_batched(_config(tmp_path, "learn", n_envs=64, timesteps=131072, eval_freq=65536, eval_episodes=2,
                                hyperparams={"num_steps_per_env": 16}))
    history = json.loads((run / "validation.json").read_text())
    assert [h["timesteps"] for h in history] == [0, 65536, 131072]
    first, last = history[0], history[-1]
    assert (last["failure_rate"], last["score"]) < (first["failure_rate"], first["score"])
    meta = json.loads((run / "meta.json").read_text())
    assert meta["status"] == "done" and meta["config"]["trainer"] == "batched"
    assert set(meta["sha256"]) >= {"model.zip", "vecnormalize.json", "best_model.zip", "best_vecnormalize.json"}
    policy = make(f"ppo:{run}", ControlContext())
    obs = np.zeros((2, 3, 8))
    policy.reset()
    assert np.isfinite(policy.act(obs)).all()


@pytest.mark.slow  # end to end, seconds long: the slow tier (.ci/run runs it)
def test_a_killed_run_resumes_to_its_length(tmp_path: Path) -> None:
    """Killed after its first checkpoint, ``--resume`` continues from it to the full number of steps."""
    args = ["--trainer", "batched", "--interface", "observation=tracking", "action=accel", "reward=log",
            "--n-envs", "32", "--timesteps", "12288", "--checkpoint-freq", "4096", "--eval-freq", "0",
            "--hyperparams", "num_steps_per_env=64", "num_mini_batches=2", "num_learning_epochs=1",
            "--out", str(tmp_path), "--name", "killed", "--no-progress", "--no-tensorboard"]
    env = {"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin", "NUMBA_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}
    killed = subprocess.run([sys.executable, str(ROOT / "tests" / "kill_hook.py"),
                             "agents.batched_trainer:_save_checkpoint", "1", str(ROOT / "train.py"), *args],
                            cwd=tmp_path, env=env, capture_output=True, text=True)
    assert killed.returncode == 137, killed.stderr[-2000:]
    run = tmp_path / "killed"
    assert json.loads((run / "meta.json").read_text())["status"] == "training"
    done = subprocess.run([sys.executable, str(ROOT / "train.py"), "--resume", str(run), "--no-progress"],
                          cwd=tmp_path, env=env, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-2000:]
    meta = json.loads((run / "meta.json").read_text())
    assert meta["status"] == "done" and meta["steps_done"] == 12288 and meta["resumed_from"] == [4096]


def test_staggered_first_episodes_end_early_as_time_outs_then_run_whole() -> None:
    """With a stagger seed each episode's first run ends at its drawn step (a time-out); later runs are whole."""
    scenario = paper_scenario().replace(events=(), duration=0.08)  # 8 control steps
    env = BatchedAgentEnv(AgentVecEnv(6, scenario, "shared", seed=1, interface=SHIPPED), None, GAMMA, stagger_seed=5)
    assert env._first_cut is not None
    cuts = env._first_cut.copy()
    assert len(set(cuts.tolist())) > 1 and cuts.min() >= 1 and cuts.max() <= 8
    env.get_observations()
    ends: list[list[int]] = [[] for _ in range(6)]
    for t in range(1, 25):
        _, _, dones, extras = env.step(torch.zeros(12, 2))
        episode_done = dones.numpy().reshape(6, 2)[:, 0]
        assert np.array_equal(extras["time_outs"].numpy().reshape(6, 2)[:, 0].astype(bool), episode_done)
        for b in np.flatnonzero(episode_done):
            ends[b].append(t)
    for b in range(6):
        assert ends[b][0] == cuts[b]  # the first run: cut at its drawn step
        assert np.all(np.diff(ends[b]) == 8)  # then whole episodes


def test_the_export_is_the_trained_actor_and_critic() -> None:
    """The exported SB3 PPO's deterministic action, value and log σ are the rsl_rl actor's mean, critic and σ."""
    from tensordict import TensorDict

    from agents.batched_export import export_sb3
    from agents.batched_trainer import Learner, load_batched_hyperparams

    hp = load_batched_hyperparams({"num_steps_per_env": 4})
    env = BatchedAgentEnv(AgentVecEnv(4, paper_scenario(), "shared", seed=0, interface=SHIPPED), {}, GAMMA)
    learner = Learner(env, hp, zero_init=False)
    learner.rollout()
    learner.update()  # weights away from their initialization
    dim = env.normalizer.obs_rms.mean.shape[0]
    model, vn = export_sb3(learner.actor, learner.critic, env.normalizer, hp["net_arch"], hp["activation"], dim,
                           GAMMA)
    x = torch.randn(16, dim)
    td = TensorDict({"policy": x}, batch_size=[16])
    with torch.no_grad():
        mean = learner.actor(td)
        value = learner.critic(td).squeeze(-1)
        actions, values, _ = model.policy.forward(x, deterministic=True)
    np.testing.assert_allclose(actions.numpy(), mean.numpy(), rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(values.squeeze(-1).numpy(), value.numpy(), rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(model.policy.log_std.detach().numpy(),
                               learner.actor.distribution.log_std_param.detach().numpy())
    np.testing.assert_array_equal(vn.obs_rms.var, env.normalizer.obs_rms.var)
    assert not vn.training


def test_validating_does_not_change_what_is_trained(tmp_path: Path) -> None:
    """The export behind each validation leaves torch's generator as it was: the same weights with or without it."""
    quiet = train_batched(_config(tmp_path, "quiet", seed=2))
    validated = train_batched(_config(tmp_path, "validated", seed=2, eval_freq=4096, eval_episodes=1))
    a, b = _weights(quiet), _weights(validated)
    assert all(np.array_equal(a[k], b[k]) for k in a)
