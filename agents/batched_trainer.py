"""PPO on the batched core with whole arrays of hundreds to thousands of slots (``train.py --trainer batched``).

Why a second trainer: for the shipped ``ppo`` design SB3 spends about 70 % of its time in the gradient
updates (10 epochs of 512-transition minibatches: 160 small Adam steps per 8 192 transitions) and most of
the rest in per-step Python (the policy call on 32 slots, ``VecNormalize``, the ``infos`` dicts); the
physics is a few percent (docs/reinforcement-learning.md, "The batched trainer").  This trainer steps
512 slots at once (``batched_ppo.yml``) and updates with 3 epochs of two 4 096-transition minibatches per
8 192-transition rollout.

The learner is rsl_rl's (``rsl-rl-lib``: ``PPO``, ``MLPModel``, ``RolloutStorage``; the ``batched``
extra); its ``OnPolicyRunner`` is not used: this module is the runner, so that the run folder is this
project's (``meta.json`` with the same keys as an SB3 run, validation, learning curve, hashed
checkpoints) and nothing is unpickled (checkpoints are state dicts read with
``torch.load(weights_only=True)`` after their hash is checked).  Two differences from rsl_rl's runner,
both to mean what SB3's path means: a time-out is bootstrapped with the value of the *terminal*
observation (rsl_rl adds γ·V of the observation before the step), and observations and rewards are
normalized as SB3's ``VecNormalize`` does ([`agents.batched_env.SlotNormalizer`][]).

The options are [`TrainConfig`][agents.train_config.TrainConfig]'s (interface, residual, driver, agent, scenario,
seed, ...); the PPO hyperparameters are ``agents/hyperparams/batched_ppo.yml`` (rsl_rl's names), overridden
by ``--hyperparams``.  The models it writes (``model.zip``, ``best_model.zip`` with their
``VecNormalize``, written as JSON) are SB3 PPO files made by [`agents.batched_export.export_sb3`][], so
``evaluate.py --policy ppo:RUN`` scores them through the verified path like any other run.
Deterministic for a seed (one torch thread, one numba thread).
"""

from __future__ import annotations

import dataclasses
import io
import json
import re
import shutil
from pathlib import Path
from typing import Any

import numpy as np

from agents.hyperparameters import ENV_ID, FOLDER
from agents.runs import read_meta, read_verified, record_hashes, write_meta
from agents.train_config import DEFINING, TrainConfig
from common.safe_yaml import load_yaml
from envs.interface import Interface

HYPERPARAMS = FOLDER / "batched_ppo.yml"

#: Keys passed to rsl_rl's ``PPO``.
PPO_KEYS = ("num_learning_epochs", "num_mini_batches", "clip_param", "gamma", "lam", "value_loss_coef",
            "entropy_coef", "learning_rate", "max_grad_norm", "use_clipped_value_loss", "schedule", "desired_kl")
#: Keys this module reads itself.
OWN_KEYS = ("n_envs", "n_timesteps", "num_steps_per_env", "net_arch", "activation", "log_std_init", "normalize",
            "zero_init", "torch_threads", "stagger")
ACTIVATIONS = ("tanh", "relu", "elu")
#: Most memory [bytes] the rollout storage may take (slots × steps × the row of float32 values below).
STORAGE_BUDGET = 8 * 1024**3
_ROW = 64 + 16
CHECKPOINT = re.compile(r"checkpoints/batched_(\d+)_steps\.pt")


def load_batched_hyperparams(overrides: dict[str, Any]) -> dict[str, Any]:
    """The file's block with ``overrides``; ``ValueError`` naming an unknown key or a bad value."""
    hp = dict(load_yaml(HYPERPARAMS.read_text(), str(HYPERPARAMS))[ENV_ID])
    for key in overrides:
        if key not in (*PPO_KEYS, *OWN_KEYS):
            raise ValueError(f"--hyperparams {key}: the batched trainer has no such key (its keys: "
                             f"{', '.join(sorted((*PPO_KEYS, *OWN_KEYS)))})")
    hp.update(overrides)
    for key in ("n_envs", "n_timesteps", "num_steps_per_env", "num_learning_epochs", "num_mini_batches",
                "torch_threads"):
        if key in hp and (isinstance(hp[key], bool) or not isinstance(hp[key], int) or hp[key] < 1):
            raise ValueError(f"--hyperparams {key} must be a positive integer, got {hp[key]!r}")
    for key in ("gamma", "lam"):
        if not (isinstance(hp[key], int | float) and 0.0 < hp[key] <= 1.0):
            raise ValueError(f"--hyperparams {key} must be in (0, 1], got {hp[key]!r}")
    for key in ("learning_rate", "clip_param", "max_grad_norm", "desired_kl"):
        if not (isinstance(hp[key], int | float) and 0.0 < hp[key] < 1e3):
            raise ValueError(f"--hyperparams {key} must be a positive number, got {hp[key]!r}")
    if hp["activation"] not in ACTIVATIONS:
        raise ValueError(f"--hyperparams activation must be one of {', '.join(ACTIVATIONS)}, got {hp['activation']!r}")
    arch = hp["net_arch"]
    if not (isinstance(arch, list) and arch and all(isinstance(w, int) and 1 <= w <= 4096 for w in arch)):
        raise ValueError(f"--hyperparams net_arch must be a list of layer widths in [1, 4096], got {arch!r}")
    if hp["schedule"] not in ("adaptive", "fixed"):
        raise ValueError(f"--hyperparams schedule must be adaptive or fixed, got {hp['schedule']!r}")
    return hp


@dataclasses.dataclass
class BatchedPlan:
    """A configuration resolved against ``batched_ppo.yml`` (the fields `agents.training._meta` reads)."""

    config: TrainConfig
    hyperparams: dict[str, Any]
    n_envs: int
    timesteps: int
    interface: Interface
    normalize: dict[str, Any] | None


def plan(config: TrainConfig) -> BatchedPlan:
    """Check ``config`` for the batched trainer; ``ValueError`` naming the first option it cannot take."""
    from agents.training import check_config

    check_config(config)
    try:
        import rsl_rl  # noqa: F401
    except ImportError:
        raise ValueError("--trainer batched needs rsl_rl: pip install -c constraints.txt -e '.[batched]'") from None
    if config.algo != "ppo":
        raise ValueError(f"--trainer batched trains PPO only, not --algo {config.algo}")
    hp = load_batched_hyperparams(config.hyperparams)
    interface = Interface.from_mapping(config.interface)
    if interface.privileged:
        raise ValueError("--trainer batched has no asymmetric critic yet: interface privileged needs --trainer sb3")
    n_envs = int(config.n_envs or hp["n_envs"])
    timesteps = int(config.timesteps or hp["n_timesteps"])
    normalize = hp.get("normalize")
    normalize = {} if normalize is True else (None if normalize in (False, None) else dict(normalize))
    return BatchedPlan(dataclasses.replace(config, timesteps=timesteps, n_envs=n_envs), hp, n_envs, timesteps,
                       interface, normalize)


def bootstrapped(reward: Any, extras: dict[str, Any], value: Any, gamma: float) -> Any:
    """SB3's time-out bootstrap: ``r + γ V(terminal observation)`` on the slots that ended at their time limit.

    ``reward`` (S,) tensor; ``extras`` a [`BatchedAgentEnv`][agents.batched_env.BatchedAgentEnv] step's; ``value`` maps
    (n, F) normalized observations to (n,) values.  A terminated (diverged) slot gets no bootstrap.
    """
    terminal = extras["terminal_obs"]
    if terminal is None:
        return reward
    out = reward.clone()
    rows = extras["time_outs"].nonzero().squeeze(-1)
    if len(rows):
        out[rows] += gamma * value(terminal[rows])
    return out


class Learner:
    """rsl_rl's PPO on a [`BatchedAgentEnv`][agents.batched_env.BatchedAgentEnv]: actor, critic, optimizer, storage."""

    def __init__(self, env: Any, hp: dict[str, Any], zero_init: bool) -> None:
        import torch
        from rsl_rl.algorithms import PPO
        from rsl_rl.models import MLPModel
        from rsl_rl.storage import RolloutStorage

        obs = env.get_observations()
        groups = {"actor": ["policy"], "critic": ["policy"]}
        dist = {"class_name": "rsl_rl.modules.distribution:GaussianDistribution",
                "init_std": float(np.exp(hp["log_std_init"])), "std_type": "log"}
        self.actor = MLPModel(obs, groups, "actor", 2, hp["net_arch"], hp["activation"], distribution_cfg=dist)
        self.critic = MLPModel(obs, groups, "critic", 1, hp["net_arch"], hp["activation"])
        # SB3's MlpPolicy initialization (orthogonal; gains √2 hidden, 0.01 actor head, 1 critic head): the
        # same design starts from the same kind of network, near-zero actions, not random torques
        for model, head_gain in ((self.actor, 0.0 if zero_init else 0.01), (self.critic, 1.0)):
            linears = [m for m in model.mlp if isinstance(m, torch.nn.Linear)]
            with torch.no_grad():
                for i, layer in enumerate(linears):
                    torch.nn.init.orthogonal_(layer.weight, gain=head_gain if i == len(linears) - 1 else np.sqrt(2))
                    layer.bias.zero_()
        self.steps_per_env = int(hp["num_steps_per_env"])
        storage = RolloutStorage("rl", env.num_envs, self.steps_per_env, obs, [2], "cpu")
        self.ppo = PPO(self.actor, self.critic, storage, device="cpu", **{k: hp[k] for k in PPO_KEYS})
        self.env = env
        self.gamma = float(hp["gamma"])

    def rollout(self) -> None:
        """Collect ``num_steps_per_env`` steps of every slot and compute the returns (GAE)."""
        import torch

        env, ppo = self.env, self.ppo
        ppo.train_mode()
        with torch.inference_mode():
            obs = env.get_observations()
            for _ in range(self.steps_per_env):
                obs, reward, dones, extras = env.step(ppo.act(obs))
                reward = bootstrapped(reward, extras, self._value, self.gamma)
                ppo.process_env_step(obs, reward, dones, {})
            ppo.compute_returns(obs)

    def _value(self, obs: Any) -> Any:
        from tensordict import TensorDict

        return self.critic(TensorDict({"policy": obs}, batch_size=[obs.shape[0]])).squeeze(-1)

    def update(self) -> dict[str, float]:
        """PPO's epochs over the stored rollout; the mean losses."""
        return dict(self.ppo.update())

    def state(self) -> dict[str, Any]:
        """Weights, optimizer state, the adapted learning rate and torch's RNG (weights_only-loadable)."""
        import torch

        return {**self.ppo.save(), "learning_rate": float(self.ppo.learning_rate), "torch_rng": torch.get_rng_state()}

    def load_state(self, state: dict[str, Any]) -> None:
        """Restore [`state`][]."""
        import torch

        self.ppo.load(state, None, strict=True)
        self.ppo.learning_rate = float(state["learning_rate"])
        for group in self.ppo.optimizer.param_groups:
            group["lr"] = self.ppo.learning_rate
        torch.set_rng_state(state["torch_rng"])


class _Validator:
    """[`agents.validation.ValidationCallback`][]'s rule (history, best model, echo, report) on exported models."""

    def __init__(self, config: TrainConfig, run: Path, meta: dict[str, Any], report: Any, clock: Any) -> None:
        from agents.training import RESIDUAL_MARGIN, validation_scenarios
        from agents.validation import ValidationCallback

        self.callback = ValidationCallback(config, run, meta,
                                           validation_scenarios(config.eval_episodes, config.task), 1, clock, report,
                                           RESIDUAL_MARGIN if config.residual is not None else 0.0,
                                           echo=print if config.print_validation else None)

    def __call__(self, model: Any, steps: int) -> bool:
        from stable_baselines3.common.logger import configure

        model.set_logger(configure(None, [""]))
        model.num_timesteps = steps
        self.callback.model = model
        self.callback.num_timesteps = steps
        return self.callback._validate()


def train_batched(config: TrainConfig, report: Any = None) -> Path:
    """Train one PPO policy with the batched trainer; returns its run folder (see the module docstring).

    ``report(steps, score, failure_rate) -> bool`` as [`agents.training.train`][]'s.
    """
    import torch

    from agents.batched_env import BatchedAgentEnv
    from agents.callbacks import WallClock
    from agents.training import _meta, _resumable, _run_label, _run_name, make_env

    p = plan(config)
    config, hp = p.config, p.hyperparams
    torch.set_num_threads(int(hp.get("torch_threads", 1)))
    resumed_at: int | None = None
    state: dict[str, Any] | None = None
    if config.resume is not None:
        run = Path(config.resume)
        previous = read_meta(run)
        _resumable(run, previous, {k: getattr(config, k) for k in DEFINING})  # a finished run, a changed flag
        resumed_at, state = _newest_checkpoint(run, previous)
    else:
        run = Path(config.out) / (config.name or _run_name(config))
        if run.exists():
            raise ValueError(f"run folder {run} already exists; choose another --name, or --resume {run}")
        previous = {}
    torch.manual_seed(config.seed)
    env_seed = config.seed + 7919 * (resumed_at or 0)  # a resumed run's episodes restart from other seeds
    venv = make_env(config, p.n_envs, env_seed, p.interface)
    slots = venv.num_envs
    if slots * int(hp["num_steps_per_env"]) * _ROW * 4 > STORAGE_BUDGET:
        raise ValueError(f"{slots:,} slots x num_steps_per_env {hp['num_steps_per_env']} need more than the "
                         f"{STORAGE_BUDGET / 1024**3:.0f} GiB a rollout storage may take")
    env = BatchedAgentEnv(venv, p.normalize, float(hp["gamma"]),
                          stagger_seed=env_seed if hp.get("stagger", True) else None)
    if state is not None:
        env.normalizer.load_state(state["normalizer"])
    zero_init = bool(hp.get("zero_init", config.residual is not None))
    learner = Learner(env, hp, zero_init and state is None)
    if state is not None:
        learner.load_state(state)
    obs_dim = int(venv.observation_space.shape[0])  # type: ignore[index]

    def export() -> tuple[Any, Any]:
        from agents.batched_export import export_sb3

        return export_sb3(learner.actor, learner.critic, env.normalizer if p.normalize is not None else None,
                          hp["net_arch"], hp["activation"], obs_dim, float(hp["gamma"]))

    clock = WallClock(float(previous.get("wall_time_s", 0.0)))
    meta = _meta(p, slots, previous, resumed_at)  # type: ignore[arg-type]  # BatchedPlan has the fields it reads
    created = not run.exists()
    (run / "checkpoints").mkdir(parents=True, exist_ok=True)
    write_meta(run, meta)
    validate = _Validator(config, run, meta, report, clock) if config.eval_freq else None
    steps = resumed_at or 0
    per_update = slots * learner.steps_per_env
    next_eval = _next(steps, config.eval_freq)
    next_ckpt = _next(steps, config.checkpoint_freq)
    keep_going = True
    try:
        if validate is not None and steps == 0 and not validate.callback.history:
            keep_going = validate(export()[0], 0)  # the untrained model: the learning curve's origin
        while keep_going and steps < p.timesteps:
            learner.rollout()
            learner.update()
            steps += per_update
            meta.update(wall_time_s=clock.total(), steps_done=steps)
            write_meta(run, meta)
            if validate is not None and steps >= next_eval:
                keep_going = validate(export()[0], steps)
                next_eval = _next(steps, config.eval_freq)
            if config.checkpoint_freq and steps >= next_ckpt:
                _save_checkpoint(run, meta, steps, learner, env)
                next_ckpt = _next(steps, config.checkpoint_freq)
    except BaseException as err:
        if created and steps == 0:
            shutil.rmtree(run, ignore_errors=True)  # nothing was trained: leave no folder behind
        else:
            meta.update(status=f"failed: {type(err).__name__}: {err}", wall_time_s=clock.total(), steps_done=steps)
            write_meta(run, meta)
        raise
    model, vn = export()
    model.save(str(run / "model.zip"))
    files = ["model.zip"]
    if vn is not None:
        from agents import normalization

        normalization.write(vn, run / "vecnormalize.json")  # JSON, as every run folder's (nothing is unpickled)
        files.append("vecnormalize.json")
    best = (meta.get("sha256") or {}).get("best_model.zip")
    meta.update(status="stopped" if steps < p.timesteps else "done", wall_time_s=clock.total(), steps_done=steps,
                policy_file="best_model.zip" if best else "model.zip")
    record_hashes(run, meta, files)
    if (run / "validation.json").is_file():
        from evaluation.figures import learning_curves

        learning_curves({_run_label(meta) + " [batched]": [json.loads((run / "validation.json").read_text())]},
                        run / "learning_curve.png")
    return run


def _next(steps: int, every: int) -> int:
    """The first multiple of ``every`` after ``steps`` (never, for 0)."""
    return (steps // every + 1) * every if every else 2**62


def _save_checkpoint(run: Path, meta: dict[str, Any], steps: int, learner: Learner, env: Any) -> None:
    import torch

    from common.io import atomic_write_bytes

    rel = f"checkpoints/batched_{steps}_steps.pt"
    buffer = io.BytesIO()
    torch.save({**learner.state(), "normalizer": env.normalizer.state(), "steps": steps}, buffer)
    atomic_write_bytes(run / rel, buffer.getvalue())
    record_hashes(run, meta, [rel])


def _newest_checkpoint(run: Path, meta: dict[str, Any]) -> tuple[int, dict[str, Any]]:
    """(steps, state) of the newest checkpoint whose bytes match their hash; ``ValueError`` if there is none."""
    import torch

    found = sorted(((int(m[1]), rel) for rel in (meta.get("sha256") or {}) if (m := CHECKPOINT.fullmatch(rel))),
                   reverse=True)
    for steps, rel in found:
        try:
            data = read_verified(run, rel, meta)
        except ValueError:
            continue  # a cut or late file: the one before it
        return steps, torch.load(io.BytesIO(data), weights_only=True)
    raise ValueError(f"{run} has no complete batched checkpoint to resume from")

