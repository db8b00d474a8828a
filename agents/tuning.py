"""Hyperparameter search with Optuna (``train.py --tune N``): rl-baselines3-zoo's search spaces, journal storage.

Each trial trains one run (the given configuration with sampled hyperparameters, ``--timesteps``
steps) into ``<out>/<study>/trial_<k>/`` and is scored on the **validation** scenarios only
([`envs.randomize.VALIDATION_SEEDS`][]; the heldout suite never takes part).  The objective is
the best validation score [rad/s] (capped at 100) plus 10 rad/s per unit of validation failure
rate, so a trial that diverges never beats one that does not.  Sampled values override
``--hyperparams``.  Trials report every validation to Optuna's median pruner, which stops the
unpromising ones early.  The study lives in a journal file (``<out>/<study>/journal.log``,
Optuna's ``JournalStorage``): a killed search resumes where it stopped, and several processes may
share one.  The best parameters are written to ``<out>/<study>/best_hyperparams.yml``, ready for
``--hyperparams`` or a hyperparameter file, and every trial to ``trials.md``.

The search spaces follow rl-baselines3-zoo's ``hyperparams_opt.py`` (PPO's and SAC's), narrowed
to what this task's 100 Hz control loop makes sensible (γ ≥ 0.95: a horizon of at least 0.2 s).
"""

from __future__ import annotations

import dataclasses
import math
import os
import sys
from pathlib import Path
from typing import Any

from agents.training import TrainConfig, policy_kind, train
from common.io import atomic_write_text, path_component

#: The objective's price of validation failures [rad/s per unit failure rate].
FAILURE_PENALTY = 10.0
#: Validation scores are capped here [rad/s] (a validation where every episode failed scores inf).
SCORE_CAP = 100.0
#: Trials of the search that chose the shipped PPO configuration (docs/results/tuning/ppo_trials.md); the
#: classical gains' protocol ([`agents.gain_tuning`][]) gets the same budget.
SEARCH_TRIALS = 8


def search_sampler(seed: int) -> Any:
    """The search's sampler: Optuna's TPE with its defaults (10 random start-up trials), seeded."""
    import optuna

    return optuna.samplers.TPESampler(seed=seed)


def search_pruner() -> Any:
    """The search's pruner: the median rule after 3 complete trials, never at a trial's first report."""
    import optuna

    return optuna.pruners.MedianPruner(n_startup_trials=3, n_warmup_steps=1)


def _value(score: float, failure_rate: float) -> float:
    return min(float(score), SCORE_CAP) + FAILURE_PENALTY * float(failure_rate)


def _cell(v: Any) -> str:
    return f"{v:.3g}" if isinstance(v, float) else str(v)


def sample_params(trial: Any, algo: str) -> dict[str, Any]:
    """Hyperparameter overrides for ``algo`` drawn by ``trial`` (zoo search spaces, see the module docstring)."""
    gamma = trial.suggest_categorical("gamma", [0.95, 0.98, 0.99, 0.995])
    lr: Any = trial.suggest_float("learning_rate", 1e-5, 3e-3, log=True)
    if trial.suggest_categorical("lr_schedule", ["constant", "linear"]) == "linear":
        lr = f"lin_{lr:.6g}"
    width = trial.suggest_categorical("net_width", [64, 128, 256])
    if algo in ("ppo", "recurrentppo"):
        n_steps = trial.suggest_categorical("n_steps", [64, 128, 256, 512])
        return {"gamma": gamma, "learning_rate": lr, "n_steps": n_steps,
                "batch_size": trial.suggest_categorical("batch_size", [256, 512, 1024]),
                "n_epochs": trial.suggest_categorical("n_epochs", [5, 10, 20]),
                "gae_lambda": trial.suggest_categorical("gae_lambda", [0.9, 0.95, 0.98]),
                "clip_range": trial.suggest_categorical("clip_range", [0.1, 0.2, 0.3]),
                "ent_coef": trial.suggest_float("ent_coef", 1e-8, 1e-2, log=True),
                "policy_kwargs": {"net_arch": [width, width],
                                  "log_std_init": trial.suggest_float("log_std_init", -3.0, 0.0)}}
    params = {"gamma": gamma, "learning_rate": lr,
              "batch_size": trial.suggest_categorical("batch_size", [128, 256, 512]),
              "tau": trial.suggest_categorical("tau", [0.005, 0.01, 0.02]),
              "policy_kwargs": {"net_arch": [width, width]}}
    if algo in ("sac", "tqc", "crossq"):
        params["policy_kwargs"]["log_std_init"] = trial.suggest_float("log_std_init", -3.0, 0.0)
    if algo == "crossq":
        params.pop("tau")
    if algo == "td3":
        params["action_noise_std"] = trial.suggest_float("action_noise_std", 0.02, 0.3, log=True)
    return params


def objective_value(meta: dict[str, Any]) -> float:
    """The trial's value: best validation score + FAILURE_PENALTY × its failure rate (inf without validation)."""
    best = meta.get("best")
    if not best:
        return math.inf
    return _value(best["score"], best["failure_rate"])


#: How far back from a journal's end a torn last line is looked for [bytes] (an op is a few hundred bytes).
_TAIL_BYTES = 2**20


def drop_torn_tail(journal: Path) -> int:
    """Cut a half-written last line off an Optuna journal (a search killed while writing it); the bytes dropped.

    The last line is torn when it has no newline, or does not parse as JSON: Optuna skips it on reading, but the
    next op would be appended to it and the journal then refused whole.  Only that line goes; every complete op
    before it stays.  Done under the journal's own lock (Optuna's ``JournalFileSymlinkLock``), so a process
    appending beside is not cut.  0 when the journal ends with a whole op (or is empty or missing).
    """
    import json as _json

    from optuna.storages.journal import JournalFileSymlinkLock

    if not journal.is_file() or journal.stat().st_size == 0:
        return 0
    lock = JournalFileSymlinkLock(str(journal))
    lock.acquire()
    try:
        with open(journal, "rb+") as f:
            size = os.fstat(f.fileno()).st_size
            back = min(size, _TAIL_BYTES)
            f.seek(size - back)
            tail = f.read(back)
            body = tail[:-1] if tail.endswith(b"\n") else tail
            start = body.rfind(b"\n") + 1  # the last line's first byte in tail (0: the window's first line)
            if start == 0 and back < size:
                return 0  # a last line longer than the window: not a torn op, leave it to Optuna's reading
            try:
                if tail.endswith(b"\n"):
                    _json.loads(body[start:])
                    return 0
            except ValueError:
                pass
            keep = size - back + start
            f.truncate(keep)
            return size - keep
    finally:
        lock.release()


def tune(config: TrainConfig, n_trials: int, study_name: str | None = None) -> Path:
    """Run ``n_trials`` more trials of the study for ``config``; returns the study folder."""
    import optuna
    from optuna.storages import JournalStorage
    from optuna.storages.journal import JournalFileBackend

    from agents.runs import read_meta

    if n_trials < 1:
        raise ValueError(f"--tune needs at least 1 trial, got {n_trials}")
    if not config.eval_freq:
        raise ValueError("--tune scores trials on validation: --eval-freq must be > 0")
    name = path_component(study_name, "--study") if study_name is not None else \
        f"tune_{policy_kind(config.algo, config.residual)}_{config.agent}"
    folder = Path(config.out) / name
    journal = folder / "journal.log"
    if journal.exists() and not journal.is_file():
        raise ValueError(f"{journal} is not a file; it must be the study's Optuna journal")
    folder.mkdir(parents=True, exist_ok=True)
    dropped = drop_torn_tail(journal)
    if dropped:
        print(f"lf-train: {journal}: dropped its half-written last line ({dropped} bytes, a search killed while "
              f"writing it); the complete trials before it are kept", file=sys.stderr)
    try:
        storage = JournalStorage(JournalFileBackend(str(journal)))
        study = optuna.create_study(study_name=name, storage=storage, direction="minimize", load_if_exists=True,
                                    sampler=search_sampler(config.seed), pruner=search_pruner())
        study.trials  # noqa: B018 - replays the whole journal now, not in the middle of a trial
    except Exception as err:  # noqa: BLE001 - Optuna replays a journal's ops with whatever error they cause
        raise ValueError(f"{journal} is not a readable Optuna journal ({type(err).__name__}: {str(err)[:160]}); "
                         f"move it away to start the study afresh") from None

    def objective(trial: Any) -> float:
        params = sample_params(trial, config.algo)
        step = {"k": 0}

        def report(steps: int, score: float, failed: float) -> bool:
            trial.report(_value(score, failed), step["k"])
            step["k"] += 1
            return not trial.should_prune()

        run_config = dataclasses.replace(config, hyperparams={**config.hyperparams, **params}, out=folder,
                                         name=f"trial_{trial.number}", progress_bar=False, tensorboard=False)
        run = train(run_config, report=report)
        meta = read_meta(run)
        value = objective_value(meta)
        if meta.get("status") == "stopped":
            raise optuna.TrialPruned(f"pruned at {meta.get('steps_done')} steps (validation {value:.4g})")
        return value

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study.optimize(objective, n_trials=n_trials)
    done = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]
    if done:
        best = min(done, key=lambda t: math.inf if t.value is None else t.value)
        import yaml

        params = sample_params(optuna.trial.FixedTrial(best.params), config.algo)
        head = (f"# Best of {len(done)} complete trials of study {name} (objective {best.value:.5g}: best validation\n"
                f"# score [rad/s] + {FAILURE_PENALTY:g} x failure rate; trial_{best.number}).\n")
        atomic_write_text(folder / "best_hyperparams.yml", head + yaml.safe_dump(params, default_flow_style=None))
        summary = ["| trial | state | objective | " + " | ".join(sorted(best.params)) + " |",
                   "|---|---|---|" + "---|" * len(best.params)]
        for t in study.trials:
            value = f"{t.value:.4g}" if t.value is not None else "–"
            summary.append(f"| {t.number} | {t.state.name.lower()} | {value} | "
                           + " | ".join(_cell(t.params.get(k, "")) for k in sorted(best.params)) + " |")
        atomic_write_text(folder / "trials.md", "\n".join(summary) + "\n")
    return folder
