"""RL agents: short training runs, determinism, resume, the SB3 adapter, shipped models and hashes."""

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

import evaluate
from agents import train_cli
from agents.loading import load_policy, sha256
from agents.runs import read_meta
from agents.training import TrainConfig, resume_config, train
from agents.vec_env import AgentVecEnv
from envs.interface import Interface
from envs.scenarios import load_scenario, paper_scenario
from evaluation.rollout import rollout
from policies.catalog import shipped

ROOT = Path(__file__).resolve().parents[1]
FAST = {"ppo": {"n_steps": 64, "batch_size": 64, "n_epochs": 2},
        "sac": {"learning_starts": 200, "batch_size": 64, "buffer_size": 5000},
        "td3": {"learning_starts": 200, "batch_size": 64, "buffer_size": 5000},
        "recurrentppo": {"n_steps": 64, "batch_size": 64, "n_epochs": 2},
        "tqc": {"learning_starts": 200, "batch_size": 64, "buffer_size": 5000},
        "crossq": {"learning_starts": 200, "batch_size": 64, "buffer_size": 5000}}


def _config(tmp_path, algo, name, **kw):
    base = dict(algo=algo, timesteps=1200, n_envs=2, hyperparams=FAST[algo], out=tmp_path, name=name, eval_freq=0,
                checkpoint_freq=0, progress_bar=False, tensorboard=False, seed=3)
    base.update(kw)
    return TrainConfig(**base)


def _params(run):
    from agents.algorithms import algo_class

    meta = json.loads((run / "meta.json").read_text())
    return algo_class(meta["algo"]).load(str(run / "model.zip"), device="cpu").policy.state_dict()


@pytest.mark.parametrize("algo", ["ppo", "sac", "td3", "recurrentppo", "tqc", "crossq"])
def test_short_training_run_writes_a_complete_run_folder(tmp_path, algo, short_validation):
    run = train(_config(tmp_path, algo, f"{algo}_run", timesteps=600, eval_freq=400, eval_episodes=1))
    meta = json.loads((run / "meta.json").read_text())
    assert meta["status"] == "done" and meta["steps_done"] >= 600 and meta["algo"] == algo
    assert meta["provenance"]["git_commit"] and meta["command"] and meta["wall_time_s"] > 0
    for f in ("model.zip", "vecnormalize.json", "best_model.zip", "validation.json"):
        assert (run / f).is_file(), f
    policy = load_policy(algo, run)
    traj = rollout(policy, [paper_scenario().truncate(1.0)])
    assert traj.omega.shape[2] == 2 and np.isfinite(traj.tau[1:]).all()
    assert meta["interface"] == policy.interface.as_dict()  # scored with the interface it trained with


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_training_is_deterministic(tmp_path, algo):
    a = _params(train(_config(tmp_path, algo, "a", timesteps=600)))  # SAC: 400 gradient steps after its start
    b = _params(train(_config(tmp_path, algo, "b", timesteps=600)))
    assert a.keys() == b.keys()
    for k in a:
        assert torch.equal(a[k], b[k]), k
    c = _params(train(_config(tmp_path, algo, "c", timesteps=600, seed=4)))
    assert any(not torch.equal(a[k], c[k]) for k in a)


@pytest.mark.slow  # a killed training run and its resume, end to end (5.5 s); the default suite keeps its 4 minutes
def test_killed_run_resumes_from_its_checkpoint(tmp_path):
    from kill_hook import KILLED

    from agents.runs import complete_checkpoints, read_meta

    args = ["--algo", "sac", "--timesteps", "1200", "--n-envs", "2", "--checkpoint-freq", "400", "--eval-freq", "0",
            "--no-progress", "--no-tensorboard", "--out", str(tmp_path), "--name", "killed", "--hyperparams",
            "learning_starts=200", "batch_size=64"]
    # killed at step 600 (the 150th call of the checkpoint callback; a call steps 2 envs × 2 followers): after
    # the checkpoint of step 400, before the one of step 800, at that step on any machine
    proc = subprocess.run([sys.executable, str(ROOT / "tests" / "kill_hook.py"),
                           "agents.callbacks:HashedCheckpoints._on_step", "150", str(ROOT / "train.py"), *args],
                          cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, timeout=300)
    assert proc.returncode == KILLED, proc.stderr
    run = tmp_path / "killed"
    assert not (run / "model.zip").exists()  # killed before the end
    killed = read_meta(run)
    step = complete_checkpoints(run, killed)[0]
    assert 0 < step < 1200 and killed["status"] == "training" and killed["wall_time_s"] > 0
    assert step == 400  # its last checkpoint, not the step it died at
    # --resume alone: algorithm, target and configuration come from the run's meta.json
    assert train_cli.main(["--resume", str(run), "--no-progress"]) == 0  # in this process: only the kill needs one
    meta = read_meta(run)
    assert meta["status"] == "done" and meta["steps_done"] >= 1200 and meta["algo"] == "sac"
    assert meta["resumed_from"] == [step] and meta["config"] == killed["config"]
    assert meta["wall_time_s"] > killed["wall_time_s"]  # the killed segment's time is counted


def test_adapter_acts_for_every_robot_in_one_batch(tmp_path):
    run = train(_config(tmp_path, "sac", "adapter"))
    policy = load_policy("sac", run)
    obs = np.random.default_rng(0).normal(5.0, 1.0, size=(7, 3, 8)).astype(np.float32)
    batch = policy.act(obs)
    assert batch.shape == (7, 3, 2) and np.all(np.abs(batch) <= 1.0)
    single = np.concatenate([policy.act(obs[b:b + 1]) for b in range(7)])
    np.testing.assert_allclose(batch, single, rtol=1e-5, atol=1e-6)


def test_residual_policy_is_bounded_around_its_base(tmp_path):
    run = train(_config(tmp_path, "sac", "residual", residual="neurorobust", residual_scale=0.05))
    policy = load_policy("neurorobust+sac", run)
    import controllers

    base = controllers.make("neurorobust")
    scenario = [paper_scenario().truncate(0.5)]
    env_obs = AgentVecEnv(1, scenario[0], "shared").core.obs
    policy.reset()
    base.reset()
    diff = policy.act(env_obs) - base.act(env_obs)
    assert np.all(np.abs(diff) <= 0.05 + 1e-9)


def test_leader_and_follower_modes_are_driven_by_a_controller(tmp_path):
    for agent in ("leader", "follower"):
        run = train(_config(tmp_path, "ppo", f"mode_{agent}", agent=agent))
        meta = json.loads((run / "meta.json").read_text())
        assert meta["agent"] == agent and meta["driver"] == "neurorobust"
        traj = rollout(load_policy("ppo", run), [paper_scenario().truncate(0.5)])
        assert not traj.failed[0]


def test_heldout_is_refused_for_training(tmp_path):
    with pytest.raises(ValueError, match="heldout"):
        train(_config(tmp_path, "ppo", "x", suite="heldout"))


def test_tampered_shipped_model_is_refused(tmp_path):
    run = train(_config(tmp_path, "ppo", "ship"))
    folder = tmp_path / "pretrained" / "fake"
    folder.mkdir(parents=True)
    for f in ("model.zip", "vecnormalize.json"):
        shutil.copy(run / f, folder / f)
    meta = json.loads((run / "meta.json").read_text())
    meta["sha256"] = {f: sha256(folder / f) for f in ("model.zip", "vecnormalize.json")}
    (folder / "meta.json").write_text(json.dumps(meta))
    load_policy("fake", folder)  # hashes match
    with open(folder / "model.zip", "ab") as f:
        f.write(b"tampered")
    with pytest.raises(ValueError, match="sha256"):
        load_policy("fake", folder)
    with pytest.raises(ValueError, match="sha256"):  # the old flag is a no-op: a changed file is never the run's
        load_policy("fake", folder, allow_unverified=True)


def test_evaluate_takes_a_run_folder(tmp_path, capsys):
    run = train(_config(tmp_path, "ppo", "evalme"))
    scen = tmp_path / "short.yaml"
    import yaml

    scen.write_text(yaml.safe_dump(paper_scenario().truncate(1.0, name="short").as_dict()))
    assert evaluate.main(["--policy", f"ppo:{run}", "--scenario", str(scen), "--quiet", "--figures", "none"]) == 0
    assert f"ppo:{run}" in capsys.readouterr().out
    with pytest.raises(SystemExit, match="does not exist"):
        evaluate.main(["--policy", "sac:/no/such/run", "--scenario", str(scen)])


@pytest.mark.parametrize("name", sorted(shipped()))
def test_shipped_models_load_verified_and_run(name):
    meta = shipped()[name]
    # the command that made it: a trained model's, or the distillation's (nominal-fl+dagger, learned by supervision)
    assert set(meta["sha256"]) >= {"model.zip"} and meta["command"].startswith(
        ("python train.py", "python scripts/train_shipped.py", "python experiments/distill_oracle.py"))
    import policies

    assert name in policies.available()
    policy = policies.make(name)
    # a model runs on the task it was trained for (a formation model observes the formation fields)
    scenario = load_scenario("formation") if meta.get("task") == "formation" else paper_scenario()
    traj = rollout(policy, [scenario.truncate(2.0)])
    assert not traj.failed[0], traj.reason[0]


@pytest.mark.slow  # end to end, seconds long: the slow tier (.ci/run runs it)
def test_resume_skips_a_checkpoint_cut_short_by_a_kill(tmp_path):
    config = _config(tmp_path, "sac", "cut", checkpoint_freq=400)
    run = train(config)
    ckpts = sorted((run / "checkpoints").glob("ckpt_*_steps.zip"), key=lambda p: int(p.name.split("_")[1]))
    newest = int(ckpts[-1].name.split("_")[1])
    previous = int(ckpts[-2].name.split("_")[1])
    (run / "checkpoints" / f"ckpt_vecnormalize_{newest}_steps.json").unlink()  # killed before it was written
    (run / "checkpoints" / f"ckpt_replay_buffer_{previous}_steps.pkl").write_bytes(b"cut short")  # half-written
    (run / "model.zip").unlink()
    meta = json.loads((run / "meta.json").read_text())
    meta["status"] = "training"  # as a run killed before its end leaves it
    (run / "meta.json").write_text(json.dumps(meta))
    resumed = train(resume_config(run))
    meta = json.loads((resumed / "meta.json").read_text())
    older = sorted(int(p.name.split("_")[1]) for p in ckpts)[-3]
    assert meta["resumed_from"] == [older] and meta["steps_done"] >= 1200


@pytest.mark.parametrize("base", ["pid", "neurorobust"])
def test_a_residual_with_zero_output_is_its_base_bit_for_bit(base):
    import controllers
    from envs.core import LeaderFollowerCore
    from envs.randomize import sample_scenario

    scenarios = [sample_scenario(s).truncate(0.3) for s in (21, 22)]
    venv = AgentVecEnv(2, scenarios, "shared", residual=base, residual_scale=0.5, seed=7)
    venv.reset()
    core = LeaderFollowerCore(scenarios, 2)
    core.reset(seeds=[7, 8])
    ref = controllers.make(base)
    zeros = np.zeros((venv.num_envs, 2), np.float32)
    for _ in range(70):  # past the end of the 30-step episodes: both restart, rows reset alone
        venv.step(zeros)
        core.step(ref.act(core.obs))
        if core.truncated.any():
            idx = np.flatnonzero(core.truncated)
            core.reset(indices=idx)
            ref.reset(idx)
        np.testing.assert_array_equal(venv.core.obs, core.obs)


@pytest.mark.parametrize("algo", ["ppo", "sac", "td3", "recurrentppo", "tqc", "crossq"])
@pytest.mark.parametrize("base", ["pid", "neurorobust-lp"])
def test_a_new_residual_model_scores_exactly_as_its_base(tmp_path, algo, base):
    """Zero-initialized output layer: the untrained residual's deterministic correction is 0, bit for bit."""
    import controllers
    from agents.policy import SB3Policy
    from agents.training import _new_model, _plan
    from controllers.base import ControlContext

    config = _config(tmp_path, algo, "zero", residual=base, interface={"observation": "tracking", "action": "accel"})
    plan = _plan(config)
    model, env = _new_model(plan, tmp_path / "zero")  # a residual run zeroes its output layer
    scenario = paper_scenario().truncate(0.5)
    context = ControlContext.from_scenario(scenario)
    policy = SB3Policy("r", model, env, "shared", None, controllers.make(base, context), 0.05, context, plan.interface)
    ours = rollout(policy, [scenario])
    theirs = rollout(controllers.make(base, ControlContext.from_scenario(scenario)), [scenario])
    np.testing.assert_array_equal(ours.tau, theirs.tau)
    np.testing.assert_array_equal(ours.omega, theirs.omega)


def test_a_shipped_seed_group_is_one_policy_of_several_models():
    from policies import registry
    from policies.catalog import groups

    several = {name: members for name, members in groups().items() if len(members) > 1}
    assert several  # the shipped learned policies are trained with several seeds
    rows = registry.available(aliases=False)  # what `--policy all` runs: one row per policy
    for name, members in several.items():
        assert registry.members(name) == members and name in rows and not set(members) & set(rows)
        assert "seeds ×" in registry.training_budget(name)
        assert shipped()[members[0]]["interface"]["observation"] == "tracking"  # this round's design, recorded
        assert all(shipped()[m]["kept"] for m in members)  # which checkpoint ships, and its validation score


@pytest.mark.slow  # end to end, seconds long: the slow tier (.ci/run runs it)
def test_a_residual_that_does_not_beat_its_base_on_validation_ships_its_base(tmp_path):
    """Step-0 validation scores the zeroed residual (= its base); a short run cannot beat it by 2 %."""
    import controllers
    from controllers.base import ControlContext

    run = train(_config(tmp_path, "ppo", "keep", residual="pid", eval_freq=400, eval_episodes=2,
                        interface={"observation": "tracking", "action": "accel"}))
    meta = json.loads((run / "meta.json").read_text())
    history = json.loads((run / "validation.json").read_text())
    assert history[0]["timesteps"] == 0 and meta["best"]["timesteps"] == 0 and meta["policy_file"] == "best_model.zip"
    scenario = paper_scenario().truncate(0.5)
    ours = rollout(load_policy("pid+ppo", run, context=ControlContext.from_scenario(scenario)), [scenario])
    base = rollout(controllers.make("pid", ControlContext.from_scenario(scenario)), [scenario])
    np.testing.assert_array_equal(ours.tau, base.tau)


def test_a_residual_policy_fingerprint_names_its_base(monkeypatch):
    """A result cell made over another version of the base controller is not this policy's (cache key)."""
    from controllers import classical

    folder = Path(__file__).resolve().parents[1] / "agents" / "pretrained" / "pid+ppo" / "seed0"
    before = load_policy("pid+ppo", folder).fingerprint
    gains = {**classical.tuned_gains(), "pid": {**classical.tuned_gains()["pid"], "kp": 1.0}}
    monkeypatch.setattr(classical, "tuned_gains", lambda: gains)
    after = load_policy("pid+ppo", folder)
    assert after.base.options["kp"] == 1.0 and after.fingerprint != before


def test_a_zero_residual_under_the_formation_law_is_its_base_bit_for_bit():
    """The law hands its wheel controller float64 references; the residual's base must see them unrounded."""
    import controllers
    import policies
    from controllers.base import ControlContext
    from policies.registry import members

    scenario = load_scenario("formation").truncate(3.0)
    context = ControlContext.from_scenario(scenario)
    untrained = Path(__file__).resolve().parent / "data" / "untrained" / "neurorobust-lp+ppo"  # kept step 0: zero
    base = rollout(controllers.make("formation:neurorobust-lp", context), [scenario])
    ours = rollout(policies.make(members(f"formation:ppo:{untrained}")[0], context), [scenario])
    np.testing.assert_array_equal(ours.tau, base.tau)


def test_final_log_std_puts_the_exploration_noise_on_a_linear_schedule(tmp_path):
    """log σ goes from its start (init_log_std for a residual, else policy_kwargs.log_std_init) to final_log_std
    linearly in timesteps, set before each rollout and not learned; a policy without that parameter is refused."""
    from agents import callbacks

    seen: list[tuple[int, float]] = []
    original = callbacks.LogStdSchedule._set

    def record(self):
        original(self)
        seen.append((self.model.num_timesteps, float(self.model.policy.log_std[0])))
        assert not self.model.policy.log_std.requires_grad

    hp = {**FAST["ppo"], "policy_kwargs": {"net_arch": [16], "log_std_init": -1.0}, "final_log_std": -3.0}
    from unittest import mock

    with mock.patch.object(callbacks.LogStdSchedule, "_set", record):
        run = train(_config(tmp_path, "ppo", "sched", timesteps=512, hyperparams=hp))
    assert [t for t, _ in seen] == [0, 0, 256]  # at the start, then before each rollout (256 slot-steps each)
    for t, value in seen:
        assert value == pytest.approx(-1.0 - 2.0 * t / 512, abs=1e-6)
    final = _params(run)["log_std"]
    assert torch.allclose(final, torch.full_like(final, -1.0 - 2.0 * seen[-1][0] / 512))  # not moved by Adam
    with pytest.raises(ValueError, match="final_log_std needs a Gaussian policy"):
        train(_config(tmp_path, "sac", "sched_sac", timesteps=64, hyperparams={**FAST["sac"], "final_log_std": -3.0}))


def test_training_on_one_named_scenario_runs_it_in_every_episode(tmp_path):
    """``--scenario nominal`` with several envs: each episode of the batch is that scenario (it raised "got 1
    scenarios for 2 episodes" before)."""
    from agents.training import make_env, training_scenarios

    config = _config(tmp_path, "ppo", "one", scenario="nominal", timesteps=128)
    env = make_env(config, 2, 0, Interface(observation="tracking", action="accel"))
    assert [s.name for s in env.core.scenarios] == ["nominal", "nominal"]
    assert training_scenarios(config).name == "nominal"
    run = train(config)
    assert read_meta(run)["status"] == "done"


def test_a_model_trained_without_observation_normalization_is_scored(tmp_path):
    """``normalize: {norm_obs: false, norm_reward: true}``: the saved VecNormalize has no obs_rms; its policy acts on
    the raw observations (every episode failed at t = 0 with a RecursionError before)."""
    hp = {**FAST["ppo"], "normalize": {"norm_obs": False, "norm_reward": True}}
    run = train(_config(tmp_path, "ppo", "raw_obs", timesteps=128, hyperparams=hp))
    policy = load_policy("raw_obs", run)
    traj = rollout(policy, [paper_scenario().truncate(0.5)])
    assert not traj.failed[0], traj.reason[0]
    x = np.ones((3, policy.model.observation_space.shape[0]))
    np.testing.assert_array_equal(policy.normalize(x), x.astype(np.float32))
