"""Train and ship the learned policies of the leaderboard: every configuration of agents/shipped.yml, 3 seeds.

    python scripts/train_shipped.py [--jobs 2] [--only NAME ...] [--replace]

Each (configuration, seed) trains into ``runs/shipped/<name>_s<seed>/`` (a finished run is not
trained again; a killed one is resumed from its checkpoint), then ships its best-validation model
to ``agents/pretrained/<name>/seed<seed>/`` with its sha256 (scripts/ship_model.py), unless its kept model
is its untrained start (step 0), which is reported and not shipped.  An existing shipped folder is kept unless
``--replace``.  ``--jobs`` trainings run at once (each uses one
core: torch has one thread, the kernel runs serially below 64 episodes).
"""

from __future__ import annotations

import argparse
import concurrent.futures
import shutil
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]

CONFIGS = ROOT / "agents" / "shipped.yml"
RUNS = ROOT / "runs" / "shipped"
SEEDS = (0, 1, 2)
_KEYS = {"algo", "residual", "residual_scale", "timesteps", "n_envs", "hyperparams", "interface", "eval_freq",
         "eval_episodes", "agent", "driver", "task", "residual_level"}


def load_configs() -> dict[str, dict[str, Any]]:
    """The shipped configurations by policy name (unknown keys refused by name)."""
    from common.safe_yaml import load_yaml

    data = load_yaml(CONFIGS.read_text(), str(CONFIGS))
    for name, cfg in data.items():
        unknown = sorted(set(cfg) - _KEYS)
        if unknown:
            raise ValueError(f"{CONFIGS}: {name}: unknown key(s) {unknown}; allowed: {sorted(_KEYS)}")
    return data  # type: ignore[no-any-return]


def train_one(name: str, cfg: dict[str, Any], seed: int) -> Path:
    """Train (or resume, or find finished) the run of ``name`` with ``seed``; returns its folder."""
    from agents.runs import read_meta
    from agents.training import TrainConfig, resume_config, train

    run = RUNS / f"{name}_s{seed}"
    if run.is_dir() and (run / "meta.json").is_file():
        if read_meta(run).get("status") == "done":
            return run
        return train(resume_config(run, progress_bar=False, tensorboard=False))
    if run.exists():
        shutil.rmtree(run)  # a start that never wrote meta.json
    config = TrainConfig(**cfg, seed=seed, out=RUNS, name=run.name, progress_bar=False, tensorboard=False,
                         command=f"python scripts/train_shipped.py --only {name}  # seed {seed}")
    return train(config)


def main() -> None:
    """Train every missing run, then ship (module docstring)."""
    from ship_model import ship  # the script beside this one (python puts scripts/ on the path)

    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--only", nargs="*", default=None)
    p.add_argument("--replace", action="store_true", help="replace shipped models of the same name")
    args = p.parse_args()
    configs = load_configs()
    names = args.only or list(configs)
    unknown = [n for n in names if n not in configs]
    if unknown:
        raise SystemExit(f"train_shipped.py: unknown configuration(s) {unknown}; known: {list(configs)}")
    jobs = [(n, s) for n in names for s in SEEDS]
    with concurrent.futures.ProcessPoolExecutor(args.jobs) as pool:
        futures = {pool.submit(train_one, n, configs[n], s): (n, s) for n, s in jobs}
        for fut in concurrent.futures.as_completed(futures):
            n, s = futures[fut]
            print(f"trained {n} seed {s}: {fut.result()}", flush=True)
    for n, s in jobs:
        dest = ROOT / "agents" / "pretrained" / n / f"seed{s}"
        if dest.exists() and args.replace:
            shutil.rmtree(dest)
        if not dest.exists():
            try:
                print(f"shipped {ship(RUNS / f'{n}_s{s}', f'{n}/seed{s}')}", flush=True)
            except ValueError as err:  # e.g. a residual that never beat its base: reported, the others shipped
                print(f"not shipped: {err}", flush=True)


if __name__ == "__main__":
    main()
