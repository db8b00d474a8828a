"""Training RL policies with stable-baselines3 on the batched env (the logic behind ``train.py``).

A run folder ``runs/<algo>_<agent>_<scenario>_s<seed>_<time>/`` (layout in [`agents.runs`][])
is created only once the configuration, the environment and the model have been built, and
never over an existing folder: a second run with the same ``--name`` is refused, and a start
that fails before the first step leaves nothing behind.  Every pickle written into it is
hashed into ``meta.json``, and ``meta.json`` records the configuration, the exact command,
package versions, git commit, status, steps and wall time (updated while training runs, so a
killed run still accounts for the time it spent).

Resuming (``resume=RUN``) continues the run as it was configured: the configuration comes from
its ``meta.json``, and a flag that would change it is refused by name.  It continues from the
newest complete, verified checkpoint (weights, optimizer state, replay buffer, normalization
statistics, step counter, best validation score); a finished run is refused, so a final model
is never replaced by an older one.  The environments restart their episodes from seeds derived
from the checkpoint's step and the RNG streams of torch and SB3 restart from the seed, so a
resumed run is not bit for bit the uninterrupted one (the README says so); it trains to the
same number of steps.

Sizes are counted before anything is built ([`check_sizes`][]): at most [`MAX_SLOTS`][]
learning slots (SB3 keeps Python objects per slot and per step), and the rollout or replay buffer
the hyperparameters ask for within [`BUFFER_BUDGET`][]; the network sizes are checked with the
hyperparameters ([`agents.hyperparameters.check_policy_kwargs`][]).
"""

from __future__ import annotations

import dataclasses
import io
import json
import shlex
import shutil
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from agents import normalization
from agents.algorithms import DEFAULT_POLICY, algo_class
from agents.hyperparameters import load_hyperparams, sb3_policy_kwargs, schedule
from agents.initialization import zero_output
from agents.loading import load_model
from agents.runs import (
    OFF_POLICY,
    checkpoint_files,
    complete_checkpoints,
    read_meta,
    read_verified,
    record_hashes,
    write_meta,
)
from agents.train_config import DEFINING, TrainConfig, check_choices_and_bounds
from agents.vec_env import AgentVecEnv
from common.io import path_component, provenance
from envs.interface import Interface
from envs.randomize import (
    FORMATION_FAMILY,
    PERTURBATION_FAMILY,
    VALIDATION_SEEDS,
    RandomScenarios,
    RandomScenarioSpec,
    sample_scenario,
)
from envs.scenarios import Scenario, load_scenario, paper_scenario

FORMATION_TRAIN_DURATION = 30.0  # s: formation-task training episodes (25 s scored after the 5 s start)
TRAIN_DURATION = 20.0  # s: randomized training episodes (events inside), shorter than the paper's 60 s, so
# that a batch of episodes sees many scenarios; the reference, plant and perturbation ranges are the heldout family's


#: A residual's kept model must beat the one it replaces (first: its base) by this fraction on validation.
RESIDUAL_MARGIN = 0.02

#: Most learning slots (episodes × learning robots) a run may have: SB3 builds a Python dict per slot per
#: step, so 10^5 slots already make a step take about a second.
MAX_SLOTS = 100_000
#: Most memory [bytes] a run's rollout buffer (on-policy) or replay buffer (off-policy) may take.
BUFFER_BUDGET = 8 * 1024**3
#: Widest observation + action row the buffer estimate assumes [float32 values per transition].
_ROW = 2 * 64 + 8


def check_config(config: TrainConfig) -> None:
    """``ValueError`` naming the first bad option (before anything is built)."""
    check_choices_and_bounds(config)  # the choices and bounds of agents.train_config, in field order
    if config.eval_freq and not 1 <= config.eval_episodes <= len(VALIDATION_SEEDS):
        raise ValueError(f"--eval-episodes must be in [1, {len(VALIDATION_SEEDS):,}] (the validation seeds) when "
                         f"--eval-freq is > 0, got {config.eval_episodes:,}; --eval-freq 0 never validates")
    if not isinstance(config.hyperparams, dict):
        raise ValueError(f"--hyperparams must be KEY=VALUE overrides, got {config.hyperparams!r:.80}")
    if not isinstance(config.interface, dict):
        raise ValueError(f"--interface must be KEY=VALUE options, got {config.interface!r}")
    Interface.from_mapping(config.interface)  # unknown options and bad values, by name
    if config.name is not None:
        path_component(config.name, "--name")
    if Path(config.out).exists() and not Path(config.out).is_dir():
        raise ValueError(f"--out {config.out} is a file; it must be the folder the run folders go in")
    if config.n_envs is not None and config.n_envs > MAX_SLOTS:
        raise ValueError(f"--n-envs {config.n_envs:,} is more than the {MAX_SLOTS:,} learning slots a run may have")


def check_sizes(algo: str, n_envs: int, slots_per_episode: int, algo_kwargs: dict[str, Any]) -> None:
    """``ValueError`` naming the size when the slots or the buffer exceed [`MAX_SLOTS`][] / [`BUFFER_BUDGET`][].

    The buffer is counted as SB3 allocates it: on-policy ``n_steps`` × slots rows, off-policy
    ``buffer_size`` rows (each at most `_ROW` float32 values: observation, next observation, action).
    """
    slots = n_envs * slots_per_episode
    if slots > MAX_SLOTS:
        raise ValueError(f"{n_envs:,} episodes × {slots_per_episode} learning robots = {slots:,} learning slots, more "
                         f"than the {MAX_SLOTS:,} a run may have; lower --n-envs")
    if algo in OFF_POLICY:
        rows, what = int(algo_kwargs.get("buffer_size", 1_000_000)), "buffer_size"
    else:
        rows, what = int(algo_kwargs.get("n_steps", 2048)) * slots, "n_steps × slots"
    size = rows * _ROW * 4
    if size > BUFFER_BUDGET:
        raise ValueError(f"the {'replay' if algo in OFF_POLICY else 'rollout'} buffer ({what} = {rows:,} rows) would "
                         f"take about {size / 1024**3:.1f} GiB, more than the {BUFFER_BUDGET / 1024**3:.0f} GiB "
                         f"budget; lower {what.split(' ')[0]} or --n-envs")


def resume_config(run: Path, **given: Any) -> TrainConfig:
    """The configuration of run folder ``run``, for resuming it; ``given`` are the flags the user set.

    A given flag that differs from the recorded configuration is refused by name; flags that do
    not define the run (progress bar, TensorBoard, command) are taken as given.
    """
    run = Path(run)
    recorded = _resumable(run, read_meta(run), given)
    for key, value in (("name", run.name), ("out", run.parent)):
        if given.get(key) is not None and Path(given[key]).resolve() != Path(value).resolve():
            raise ValueError(f"--{key} {given[key]} conflicts with --resume {run} (a resumed run stays in its folder, "
                             f"{key} {value})")
    extra = {k: v for k, v in given.items() if k not in DEFINING and k not in ("resume", "out", "name")}
    return TrainConfig(**{**recorded, **extra}, resume=run, out=run.parent, name=run.name)


def _resumable(run: Path, meta: dict[str, Any], given: dict[str, Any]) -> dict[str, Any]:
    """The recorded defining configuration of ``run``; ``ValueError`` for a finished run or a changed flag."""
    if meta.get("status") == "done":
        raise ValueError(f"{run} finished training ({meta.get('steps_done')} of {meta.get('timesteps')} steps); "
                         f"nothing to resume (start a new run to train longer)")
    recorded = dict(meta.get("config") or {k: meta[k] for k in DEFINING if meta.get(k) is not None})
    unknown = sorted(set(recorded) - set(DEFINING))
    if unknown:
        raise ValueError(f"{run / 'meta.json'}: config: unknown key(s) {unknown}; a run's configuration holds "
                         f"{list(DEFINING)}")
    for key in ("algo", "agent", "residual", "task", "seed"):
        if key in meta and key in recorded and meta[key] != recorded[key]:
            raise ValueError(f"{run / 'meta.json'}: {key} {meta[key]!r} disagrees with its config's {recorded[key]!r}; "
                             f"the file was edited, refusing to resume it")
    for key, value in given.items():
        if key in DEFINING and value is not None and value != recorded.get(key):
            raise ValueError(f"--{key.replace('_', '-')} {value!r} conflicts with the run's {recorded.get(key)!r} "
                             f"(recorded in {run / 'meta.json'}); a resumed run keeps its configuration")
    return recorded


def training_scenarios(config: TrainConfig) -> Any:
    """The scenario source of a run: a sampler (domain randomization) or a list of scenarios."""
    if config.suite is not None:
        if config.suite == "heldout":
            raise ValueError("the heldout suite is for evaluation only; training never sees its seeds")
        from evaluation.suites import load_suite

        return load_suite(config.suite).scenarios
    if config.scenario == "random":
        return RandomScenarios(training_spec(config.task))
    scenario = load_scenario(config.scenario)  # every episode of the batch runs it, each with its own seed
    if scenario.task != config.task:
        raise ValueError(f"--scenario {config.scenario} is a {scenario.task} scenario; pass --task {scenario.task}")
    return scenario


def training_spec(task: str = "wheel_speed") -> RandomScenarioSpec:
    """Domain randomization: the heldout suite's family of perturbations (other seeds), 20 s episodes.

    For the formation task: the formation-heldout suite's family (other seeds), 30 s episodes (the
    score skips the first 5 s and 5 s after each formation change).
    """
    if task == "formation":
        base = FORMATION_FAMILY.base.replace(duration=FORMATION_TRAIN_DURATION)
        return dataclasses.replace(FORMATION_FAMILY, base=base, window=(2.0, 10.0))
    return dataclasses.replace(PERTURBATION_FAMILY, base=paper_scenario().replace(events=(), duration=TRAIN_DURATION))


def validation_scenarios(n: int, task: str = "wheel_speed") -> list[Scenario]:
    """Validation scenarios: the training family, from seeds neither training nor the heldout suites use."""
    return [sample_scenario(s, training_spec(task)) for s in VALIDATION_SEEDS[:n]]


def policy_kind(algo: str, residual: str | None) -> str:
    """The policy's name stem: ``ppo``, or ``pid+ppo`` for a residual on ``pid``."""
    return f"{residual}+{algo}" if residual else algo


def _run_name(config: TrainConfig) -> str:
    scen = config.suite or ("formation" if config.task == "formation" and config.scenario == "random"
                            else Path(config.scenario).stem)
    kind = policy_kind(config.algo, config.residual)
    return f"{kind}_{config.agent}_{scen}_s{config.seed}_{time.strftime('%Y%m%d-%H%M%S')}"


@dataclasses.dataclass
class _Plan:
    """A configuration resolved against its hyperparameter file."""

    config: TrainConfig
    hyperparams: dict[str, Any]
    algo_kwargs: dict[str, Any]
    n_envs: int
    timesteps: int
    normalize: dict[str, Any] | None
    noise_std: float | None
    policy: str
    interface: Interface
    zero_init: bool
    init_log_std: float | None
    final_log_std: float | None
    """log σ at the end of training, reached linearly ([`agents.callbacks.LogStdSchedule`][]); None: learned."""


def _plan(config: TrainConfig) -> _Plan:
    check_config(config)
    hyperparams = load_hyperparams(config.algo, config.hyperparams)
    hp = dict(hyperparams)
    n_envs = int(config.n_envs or hp.get("n_envs", 4))
    timesteps = int(config.timesteps or hp["n_timesteps"])
    for key in ("n_envs", "n_timesteps"):
        hp.pop(key, None)
    normalize = hp.pop("normalize", None)
    if normalize is True:
        normalize = {}
    interface = Interface.from_mapping({**(hp.pop("interface", None) or {}), **config.interface})
    if config.residual_level == "command" and interface.action != "torque":
        raise ValueError(f"a command-level residual outputs a velocity correction: it needs --interface action=torque "
                         f"(the action is then the correction itself), not action={interface.action}")
    if interface.privileged and (config.algo not in ("ppo", "a2c") or hp.get("policy", "MlpPolicy") != "MlpPolicy"):
        raise ValueError(f"interface privileged trains an asymmetric critic: it needs ppo or a2c with their MlpPolicy, "
                         f"not {config.algo} {hp.get('policy', 'MlpPolicy')}")
    zero_init = bool(hp.pop("zero_init", config.residual is not None))
    # a residual starts exploring small: log σ = −2 (σ ≈ 0.14 of β) unless the file says otherwise
    init_log_std = hp.pop("init_log_std", -2.0 if config.residual is not None else None)
    final_log_std = hp.pop("final_log_std", None)
    return _Plan(dataclasses.replace(config, timesteps=timesteps, n_envs=n_envs), hyperparams, hp, n_envs, timesteps,
                 normalize if normalize is not False else None, hp.pop("action_noise_std", None),
                 hp.pop("policy", DEFAULT_POLICY.get(config.algo, "MlpPolicy")), interface, zero_init,
                 None if init_log_std is None else float(init_log_std),
                 None if final_log_std is None else float(final_log_std))


def plan_for(config: TrainConfig) -> tuple[_Plan, int]:
    """The checked plan of ``config`` and its learning robots per episode, without building anything (a sweep's check).

    ``ValueError`` naming the first option, hyperparameter, interface option or scenario training would refuse.
    """
    from agents.vec_env import controlled_robots

    plan = _plan(config)
    source = training_scenarios(plan.config)
    first = source if isinstance(source, Scenario) else source[0] if isinstance(source, list) and source else \
        source(np.random.default_rng(0)) if callable(source) else None
    robots = len(controlled_robots(config.agent, first.followers + 1)) if isinstance(first, Scenario) else 1
    return plan, robots


def make_env(config: TrainConfig, n_envs: int, seed: int, interface: Interface) -> AgentVecEnv:
    """The training VecEnv: learning slots over the batched core (normalization is added by the caller)."""
    return AgentVecEnv(n_envs, training_scenarios(config), config.agent,
                       driver=config.driver if config.agent != "shared" else None, residual=config.residual,
                       residual_scale=config.residual_scale, seed=seed, interface=interface,
                       residual_level=config.residual_level)


def _new_model(plan: _Plan, run: Path) -> tuple[Any, Any]:
    from stable_baselines3.common.noise import NormalActionNoise
    from stable_baselines3.common.vec_env import VecNormalize

    config = plan.config
    env: Any = make_env(config, plan.n_envs, config.seed, plan.interface)
    check_sizes(config.algo, plan.n_envs, env.num_envs // plan.n_envs, plan.algo_kwargs)
    if plan.normalize is not None:
        env = VecNormalize(env, gamma=float(plan.algo_kwargs.get("gamma", 0.98)), **plan.normalize)
    kwargs = dict(plan.algo_kwargs)
    if "learning_rate" in kwargs:
        kwargs["learning_rate"] = schedule(kwargs["learning_rate"])
    if "policy_kwargs" in kwargs:
        kwargs["policy_kwargs"] = sb3_policy_kwargs(kwargs["policy_kwargs"])
    policy: Any = plan.policy
    if plan.interface.privileged:  # the critic reads the ground-truth fields, the actor's input masks them
        from agents.asymmetric import AsymmetricActorCriticPolicy

        policy = AsymmetricActorCriticPolicy
        kwargs["policy_kwargs"] = {**kwargs.get("policy_kwargs", {}),
                                   "hidden": plan.interface.privileged_columns(config.task)}
    if plan.noise_std:
        kwargs["action_noise"] = NormalActionNoise(np.zeros(2), float(plan.noise_std) * np.ones(2))
    model = algo_class(config.algo)(policy, env, seed=config.seed, device="cpu", verbose=0,
                                    tensorboard_log=str(run / "tb") if config.tensorboard else None, **kwargs)
    if plan.zero_init:
        zero_output(model, plan.init_log_std)
    return model, env


def _resume_model(plan: _Plan, run: Path, meta: dict[str, Any]) -> tuple[Any, Any, int]:
    """Load the newest complete checkpoint whose files match their hashes (a cut or late file is skipped)."""
    steps = complete_checkpoints(run, meta)
    if not steps:
        raise ValueError(f"{run} has no complete checkpoint to resume from")
    step = steps[0]
    files = checkpoint_files(step)
    env: Any = make_env(plan.config, plan.n_envs, plan.config.seed + 7919 * step, plan.interface)
    check_sizes(plan.config.algo, plan.n_envs, env.num_envs // plan.n_envs, plan.algo_kwargs)
    if plan.normalize is not None:
        saved = normalization.parse(read_verified(run, files["vecnormalize"], meta), run / files["vecnormalize"])
        env = normalization.restore(saved, env)
    model = load_model(plan.config.algo, read_verified(run, files["model"], meta), run / files["model"], env=env)
    if plan.config.algo in OFF_POLICY:
        model.load_replay_buffer(io.BytesIO(read_verified(run, files["replay_buffer"], meta)))
    if plan.config.tensorboard:
        model.tensorboard_log = str(run / "tb")
    return model, env, step


def _meta(plan: _Plan, slots: int, previous: dict[str, Any], resumed_at: int | None) -> dict[str, Any]:
    config = plan.config
    defining = {k: getattr(config, k) for k in DEFINING}
    return {
        **previous,
        "algo": config.algo, "agent": config.agent, "residual": config.residual, "task": config.task,
        "residual_level": config.residual_level,
        "residual_scale": config.residual_scale, "driver": config.driver if config.agent != "shared" else None,
        "scenario": config.suite or config.scenario, "seed": config.seed, "n_envs": plan.n_envs, "slots": slots,
        "timesteps": plan.timesteps, "hyperparams": plan.hyperparams, "config": defining,
        "interface": plan.interface.as_dict(),
        "command": previous.get("command") or config.command or shlex.join(sys.argv),
        "provenance": provenance(),
        "resume_commands": [*previous.get("resume_commands", []), config.command] if resumed_at is not None else [],
        "resumed_from": [*previous.get("resumed_from", []), resumed_at] if resumed_at is not None else [],
        "status": "training",
    }


def _callbacks(plan: _Plan, run: Path, meta: dict[str, Any], clock: Any, slots: int,
               report: Any = None) -> list[Any]:
    from agents.callbacks import HashedCheckpoints, Heartbeat, LogStdSchedule

    config = plan.config
    callbacks: list[Any] = [Heartbeat(run, meta, clock)]
    if plan.final_log_std is not None:
        start = plan.init_log_std if plan.init_log_std is not None else _initial_log_std(plan.algo_kwargs)
        callbacks.append(LogStdSchedule(start, plan.final_log_std, plan.timesteps))
    if config.checkpoint_freq:
        callbacks.append(HashedCheckpoints(run, meta, clock, max(1, config.checkpoint_freq // slots),
                                           save_replay_buffer=config.algo in OFF_POLICY,
                                           save_vecnormalize=plan.normalize is not None))
    if config.eval_freq:
        from agents.validation import ValidationCallback

        callbacks.append(ValidationCallback(config, run, meta, validation_scenarios(config.eval_episodes, config.task),
                                            max(1, config.eval_freq // slots), clock, report,
                                            RESIDUAL_MARGIN if config.residual is not None else 0.0,
                                            echo=print if config.print_validation else None))
    return callbacks


def _initial_log_std(algo_kwargs: dict[str, Any]) -> float:
    """The log σ a Gaussian policy starts with: ``policy_kwargs.log_std_init``, else SB3's default 0."""
    return float((algo_kwargs.get("policy_kwargs") or {}).get("log_std_init", 0.0))


def train(config: TrainConfig, report: Any = None) -> Path:
    """Train one policy; returns its run folder (see the module docstring).

    ``report(steps, score, failure_rate) -> bool`` is told every validation; False stops training
    early (the run is then recorded as ``status: stopped``), which is how a search prunes a trial.
    """
    if config.trainer != "sb3":  # agents.batched_trainer builds on this module, so lf-train picks the trainer
        raise ValueError(f"trainer {config.trainer!r}: agents.training trains with SB3; --trainer batched runs "
                         f"agents.batched_trainer.train_batched (lf-train picks it)")
    import torch
    from stable_baselines3.common.callbacks import CallbackList

    from agents.callbacks import WallClock

    torch.set_num_threads(1)  # deterministic, and leaves the other core to the environment
    plan = _plan(config)
    if config.resume is not None:
        run = Path(config.resume)
        previous = read_meta(run)
        _resumable(run, previous, {k: getattr(config, k) for k in DEFINING})  # a finished run, a changed flag
        model, env, resumed_at = _resume_model(plan, run, previous)
    else:
        run = Path(config.out) / (config.name or _run_name(config))
        if run.exists():
            raise ValueError(f"run folder {run} already exists; choose another --name, or --resume {run}")
        previous, resumed_at = {}, None
        model, env = _new_model(plan, run)
    clock = WallClock(float(previous.get("wall_time_s", 0.0)))
    meta = _meta(plan, env.num_envs, previous, resumed_at)
    created = not run.exists()
    (run / "checkpoints").mkdir(parents=True, exist_ok=True)
    write_meta(run, meta)
    try:
        remaining = plan.timesteps - (model.num_timesteps if resumed_at is not None else 0)
        model.learn(max(0, remaining),
                    callback=CallbackList(_callbacks(plan, run, meta, clock, env.num_envs, report)),
                    progress_bar=config.progress_bar, reset_num_timesteps=resumed_at is None, tb_log_name="tb")
    except BaseException as err:
        if created and model.num_timesteps == 0:
            shutil.rmtree(run, ignore_errors=True)  # nothing was trained: leave no folder behind
        else:
            meta.update(status=f"failed: {type(err).__name__}: {err}", wall_time_s=clock.total(),
                        steps_done=int(model.num_timesteps))
            write_meta(run, meta)
        raise
    model.save(str(run / "model.zip"))
    files = ["model.zip"]
    if plan.normalize is not None:
        normalization.write(env, run / "vecnormalize.json")
        files.append("vecnormalize.json")
    best = (meta.get("sha256") or {}).get("best_model.zip")
    stopped = model.num_timesteps < plan.timesteps
    meta.update(status="stopped" if stopped else "done", wall_time_s=clock.total(),
                steps_done=int(model.num_timesteps), policy_file="best_model.zip" if best else "model.zip")
    record_hashes(run, meta, files)
    if (run / "validation.json").is_file():
        from evaluation.figures import learning_curves

        learning_curves({_run_label(meta): [json.loads((run / "validation.json").read_text())]},
                        run / "learning_curve.png")
    return run


def _run_label(meta: dict[str, Any]) -> str:
    """A run's label in learning-curve figures: algorithm, residual base and interface."""
    kind = policy_kind(meta["algo"], meta.get("residual"))
    it = Interface.from_mapping(meta.get("interface"))
    extra = [] if it.is_default else [it.observation, it.action, it.reward, *(["incremental"] * it.incremental)]
    return kind + (f" ({', '.join(extra)})" if extra else "")
