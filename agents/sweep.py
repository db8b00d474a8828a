"""Training sweeps on Ray Tune: ``train.py --sweep FILE [--ray ADDRESS]`` and ``train.py --sweep FILE --resume DIR``.

A sweep file (YAML; unknown keys refused by name)::

    name: small                 # the sweep's folder under --out (default runs): runs/small/
    algorithms: [ppo, sac]      # one Tune experiment per algorithm
    seeds: [0, 1]               # every configuration is trained with each seed (a grid)
    samples: 0                  # configurations Optuna draws per algorithm (0: the hyperparameter file's own)
    timesteps: 4096             # per trial
    chunk: 2048                 # steps between reports: each chunk validates, checkpoints and reports to Tune
    grid: {agent: [shared, follower], task: [wheel_speed]}  # TrainConfig fields swept as a grid (optional)
    config: {n_envs: 2, eval_episodes: 2}   # any other TrainConfig field, for every trial

Each trial is a function trainable around this project's training ([`agents.training.train`][]):
it trains ``timesteps`` steps in chunks of ``chunk``, and at every chunk it checkpoints, validates
and reports the score to Tune with a Tune checkpoint holding what resuming needs (meta.json, this
chunk's model, normalizer and replay buffer, the best model), so a trial restored on a node that
lacks its run folder rebuilds it from there.  The run folder keeps today's layout at
``<out>/<name>/<algo>/<grid>/<config>/seed<k>/`` (so ``evaluate.py --policy ppo:<out>/<name>/ppo/all/default`` scores
the configuration's seeds as one row, with a confidence interval over them, and
``scripts/ship_model.py`` ships a seed).  A trial that is killed continues from its last chunk: the
restored trial resumes its run folder from the newest checkpoint ([`agents.training.resume_config`][]).
``samples > 0`` searches with Optuna through Ray's ``OptunaSearch`` (the search spaces of
[`agents.tuning.sample_params`][], rl-baselines3-zoo's), each drawn configuration repeated over the
seeds (``Repeater``); validation seeds only, never the heldout ones.  Each combination of ``grid``
values (agent modes, tasks, scenario families, …) is its own experiment per algorithm, its runs under
``<out>/<name>/<algo>/<field>=<value>+…/<config>/seed<k>/``.  Ray is imported only here.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import shutil
import sys
import tempfile
from pathlib import Path
from typing import Any

from agents.algorithms import ALGORITHMS
from agents.runs import CHECKPOINTS
from common.io import path_component
from common.safe_yaml import load_yaml

SWEEP_KEYS = ("name", "algorithms", "seeds", "samples", "timesteps", "chunk", "grid", "config")
#: TrainConfig fields a sweep sets itself (not in its ``config`` block).
_OWN = ("algo", "seed", "timesteps", "eval_freq", "checkpoint_freq", "out", "name", "resume", "progress_bar",
        "tensorboard", "command")

#: Most grid combinations a sweep may have (each is one Tune experiment per algorithm).
MAX_COMBINATIONS = 1000

#: Test hook: when this environment variable names a file that does not exist, the first trial to report
#: creates it and kills its own process (as a node lost mid-trial would); the restored sweep resumes it.
KILL_ONCE_ENV = "LF_SWEEP_KILL_ONCE"


@dataclasses.dataclass(frozen=True)
class Sweep:
    """A validated sweep file (module docstring)."""

    name: str
    algorithms: tuple[str, ...]
    seeds: tuple[int, ...]
    samples: int
    timesteps: int
    chunk: int
    config: dict[str, Any]
    grid: dict[str, list[Any]] = dataclasses.field(default_factory=dict)

    def combinations(self) -> list[dict[str, Any]]:
        """Every combination of the grid's values (one empty combination without a grid)."""
        import itertools

        keys = sorted(self.grid)
        return [dict(zip(keys, values, strict=True)) for values in itertools.product(*(self.grid[k] for k in keys))]

    @classmethod
    def load(cls, path: Path) -> Sweep:
        """Read and validate a sweep file; ``ValueError`` naming the problem."""
        from agents.training import TrainConfig

        data = load_yaml(Path(path).read_text(), str(path)) if Path(path).is_file() else None
        if data is None:
            raise ValueError(f"sweep file {path} does not exist or is empty")
        if not isinstance(data, dict):
            raise ValueError(f"{path}: a sweep is a mapping of {list(SWEEP_KEYS)}")
        unknown = sorted(set(data) - set(SWEEP_KEYS))
        if unknown:
            raise ValueError(f"{path}: unknown key(s) {unknown}; allowed keys are {list(SWEEP_KEYS)}")
        raw = data.get("algorithms")
        algos = tuple(raw) if isinstance(raw, list) else ()
        if not algos or any(not isinstance(a, str) or a not in ALGORITHMS for a in algos):
            raise ValueError(f"{path}: algorithms must be a list of {', '.join(ALGORITHMS)}, got {raw!r:.100}")
        raw = data.get("seeds", [0])
        if not isinstance(raw, list) or not raw or not all(isinstance(s, int) and not isinstance(s, bool) and s >= 0
                                                            for s in raw):
            raise ValueError(f"{path}: seeds must be a non-empty list of non-negative integers, got {raw!r:.100}")
        if len(set(raw)) != len(raw):
            twice = sorted({s for s in raw if raw.count(s) > 1})
            raise ValueError(f"{path}: seeds {twice} are listed more than once; each seed is one run folder")
        seeds = tuple(raw)
        numbers = {}
        for key, default, low in (("samples", 0, 0), ("timesteps", None, 1), ("chunk", None, 1)):
            value = data.get(key, default)
            if isinstance(value, bool) or not isinstance(value, int) or value < low:
                raise ValueError(f"{path}: {key} must be an integer >= {low}, got {value!r}")
            numbers[key] = value
        if not isinstance(data.get("config") or {}, dict):
            raise ValueError(f"{path}: config must be a mapping of TrainConfig fields, got {data['config']!r:.100}")
        config = dict(data.get("config") or {})
        fields = {f.name for f in dataclasses.fields(TrainConfig)}
        wrong = sorted(set(config) - (fields - set(_OWN)))
        if wrong:
            raise ValueError(f"{path}: config: unknown or sweep-owned key(s) {wrong}; the sweep sets {list(_OWN)}")
        grid = data.get("grid") or {}
        if not isinstance(grid, dict) or not all(isinstance(v, list) and v for v in grid.values()):
            raise ValueError(f"{path}: grid must map TrainConfig fields to non-empty lists of values, got {grid!r}")
        wrong = sorted(set(grid) - (fields - set(_OWN) - {"hyperparams"}))
        if wrong or set(grid) & set(config):
            raise ValueError(f"{path}: grid: unknown, sweep-owned or also configured key(s) "
                             f"{wrong or sorted(set(grid) & set(config))}")
        import math

        count = math.prod(len(v) for v in grid.values())
        if count > MAX_COMBINATIONS:
            raise ValueError(f"{path}: grid has {count:,} combinations, more than the {MAX_COMBINATIONS:,} allowed")
        name = path_component(Path(path).stem if data.get("name") is None else data["name"], f"{path}: name")
        sweep = cls(name, algos, seeds, numbers["samples"], numbers["timesteps"], numbers["chunk"], config,
                    {k: list(v) for k, v in grid.items()})
        for combination in sweep.combinations():  # each becomes a folder name
            path_component(_grid_tag(combination), f"{path}: grid combination {combination}")
        return sweep


def _tag(hyperparams: dict[str, Any]) -> str:
    """The folder of one configuration: ``default`` or a short hash of its sampled hyperparameters."""
    if not hyperparams:
        return "default"
    return "c" + hashlib.sha256(json.dumps(hyperparams, sort_keys=True).encode()).hexdigest()[:8]


def _snapshot(run: Path, steps: int, into: Path) -> None:
    """Copy what resuming ``run`` at ``steps`` needs into ``into``: meta, validation, best model, this chunk's files."""
    (into / CHECKPOINTS).mkdir(parents=True)
    for name in ("meta.json", "validation.json", "best_model.zip", "best_vecnormalize.json"):
        if (run / name).is_file():
            shutil.copy2(run / name, into / name)
    for path in (run / CHECKPOINTS).glob(f"*_{steps}_steps.*"):
        shutil.copy2(path, into / CHECKPOINTS / path.name)


def _trainable(config: dict[str, Any]) -> None:
    """One Tune trial: train (or resume) its run folder in chunks, reporting each chunk's validation."""
    from ray import tune

    from agents.training import TrainConfig, resume_config, train

    sweep = config["sweep"]
    seed = sweep["seeds"][config.get("__trial_index__", 0)] if "__trial_index__" in config else config["seed"]
    hyperparams = {**sweep["config"].get("hyperparams", {}), **config.get("hyperparams", {})}
    cell = sweep["combination"]
    parent = Path(sweep["root"]) / config["algo"] / _grid_tag(cell) / _tag(config.get("hyperparams", {}))
    run = parent / f"seed{seed}"

    checkpoint = tune.get_checkpoint()
    if checkpoint is not None and not (run / "meta.json").is_file():  # restored on a node without the run folder
        with checkpoint.as_directory() as folder:
            shutil.copytree(Path(folder) / "run", run, dirs_exist_ok=True)

    def report(steps: int, score: float, failure_rate: float) -> bool:
        with tempfile.TemporaryDirectory() as folder:
            (Path(folder) / "run.json").write_text(json.dumps({"run": str(run), "steps": int(steps)}))
            _snapshot(run, int(steps), Path(folder) / "run")
            tune.report({"score": min(float(score), 1e6), "failure_rate": float(failure_rate), "steps": int(steps)},
                        checkpoint=tune.Checkpoint.from_directory(folder))
        marker = os.environ.get(KILL_ONCE_ENV)
        if marker and steps > 0 and not os.path.exists(marker):
            Path(marker).write_text(str(run))
            os._exit(1)  # the trial's process dies after its first reported chunk
        return True

    if (run / "meta.json").is_file():
        from agents.runs import read_meta

        meta = read_meta(run)
        if meta.get("status") == "done":  # a finished run (its Tune state lost or removed): its result, again
            last = finished_result(run, meta)
            report(last["steps"], last["score"], last["failure_rate"])
            return
        train(resume_config(run, progress_bar=False, tensorboard=False), report=report)
        return
    own = {"algo": config["algo"], "seed": seed, "timesteps": sweep["timesteps"], "eval_freq": sweep["chunk"],
           "checkpoint_freq": sweep["chunk"], "out": parent, "name": run.name, "progress_bar": False,
           "tensorboard": False, "command": f"python train.py --sweep {sweep['file']}  # {config['algo']} seed {seed}"}
    base = {**{k: v for k, v in sweep["config"].items() if k != "hyperparams"}, **cell}
    train(TrainConfig(**base, **own, hyperparams=hyperparams), report=report)


def finished_result(run: Path, meta: dict[str, Any]) -> dict[str, Any]:
    """The last validation of a finished run (what its trial reported last): steps, score, failure rate.

    A Tune trial must report before it returns; one restored after its Tune state was removed (as a refusal
    advises) finds its run done and reports this instead of training again.
    """
    history: Any = []
    path = run / "validation.json"
    if path.is_file():
        try:
            history = json.loads(path.read_text())
        except (ValueError, OSError):
            history = []
    entries = [h for h in history if isinstance(h, dict) and {"timesteps", "score", "failure_rate"} <= set(h)] \
        if isinstance(history, list) else []
    last = entries[-1] if entries else {"timesteps": meta.get("steps_done", 0), "score": 1e6, "failure_rate": 1.0}
    return {"steps": int(last["timesteps"]), "score": float(last["score"]), "failure_rate": float(last["failure_rate"])}


def check_trials(sweep: Sweep, file: Path, root: Path) -> None:
    """``ValueError`` (one line, naming the experiment) for the first trial configuration training would refuse.

    Checked before Ray starts: every algorithm × grid combination with the sweep's ``config`` goes through the
    checks a run does before anything is built (options, hyperparameters, interface, sizes, the scenario).
    """
    from agents.training import TrainConfig, check_sizes, plan_for

    for algo, combination in [(a, c) for a in sweep.algorithms for c in sweep.combinations()]:
        where = f"{file}: {algo}" + (f" {_grid_tag(combination)}" if combination else "")
        base = {**{k: v for k, v in sweep.config.items() if k != "hyperparams"}, **combination}
        try:
            config = TrainConfig(**base, algo=algo, seed=sweep.seeds[0], timesteps=sweep.timesteps,
                                 eval_freq=sweep.chunk, checkpoint_freq=sweep.chunk, out=root, name="check",
                                 hyperparams=dict(sweep.config.get("hyperparams") or {}))
            plan, robots = plan_for(config)
            check_sizes(algo, plan.n_envs, robots, plan.algo_kwargs)
        except (ValueError, TypeError) as err:
            raise ValueError(f"{where}: {err}") from None


def check_results(results: Any, name: str) -> str | None:
    """``ValueError`` if every trial of experiment ``name`` failed; a one-line note if some did, else None."""
    errors = list(getattr(results, "errors", []) or [])
    if not errors:
        return None
    first = str(errors[0]).strip().splitlines()
    text = (first[-1] if first else type(errors[0]).__name__)[:200]
    if len(errors) >= len(results):
        raise ValueError(f"every trial of experiment {name} failed ({len(errors)} of {len(results)}); the first: "
                         f"{text}")
    return f"{len(errors)} of {len(results)} trials of experiment {name} failed; the first: {text}"


def _grid_tag(combination: dict[str, Any]) -> str:
    """The folder of one grid combination: ``all`` without a grid, else ``field=value+…`` (no commas: --policy)."""
    return "+".join(f"{k}={v}" for k, v in sorted(combination.items())) or "all"


def _space(sweep: Sweep, algo: str, root: Path, file: Path, combination: dict[str, Any]) -> dict[str, Any]:
    from ray import tune

    shared = {"algo": algo, "sweep": {"seeds": list(sweep.seeds), "config": sweep.config, "root": str(root),
                                      "timesteps": sweep.timesteps, "chunk": sweep.chunk, "file": str(file),
                                      "combination": combination}}
    return shared if sweep.samples else {**shared, "seed": tune.grid_search(list(sweep.seeds))}


def _searcher(sweep: Sweep, algo: str) -> Any:
    if not sweep.samples:
        return None
    from ray.tune.search import Repeater
    from ray.tune.search.optuna import OptunaSearch

    return Repeater(OptunaSearch(space=_Space(algo), metric="score", mode="min", seed=0), repeat=len(sweep.seeds))


@dataclasses.dataclass(frozen=True)
class _Space:
    """Optuna's define-by-run space of ``algo`` ([`agents.tuning.sample_params`][]), picklable for Tune's state."""

    algo: str

    def __call__(self, trial: Any) -> dict[str, Any]:
        from agents.tuning import sample_params

        return {"hyperparams": sample_params(trial, self.algo)}


def run_sweep(file: Path, out: Path = Path("runs"), address: str | None = None, resume: Path | None = None) -> Path:
    """Run (or, with ``resume``, restore and finish) the sweep of ``file``; returns its folder.

    Tune's state is hashed as it is written and, on resume, verified before Ray starts
    ([`agents.tune_state`][]): a file with no hash or another hash refuses the resume.
    """
    from agents import tune_state

    sweep = Sweep.load(file)
    root = Path(resume) if resume is not None else Path(out) / sweep.name
    if resume is not None and not root.is_dir():
        raise ValueError(f"--resume {root}: no such sweep folder")
    if resume is None and root.exists() and any(root.iterdir()):
        raise ValueError(f"{root} exists; pass --resume {root} to continue that sweep, or another name")
    if resume is None and Path(out).exists() and not Path(out).is_dir():
        raise ValueError(f"--out {out} is a file; it must be the folder the sweep folder goes in")
    root = root.resolve()
    check_trials(sweep, file, root)  # a configuration training refuses: one line before Ray starts
    if resume is not None:
        tune_state.verify(root)  # nothing of Tune's is unpickled unverified
    tune_state.activate(root)
    try:
        _run(sweep, file, root, address, resume is not None)
    finally:
        tune_state.activate(None)
    return root


def _run(sweep: Sweep, file: Path, root: Path, address: str | None, resume: bool) -> None:
    from agents import tune_state
    from common.ray_session import ray_session

    with ray_session(address or "local", "--sweep"):
        from ray import tune

        from agents.tune_callback import HashTuneState

        for algo, combination in [(a, c) for a in sweep.algorithms for c in sweep.combinations()]:
            name = f"{algo}-{_grid_tag(combination)}" if combination else algo
            experiment = root / "tune" / name
            space = _space(sweep, algo, root, file, combination)
            if resume and tune.Tuner.can_restore(str(experiment)):
                tuner = tune.Tuner.restore(str(experiment), _trainable, resume_errored=True, param_space=space)
            else:
                tuner = tune.Tuner(
                    _trainable, param_space=space,
                    tune_config=tune.TuneConfig(search_alg=_searcher(sweep, algo),
                                                num_samples=sweep.samples * len(sweep.seeds) if sweep.samples else 1,
                                                metric="score", mode="min"),
                    run_config=tune.RunConfig(name=name, storage_path=str(root / "tune"), verbose=0,
                                              failure_config=tune.FailureConfig(max_failures=0),
                                              checkpoint_config=tune.CheckpointConfig(num_to_keep=2),
                                              callbacks=[HashTuneState()]))
            tune_state.record(root)  # tuner.pkl, written as the Tuner is made
            results = tuner.fit()
            tune_state.record(root)
            note = check_results(results, name)  # every trial failed: the sweep fails (exit status 1)
            if note:
                print(f"lf-train: {note}", file=sys.stderr)
