"""The plain policy's error floor: cheap levers, one at a time, seed 0, the shipped budget, recorded.

    python scripts/ppo_floor.py [--timesteps 1500000] [--rows NAME ...]

Each row trains plain PPO with the shipped ``ppo`` configuration (agents/shipped.yml: tracking
observation, accelerations, log reward, learning rate 3e-4 annealed to 0) and one change of its
hyperparameters (``TrainConfig.hyperparams`` / ``n_envs`` only), seed 0, into ``runs/ppo_floor/<row>/``
(a finished run is not trained again), and scores it: best validation score (the 8 validation
scenarios), the paper scenario, and the ``nominal`` scenario (the paper's reference and plant, nothing
perturbed: the floor itself).  The first row is the shipped ``ppo@seed0`` (not retrained).  A last
diagnosis splits each row's error on the nominal scenario into its slow part (below 1 Hz: a bias the
mean action leaves) and the rest (the deterministic policy's own chatter), by the power spectrum.
Results go to ``docs/results/ppo_floor.{json,md}`` after every row.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
RUNS = ROOT / "runs" / "ppo_floor"
OUT = ROOT / "docs" / "results" / "ppo_floor"
SHIPPED = {"learning_rate": "lin_3e-4"}
INTERFACE = {"observation": "tracking", "action": "accel", "reward": "log"}
#: (row, hyperparameter overrides on top of the shipped ones, n_envs or None[, steps: the default --timesteps]).
ROWS: list[tuple[Any, ...]] = [
    ("shipped ppo (log σ₀ = −2, γ = 0.98, 64×64, 16 envs)", {}, None),
    ("log σ₀ = −3 (less initial noise)", {"policy_kwargs": {"net_arch": [64, 64], "log_std_init": -3.0}}, None),
    ("gSDE (use_sde, state-dependent noise)", {"use_sde": True}, None),
    ("64 envs, batch 2048 (4× samples per update)", {"batch_size": 2048}, 64),
    ("γ = 0.99", {"gamma": 0.99}, None),
    ("256×256 network", {"policy_kwargs": {"net_arch": [256, 256], "log_std_init": -2.0}}, None),
]


def slug(row: str) -> str:
    """A folder name for ``row``."""
    return "".join(c if c.isalnum() else "_" for c in row.split("(")[0].strip()).strip("_")[:40]


def train_row(row: str, overrides: dict[str, Any], n_envs: int | None, timesteps: int) -> Path:
    """The run folder of ``row`` (trained here unless finished; the first row is the shipped seed 0)."""
    if not overrides and n_envs is None:
        return ROOT / "agents" / "pretrained" / "ppo" / "seed0"
    from agents.runs import read_meta
    from agents.training import TrainConfig, resume_config, train

    run = RUNS / slug(row)
    if run.is_dir() and (run / "meta.json").is_file():
        if read_meta(run).get("status") == "done":
            return run
        return train(resume_config(run, progress_bar=False, tensorboard=False, print_validation=False))
    config = TrainConfig(algo="ppo", timesteps=timesteps, seed=0, n_envs=n_envs, hyperparams={**SHIPPED, **overrides},
                         interface=dict(INTERFACE), out=RUNS, name=run.name, progress_bar=False, tensorboard=False,
                         print_validation=False, command=f"python scripts/ppo_floor.py  # row {row!r}")
    return train(config)


def error_split(traj: Any, dt: float, cutoff_hz: float = 1.0) -> tuple[float, float]:
    """(RMS of the error's part below ``cutoff_hz``, RMS of the rest) [rad/s], every robot and wheel, after 1 s."""
    e = (traj.omega[:, 0] - traj.target[:, 0]).astype(float)[int(1.0 / dt):]  # (T, N, 2), the start transient cut
    spec = np.fft.rfft(e - 0.0, axis=0)
    freq = np.fft.rfftfreq(e.shape[0], dt)
    slow = np.fft.irfft(np.where((freq <= cutoff_hz)[:, None, None], spec, 0), n=e.shape[0], axis=0)
    fast = e - slow
    return float(np.sqrt(np.mean(slow**2))), float(np.sqrt(np.mean(fast**2)))


def score(run: Path) -> dict[str, float]:
    """Validation (recorded best), paper and nominal scores, the nominal error's slow and fast parts, wall time."""
    from agents.loading import load_policy
    from envs.scenarios import load_scenario, paper_scenario
    from evaluation.rollout import rollout
    from evaluation.scoring import episode_metrics

    meta = json.loads((run / "meta.json").read_text())
    best = meta.get("best") or meta["kept"]  # a run folder records ``best``, a shipped model ``kept``
    out: dict[str, float] = {"validation": float(best["score"]), "steps": int(meta.get("steps_done") or 0),
                             "wall_time_s": float(meta["wall_time_s"])}
    for name, scenario in (("paper", paper_scenario()), ("nominal", load_scenario("nominal"))):
        traj = rollout(load_policy("floor", run), [scenario], [scenario.seed])
        rec = episode_metrics(traj, 0)
        out[name] = float("inf") if rec["failed"] else float(rec["score"])
        if name == "nominal":
            out["nominal_slow"], out["nominal_fast"] = error_split(traj, scenario.control_dt)
    return out


def table(results: dict[str, dict[str, float]]) -> str:
    """The markdown table of ``results``."""
    lines = ["| change (one at a time, seed 0) | validation [rad/s] | paper [rad/s] | nominal [rad/s] | "
             "nominal error < 1 Hz / > 1 Hz [rad/s] | steps | wall |", "|---|---|---|---|---|---|---|"]
    for row, r in results.items():
        lines.append(f"| {row} | {r['validation']:.4f} | {r['paper']:.4f} | {r['nominal']:.4f} | "
                     f"{r['nominal_slow']:.4f} / {r['nominal_fast']:.4f} | {r['steps']:,} | "
                     f"{r['wall_time_s'] / 60:.1f} min |")
    return "\n".join(lines)


def main() -> None:
    """Train and score every row, writing the results after each (module docstring)."""
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--timesteps", type=int, default=1_500_000)
    p.add_argument("--rows", nargs="*", default=None, help="row slugs to run (default: all)")
    args = p.parse_args()
    path = OUT.with_suffix(".json")
    results: dict[str, dict[str, float]] = json.loads(path.read_text()) if path.is_file() else {}
    for row, overrides, n_envs, *steps in ROWS:
        if row in results or (args.rows and slug(row) not in args.rows):
            continue
        start = time.time()
        run = train_row(row, overrides, n_envs, steps[0] if steps else args.timesteps)
        results[row] = score(run)
        print(f"{row}: {results[row]} ({time.time() - start:.0f} s)", flush=True)
        path.write_text(json.dumps(results, indent=1) + "\n")
        head = ("# The plain policy's floor: one lever at a time\n\nCommand: `python scripts/ppo_floor.py` "
                "(rows in the script; each trains plain PPO, seed 0, 1.5 M steps unless its row says otherwise, "
                "on a 2-core machine shared with other jobs).\n\n")
        OUT.with_suffix(".md").write_text(head + table(results) + "\n")


if __name__ == "__main__":
    main()
