"""Training RL policies with stable-baselines3 on the batched env (the logic behind ``train.py``).

A run folder ``runs/<algo>_<agent>_<scenario>_s<seed>_<time>/`` holds ``model.zip`` and
``vecnormalize.pkl`` (final), ``best_model.zip``/``best_vecnormalize.pkl`` (best validation
score), ``checkpoints/``, TensorBoard logs in ``tb/``, and ``meta.json``: the exact command,
the configuration, package versions, git commit, wall time and steps.

Resuming (``resume=RUN``) continues from the newest checkpoint: the weights, optimizer state,
replay buffer (off-policy), normalization statistics and step counter are restored; the
environments restart their episodes from seeds derived from the checkpoint's step, and the
RNG streams of torch and of SB3 restart from the seed as well, so a resumed run is not bit
for bit the uninterrupted one (the README says so); it trains the same number of steps.
"""

from __future__ import annotations

import dataclasses
import json
import re
import shlex
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from agents.vec_env import AGENT_MODES, AgentVecEnv
from envs.randomize import PERTURBATION_FAMILY, VALIDATION_SEEDS, RandomScenarios, RandomScenarioSpec, sample_scenario
from envs.scenarios import Scenario, load_scenario, paper_scenario
from evaluation.io import atomic_write_text, provenance

HYPERPARAMS = Path(__file__).with_name("hyperparams")
ENV_ID = "LeaderFollower-v0"
TRAIN_DURATION = 20.0  # s: randomized training episodes (events inside), shorter than the paper's 60 s, so
# that a batch of episodes sees many scenarios; the reference, plant and perturbation ranges are the heldout family's


@dataclasses.dataclass
class TrainConfig:
    """Options of one training run (``train.py`` flags mirror these fields)."""

    algo: str = "sac"
    """ppo, sac or td3."""
    agent: str = "shared"
    """leader, follower or shared (one policy for every robot)."""
    residual: str | None = None
    """Base controller of a residual policy (e.g. neurorobust), or None for plain RL."""
    residual_scale: float = 0.05
    """β: the residual's largest correction, in normalized action units."""
    driver: str = "neurorobust"
    """Controller of the robots that do not learn (agent leader/follower)."""
    scenario: str = "random"
    """'random' (domain randomization, the default), a built-in name or a scenario file."""
    suite: str | None = None
    """Train on a suite's scenarios instead (never 'heldout')."""
    timesteps: int | None = None
    """Environment steps (slot transitions); default from the hyperparameter file."""
    seed: int = 0
    """Seeds the model, the environments and the randomized scenarios."""
    n_envs: int | None = None
    """Episodes per batch; default from the hyperparameter file."""
    hyperparams: dict[str, Any] = dataclasses.field(default_factory=dict)
    """Overrides of agents/hyperparams/<algo>.yml."""
    out: Path = Path("runs")
    """Parent folder of run folders."""
    name: str | None = None
    """Run folder name (default: algo_agent_scenario_sSEED_TIME)."""
    eval_freq: int = 20000
    """Validation every this many steps (0: never)."""
    eval_episodes: int = 8
    """Validation scenarios (seeds from envs.randomize.VALIDATION_SEEDS)."""
    checkpoint_freq: int = 20000
    """Checkpoint every this many steps (0: never)."""
    resume: Path | None = None
    """A run folder to continue from its newest checkpoint."""
    progress_bar: bool = True
    """Show SB3's progress bar."""
    tensorboard: bool = True
    """Write TensorBoard logs."""
    command: str = ""
    """The command line that started the run (recorded)."""


def load_hyperparams(algo: str, overrides: dict[str, Any]) -> dict[str, Any]:
    """The zoo-style hyperparameters of ``algo`` for LeaderFollower-v0 with ``overrides`` applied."""
    path = HYPERPARAMS / f"{algo}.yml"
    if not path.is_file():
        raise ValueError(f"no hyperparameters for algorithm {algo!r} ({path} is missing); choose ppo, sac or td3")
    hp = dict(yaml.safe_load(path.read_text())[ENV_ID])
    hp.update(overrides)
    return hp


def parse_override(text: str) -> tuple[str, Any]:
    """``key=value`` with the value parsed as YAML (numbers, lists, dicts)."""
    if "=" not in text:
        raise ValueError(f"hyperparameter override {text!r} must be key=value")
    key, value = text.split("=", 1)
    return key.strip(), yaml.safe_load(value)


def training_scenarios(config: TrainConfig) -> Any:
    """The scenario source of a run: a sampler (domain randomization) or a list of scenarios."""
    if config.suite is not None:
        if config.suite == "heldout":
            raise ValueError("the heldout suite is for evaluation only; training never sees its seeds")
        from evaluation.suites import load_suite

        return load_suite(config.suite).scenarios
    if config.scenario == "random":
        return RandomScenarios(training_spec())
    return [load_scenario(config.scenario)]


def training_spec() -> RandomScenarioSpec:
    """Domain randomization: the heldout suite's family of perturbations (other seeds), 20 s episodes."""
    return dataclasses.replace(PERTURBATION_FAMILY, base=paper_scenario().replace(events=(), duration=TRAIN_DURATION))


def validation_scenarios(n: int) -> list[Scenario]:
    """Validation scenarios: the training family, from seeds neither training nor the heldout suite use."""
    return [sample_scenario(s, training_spec()) for s in VALIDATION_SEEDS[:n]]


def _run_name(config: TrainConfig) -> str:
    scen = config.suite or Path(config.scenario).stem
    kind = f"{config.residual}+{config.algo}" if config.residual else config.algo
    return f"{kind}_{config.agent}_{scen}_s{config.seed}_{time.strftime('%Y%m%d-%H%M%S')}"


def _algo_class(algo: str) -> Any:
    from stable_baselines3 import PPO, SAC, TD3

    classes = {"ppo": PPO, "sac": SAC, "td3": TD3}
    if algo not in classes:
        raise ValueError(f"unknown algorithm {algo!r}; choose one of {sorted(classes)}")
    return classes[algo]


def _checkpoints(run: Path) -> list[tuple[Path, int]]:
    """Checkpoint zips of a run, newest first."""
    found = []
    for p in (run / "checkpoints").glob("ckpt_*_steps.zip"):
        m = re.fullmatch(r"ckpt_(\d+)_steps\.zip", p.name)
        if m:
            found.append((p, int(m.group(1))))
    return sorted(found, key=lambda c: -c[1])


def _latest_checkpoint(run: Path) -> tuple[Path, int] | None:
    """The newest checkpoint whose companion files (normalization, replay buffer) were all written.

    A run killed while SB3 was writing a checkpoint leaves the model zip without its companions
    (SB3 writes them one after the other); such a checkpoint is skipped.
    """
    meta = json.loads((run / "meta.json").read_text()) if (run / "meta.json").is_file() else {}
    kinds = (["vecnormalize"] if meta.get("hyperparams", {}).get("normalize") else []) + \
        (["replay_buffer"] if meta.get("algo") in ("sac", "td3") else [])
    for ckpt, step in _checkpoints(run):
        if all((ckpt.parent / f"ckpt_{kind}_{step}_steps.pkl").is_file() for kind in kinds):
            return ckpt, step
    return None


def _load_checkpoint(run: Path, cls: Any, env: Any, normalize: bool,
                     off_policy: bool) -> tuple[Any, Any, tuple[Path, int]]:
    """Load the newest complete checkpoint that loads (a file cut short by a kill is skipped)."""
    from stable_baselines3.common.vec_env import VecNormalize

    errors = []
    for ckpt, step in _checkpoints(run):
        folder = ckpt.parent
        try:
            wrapped = VecNormalize.load(str(folder / f"ckpt_vecnormalize_{step}_steps.pkl"), env) if normalize else env
            model = cls.load(str(ckpt), env=wrapped, device="cpu")
            if off_policy:
                model.load_replay_buffer(str(folder / f"ckpt_replay_buffer_{step}_steps.pkl"))
            return model, wrapped, (ckpt, step)
        except Exception as err:  # noqa: BLE001 - an incomplete checkpoint of a killed run: try the previous one
            errors.append(f"{ckpt.name}: {type(err).__name__}: {err}")
    raise ValueError(f"{run}: no checkpoint could be loaded ({'; '.join(errors)})")


def make_env(config: TrainConfig, n_envs: int, seed: int, normalize: dict[str, Any] | None) -> Any:
    """The training VecEnv: learning slots over the batched core, wrapped in VecNormalize if asked."""
    from stable_baselines3.common.vec_env import VecNormalize

    venv = AgentVecEnv(n_envs, training_scenarios(config), config.agent,
                       driver=config.driver if config.agent != "shared" else None, residual=config.residual,
                       residual_scale=config.residual_scale, seed=seed)
    if normalize:
        gamma = float(config.hyperparams.get("gamma", 0.98))
        return VecNormalize(venv, gamma=gamma, **normalize)
    return venv


def train(config: TrainConfig) -> Path:
    """Train one policy; returns its run folder (see the module docstring)."""
    import torch
    from stable_baselines3.common.callbacks import CallbackList, CheckpointCallback
    from stable_baselines3.common.noise import NormalActionNoise
    from stable_baselines3.common.vec_env import VecNormalize

    if config.agent not in AGENT_MODES:
        raise ValueError(f"--agent must be one of {AGENT_MODES}, got {config.agent!r}")
    torch.set_num_threads(1)  # deterministic, and leaves the other core to the environment
    hyperparams = load_hyperparams(config.algo, config.hyperparams)
    hp = dict(hyperparams)  # what remains after the keys below is passed to the algorithm
    n_envs = int(config.n_envs or hp.pop("n_envs", 4))
    hp.pop("n_envs", None)
    timesteps = int(config.timesteps or hp.pop("n_timesteps"))
    hp.pop("n_timesteps", None)
    normalize = hp.pop("normalize", None)
    noise_std = hp.pop("action_noise_std", None)
    policy = hp.pop("policy", "MlpPolicy")
    cls = _algo_class(config.algo)
    off_policy = config.algo in ("sac", "td3")

    resume_from = _latest_checkpoint(config.resume) if config.resume else None
    if config.resume and resume_from is None:
        raise ValueError(f"{config.resume} has no checkpoint to resume from")
    run = config.resume if config.resume else config.out / (config.name or _run_name(config))
    run.mkdir(parents=True, exist_ok=True)
    (run / "checkpoints").mkdir(exist_ok=True)
    started = time.time()
    env_seed = config.seed if resume_from is None else config.seed + 7919 * resume_from[1]
    env = make_env(config, n_envs, env_seed, None)
    if resume_from is not None:
        model, env, resume_from = _load_checkpoint(run, cls, env, bool(normalize), off_policy)
        previous = json.loads((run / "meta.json").read_text()) if (run / "meta.json").is_file() else {}
    else:
        if normalize:
            env = VecNormalize(env, gamma=float(hp.get("gamma", 0.98)), **normalize)
        if noise_std:
            hp["action_noise"] = NormalActionNoise(np.zeros(2), float(noise_std) * np.ones(2))
        model = cls(policy, env, seed=config.seed, device="cpu", verbose=0,
                    tensorboard_log=str(run / "tb") if config.tensorboard else None, **hp)
        previous = {}
    slots = env.num_envs
    callbacks: list[Any] = []
    if config.checkpoint_freq:
        callbacks.append(CheckpointCallback(max(1, config.checkpoint_freq // slots), str(run / "checkpoints"), "ckpt",
                                            save_replay_buffer=off_policy, save_vecnormalize=bool(normalize)))
    if config.eval_freq:
        from agents.validation import ValidationCallback

        callbacks.append(ValidationCallback(config, run, validation_scenarios(config.eval_episodes),
                                            max(1, config.eval_freq // slots)))
    meta = {
        "algo": config.algo, "agent": config.agent, "residual": config.residual,
        "residual_scale": config.residual_scale, "driver": config.driver if config.agent != "shared" else None,
        "scenario": config.suite or config.scenario, "seed": config.seed, "n_envs": n_envs, "slots": slots,
        "timesteps": timesteps, "hyperparams": hyperparams,
        "command": config.command or shlex.join(sys.argv), "provenance": provenance(),
        "resumed_from": [*previous.get("resumed_from", []), resume_from[1]] if resume_from else [],
        "status": "training",
    }
    atomic_write_text(run / "meta.json", json.dumps(meta, indent=1, default=str))
    remaining = timesteps - (model.num_timesteps if resume_from else 0)
    model.learn(max(0, remaining), callback=CallbackList(callbacks), progress_bar=config.progress_bar,
                reset_num_timesteps=resume_from is None, tb_log_name="tb")
    model.save(str(run / "model.zip"))
    if normalize:
        env.save(str(run / "vecnormalize.pkl"))
    wall = time.time() - started + float(previous.get("wall_time_s", 0.0))
    meta.update(status="done", wall_time_s=wall, steps_done=int(model.num_timesteps))
    atomic_write_text(run / "meta.json", json.dumps(meta, indent=1, default=str))
    return run
