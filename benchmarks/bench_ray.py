"""The robustness suite serially and through Ray on this machine, with the cost of a cell, in one run.

Measured, for ``--policies`` (default ``pid,neurorobust``) on the robustness suite (40 episodes of 60 s each):

* serial: the runner as ``evaluate.py`` runs it (one batch per policy and torque limit, cell files written);
* Ray with 1 CPU and each of ``--chunks`` cells per task: the difference to serial, per episode, is what a cell
  costs on Ray (task submission, pickling the job and its records, a fresh controller per task, smaller batches);
* Ray with every CPU of this machine, same chunks: the speed-up;
* the merge: a ``--resume`` run that finds every cell and only rebuilds results.json and the leaderboards.

Ray's start (``ray.init``) is timed apart and not counted.  Usage:
``python benchmarks/bench_ray.py [--chunks 4,16] [--out benchmarks/results/ray_speed.json]``.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path
from typing import Any

import ray
from machine import write_results

from evaluation.suites import load_suite
from harness.runner import RunConfig, Runner


def _timed(config: RunConfig) -> float:
    t0 = time.perf_counter()
    Runner(config).run()
    return time.perf_counter() - t0


def main() -> None:
    """Time the four runs and write the JSON."""
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--policies", default="pid,neurorobust")
    p.add_argument("--chunks", default="4,16", help="cells per Ray task, a comma list")
    p.add_argument("--out", type=Path, default=Path("benchmarks/results/ray_speed.json"))
    args = p.parse_args()
    policies = args.policies.split(",")
    suite = load_suite("robustness")
    cpus = os.cpu_count() or 1
    chunks = [int(c) for c in args.chunks.split(",")]
    result: dict[str, Any] = {"suite": "robustness", "policies": policies, "cpus": cpus}
    with tempfile.TemporaryDirectory() as tmp:
        def config(name: str, **kw: Any) -> RunConfig:
            return RunConfig(policies, [suite], out=Path(tmp) / name, figures_for=[], **kw)

        result["serial_s"] = _timed(config("serial"))
        episodes = sum(len(cell["records"]) > 0 for cell in Runner(config("serial", resume=True)).cells.values())
        result["episodes"] = episodes
        result["ray"] = []
        for chunk in chunks:
            row: dict[str, Any] = {"chunk": chunk}
            for n in (1, cpus):
                t0 = time.perf_counter()
                ray.init(num_cpus=n, include_dashboard=False, log_to_driver=False)
                row[f"init_{n}cpu_s"] = time.perf_counter() - t0
                row[f"{n}cpu_s"] = _timed(config(f"ray{n}_{chunk}", chunk=chunk, ray="local"))
                ray.shutdown()
            row["cell_overhead_per_episode_s"] = (row["1cpu_s"] - result["serial_s"]) / episodes
            row["speedup_vs_serial"] = result["serial_s"] / row[f"{cpus}cpu_s"]
            result["ray"].append(row)
        result["merge_s"] = _timed(config("serial", resume=True))
    record = write_results(args.out, result, indent=1)  # with the machine, the command and the commit
    print(json.dumps(record, indent=1))


if __name__ == "__main__":
    main()
