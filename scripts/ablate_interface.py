"""The ablation behind the learned policies' design: one change at a time, same algorithm, same budget.

Each row trains PPO (shared policy, the training family, ``--timesteps`` steps, seed 0) with one
more option of :mod:`envs.interface` than the row above, then scores it on the paper scenario and
on the validation scenarios.  Results go to ``docs/results/interface_ablation.{json,md}`` after
every row (atomically); a rerun skips rows already recorded with the same settings.

    python scripts/ablate_interface.py --timesteps 1500000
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
]
OUT = Path("docs/results/interface_ablation")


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


def main() -> None:
    """Train and score every row not yet recorded (module docstring)."""
    from agents.training import TrainConfig, train
    from evaluation.io import atomic_write_text

    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--timesteps", type=int, default=1_500_000)
    p.add_argument("--algo", default="ppo")
    args = p.parse_args()
    path = OUT.with_suffix(".json")
    done: dict[str, Any] = json.loads(path.read_text()) if path.is_file() else {}
    for name, interface in ROWS:
        key = json.dumps({"algo": args.algo, "timesteps": args.timesteps, "interface": interface}, sort_keys=True)
        if done.get(name, {}).get("key") == key:
            continue
        with tempfile.TemporaryDirectory() as tmp:
            run = train(TrainConfig(algo=args.algo, timesteps=args.timesteps, interface=interface, out=Path(tmp),
                                    name="run", eval_freq=100_000, checkpoint_freq=0, progress_bar=False,
                                    tensorboard=False))
            done[name] = {"key": key, "interface": interface, **score(run)}
        print(name, done[name]["paper"], flush=True)
        atomic_write_text(path, json.dumps(done, indent=1))
        lines = [f"| change ({args.algo}, shared policy, training family, seed 0) | paper score [rad/s] | "
                 "validation [rad/s] | steps | wall [s] |", "|---|---|---|---|---|"]
        lines += [f"| {n} | {r['paper']:.4f} | {r['validation']:.4f} | {r['steps']:,} | {r['wall_time_s']:.0f} |"
                  for n, _ in ROWS if (r := done.get(n))]
        atomic_write_text(OUT.with_suffix(".md"), "\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
