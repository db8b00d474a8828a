"""The ablations behind the learned policies' design: one change at a time, one seed, recorded.

``--table interface``: each row trains PPO (shared policy, the training family, ``--timesteps``
steps, seed 0) with one more option of [`envs.interface`][] than the row above.
``--table learners``: each row trains one algorithm with the chosen interface for about the same
wall time (its steps in `LEARNERS`).  Every run is scored on the paper scenario and on the
validation scenarios.  Results go to ``docs/results/<table>_ablation.{json,md}`` after every row
(atomically); a rerun skips rows already recorded with the same settings.

    python experiments/ablate_interface.py --table interface --timesteps 1500000
    python experiments/ablate_interface.py --table learners
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path
from typing import Any

ROWS: list[tuple[str, dict[str, Any]]] = [
    ("first round: raw observation, torque, quadratic reward", {}),
    ("+ log reward", {"reward": "log"}),
    ("+ tracking error, integral, history", {"reward": "log", "observation": "tracking"}),
    ("+ accelerations through nominal An⁻¹", {"reward": "log", "observation": "tracking", "action": "accel"}),
    ("+ incremental action", {"reward": "log", "observation": "tracking", "action": "accel", "incremental": True}),
    ("tracking, torque, incremental (model-free)", {"reward": "log", "observation": "tracking", "incremental": True}),
    # credit rows: the chosen design (row 4) with one ingredient taken out
    ("row 4 without the error integral (z_max = 1e-9)",
     {"reward": "log", "observation": "tracking", "action": "accel", "integral_limit": 1e-9}),
    ("row 4 without the error history (history 0)",
     {"reward": "log", "observation": "tracking", "action": "accel", "history": 0}),
    ("row 4 with the quadratic reward", {"observation": "tracking", "action": "accel"}),
]
CHOSEN = {"reward": "log", "observation": "tracking", "action": "accel"}
#: (row name, algorithm, steps, hyperparameter overrides): about 4 minutes of training each on 2 cores.
LEARNERS: list[tuple[str, str, int, dict[str, Any]]] = [
    ("PPO", "ppo", 3_000_000, {}),
    ("RecurrentPPO (LSTM)", "recurrentppo", 300_000, {}),
    ("SAC", "sac", 200_000, {}),
    ("TQC", "tqc", 150_000, {}),
    ("CrossQ", "crossq", 150_000, {}),
    ("TD3", "td3", 200_000, {}),
]


def score(run: Path) -> dict[str, float]:
    """Paper-scenario score (mean RMSE over robots and wheels, rad/s) and the run's best validation score."""
    from agents.loading import load_policy
    from envs.scenarios import paper_scenario
    from evaluation.rollout import rollout
    from evaluation.scoring import episode_metrics

    scenario = paper_scenario()
    traj = rollout(load_policy("ablation", run), [scenario], [scenario.seed])
    rec = episode_metrics(traj, 0)
    meta = json.loads((run / "meta.json").read_text())
    return {"paper": float("inf") if rec["failed"] else float(rec["score"]),
            "validation": float(meta["best"]["score"]), "wall_time_s": float(meta["wall_time_s"]),
            "steps": int(meta["steps_done"])}


def _rows(table: str, timesteps: int) -> list[tuple[str, dict[str, Any]]]:
    if table == "interface":
        return [(name, {"algo": "ppo", "timesteps": timesteps, "interface": it}) for name, it in ROWS]
    return [(name, {"algo": algo, "timesteps": steps, "interface": CHOSEN, "hyperparams": hp})
            for name, algo, steps, hp in LEARNERS]


def main() -> None:
    """Train and score every row not yet recorded (module docstring)."""
    from agents.training import TrainConfig, train
    from common.io import atomic_write_text

    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--table", choices=["interface", "learners"], default="interface")
    p.add_argument("--timesteps", type=int, default=1_500_000, help="steps per row of the interface table")
    args = p.parse_args()
    out = Path(f"docs/results/{args.table}_ablation")
    path = out.with_suffix(".json")
    done: dict[str, Any] = json.loads(path.read_text()) if path.is_file() else {}
    rows = _rows(args.table, args.timesteps)
    for name, cfg in rows:
        key = json.dumps(cfg, sort_keys=True)
        if done.get(name, {}).get("key") == key:
            continue
        with tempfile.TemporaryDirectory() as tmp:
            run = train(TrainConfig(**cfg, out=Path(tmp), name="run", eval_freq=max(cfg["timesteps"] // 15, 1000),
                                    checkpoint_freq=0, progress_bar=False, tensorboard=False))
            done[name] = {"key": key, **cfg, **score(run),
                          "validation_history": json.loads((run / "validation.json").read_text())}
        print(name, done[name]["paper"], flush=True)
        atomic_write_text(path, json.dumps(done, indent=1))
        head = "change (PPO, shared policy, training family, seed 0)" if args.table == "interface" else \
            f"algorithm (interface {CHOSEN}, shared policy, seed 0)"
        lines = [f"| {head} | paper score [rad/s] | validation [rad/s] | steps | wall [s] |", "|---|---|---|---|---|"]
        lines += [f"| {n} | {r['paper']:.4f} | {r['validation']:.4f} | {r['steps']:,} | {r['wall_time_s']:.0f} |"
                  for n, _ in rows if (r := done.get(n))]
        atomic_write_text(out.with_suffix(".md"), "\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
