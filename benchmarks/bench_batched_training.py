"""Transitions per second of ``train.py --trainer batched`` against ``--trainer sb3``, whole processes, one run.

Both train the shipped ``ppo`` design (``--interface observation=tracking action=accel reward=log``, domain
randomization, agent shared) for ``--timesteps`` transitions (1 M: the issue's comparison) with their own
hyperparameter files (``agents/hyperparams/ppo.yml``: 16 episodes, 10 epochs of 512; ``batched_ppo.yml``),
no validation and no checkpoints while timed.  The rate is transitions / the whole process's wall time
(start, imports, the kernel's cached build, training, saving) and, beside it, / the training time recorded
in the run's ``meta.json``.  Each final model is then scored (not timed) on the 8 validation scenarios and
on the paper scenario (reset seed 0), the quality at equal transitions.  With ``--sweep``, the batched
trainer's rate against the number of episodes (slots = 2 x episodes) and threads (torch and numba) at
``--sweep-timesteps``.  The machine's load average is recorded at the start and the end: on a shared machine
the ratio, measured in one run, is the number to read, not the absolute rates.

Usage: ``python benchmarks/bench_batched_training.py [--timesteps 1000000] [--sweep] [--out FILE]``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from machine import ROOT, write_results

SHIPPED = ["observation=tracking", "action=accel", "reward=log"]


def train_process(trainer: str, timesteps: int, out: Path, name: str, extra: list[str] | None = None,
                  threads: int = 1) -> dict[str, Any]:
    """Run ``train.py`` in a fresh process; its wall time, training time and rates."""
    env = {**os.environ, "PYTHONPATH": str(ROOT), "NUMBA_NUM_THREADS": str(threads), "OMP_NUM_THREADS": str(threads),
           "MKL_NUM_THREADS": str(threads)}
    cmd = [sys.executable, str(ROOT / "train.py"), "--trainer", trainer, "--interface", *SHIPPED,
           "--timesteps", str(timesteps), "--eval-freq", "0", "--checkpoint-freq", "0", "--out", str(out),
           "--name", name, "--no-progress", "--no-tensorboard", *(extra or [])]
    start = time.perf_counter()
    done = subprocess.run(cmd, cwd=out, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - start
    if done.returncode != 0:
        raise SystemExit(f"bench_batched_training: {trainer} failed: {done.stderr.strip().splitlines()[-1:]}")
    meta = json.loads((out / name / "meta.json").read_text())
    steps = int(meta["steps_done"])
    return {"trainer": trainer, "steps": steps, "wall_s": wall, "train_s": float(meta["wall_time_s"]),
            "transitions_per_s": steps / wall, "training_transitions_per_s": steps / float(meta["wall_time_s"]),
            "slots": int(meta["slots"]), "threads": threads, "run": str(out / name)}


def quality(run: str) -> dict[str, float]:
    """The final model's validation score and failure rate (8 scenarios) and its paper-scenario score [rad/s]."""
    from agents.training import validation_scenarios
    from agents.validation import validation_score
    from controllers.base import ControlContext
    from envs.scenarios import paper_scenario
    from policies import make

    policy: Any = make(f"ppo:{Path(run) / 'model.zip'}", ControlContext())
    score, failed = validation_score(policy, validation_scenarios(8))
    paper, paper_failed = validation_score(make(f"ppo:{Path(run) / 'model.zip'}", ControlContext()),
                                           [paper_scenario()])
    return {"validation_score": score, "validation_failure_rate": failed, "paper_score": paper,
            "paper_failed": paper_failed}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--timesteps", type=int, default=1_000_000)
    parser.add_argument("--sweep", action="store_true", help="also the batched rate against episodes and threads")
    parser.add_argument("--sweep-timesteps", type=int, default=262_144)
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args()
    load_start = os.getloadavg()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        results: dict[str, Any] = {}
        for trainer in ("batched", "sb3"):
            results[trainer] = train_process(trainer, args.timesteps, folder, trainer)
            print(f"{trainer}: {results[trainer]['transitions_per_s']:,.0f} transitions/s whole process "
                  f"({results[trainer]['training_transitions_per_s']:,.0f} while training), "
                  f"{results[trainer]['wall_s']:.0f} s", flush=True)
        ratio = results["batched"]["transitions_per_s"] / results["sb3"]["transitions_per_s"]
        print(f"batched / sb3: {ratio:.2f}x whole process (target >= 8)", flush=True)
        load_end = os.getloadavg()
        for trainer in ("batched", "sb3"):
            results[trainer].update(quality(results[trainer].pop("run")))
            print(f"{trainer}: validation {results[trainer]['validation_score']:.4f} rad/s "
                  f"({100 * results[trainer]['validation_failure_rate']:.0f} % failed), paper "
                  f"{results[trainer]['paper_score']:.4f} rad/s", flush=True)
        sweep: list[dict[str, Any]] = []
        if args.sweep:
            for episodes, threads in ((64, 1), (256, 1), (1024, 1), (256, 2), (1024, 2)):
                r = train_process("batched", args.sweep_timesteps, folder, f"sweep_{episodes}_{threads}",
                                  ["--n-envs", str(episodes), "--hyperparams", f"torch_threads={threads}"], threads)
                r.pop("run")
                sweep.append({"episodes": episodes, **r})
                print(f"batched, {episodes} episodes ({r['slots']} slots), {threads} thread(s): "
                      f"{r['training_transitions_per_s']:,.0f} transitions/s while training", flush=True)
    if args.out:
        write_results(args.out, {"timesteps": args.timesteps, "ratio": ratio, "target": 8.0,
                                 "batched": results["batched"], "sb3": results["sb3"], "sweep": sweep,
                                 "load_average_start": list(load_start), "load_average_end": list(load_end),
                                 "interface": SHIPPED})


if __name__ == "__main__":
    main()
