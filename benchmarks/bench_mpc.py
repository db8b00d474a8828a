"""The ``mpc`` policy's cost: whole-process time of ``--policy mpc`` over ``--policy pid`` on a suite, same run.

Issue 31's target: ``python evaluate.py --policy mpc --suite robustness`` takes at most 10× the time
``python evaluate.py --policy pid --suite robustness`` takes, whole processes (start-up, imports and
numba's cached kernels included), measured in the same run.  Rounds alternate between the two and the
median round is reported, wall and CPU (the children's user + system time: a shared machine stretches
the wall time of whoever it preempts, not the CPU time).

Then, in this process, the per-step QP time of ``mpc`` on the same suite (``MPC.solve_seconds``: each
control step's QP stage for every robot of the batch, the exact unconstrained region and the OSQP
solves together) and how often the torque box was active (``MPC.osqp_solves``), per group of episodes
the runner batches together (same torque limit and chain length); the suite's limits never bind on
its plants, so the same is measured on the paper scenario at 3 mN·m, where the box is active during
the disturbance window and OSQP runs.  A step's time includes the process being preempted: on a shared
machine the tail (p99, max) is the scheduler's.

Usage (the full measurement takes a few minutes)::

    python benchmarks/bench_mpc.py --out benchmarks/results/mpc_speed.json
    python benchmarks/bench_mpc.py --rounds 1                       # a quick check
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
from machine import ROOT, write_results

import controllers
from controllers.base import ControlContext
from envs.scenarios import paper_scenario
from evaluation.rollout import rollout
from evaluation.suites import load_suite

TARGET = 10.0
SATURATED_LIMIT = 0.003
"""Torque limit [N·m] of the paper scenario whose QP timing has the box active."""


def whole_process(policy: str, suite: str) -> tuple[float, float]:
    """(wall, CPU) seconds of ``python evaluate.py --policy POLICY --suite SUITE --quiet`` in a process of its own."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    subprocess.run([sys.executable, str(ROOT / "evaluate.py"), "--policy", policy, "--suite", suite, "--quiet"],
                   check=True, cwd=ROOT, stdout=subprocess.DEVNULL)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def solve_times(scenarios: list[Any]) -> dict[str, Any]:
    """Per-step QP times of ``mpc`` on ``scenarios``, batched as the runner batches them (same limit and chain)."""
    groups: dict[tuple[float, float, int], list[Any]] = {}
    for s in scenarios:
        groups.setdefault((s.control_dt, s.torque_limit, s.followers), []).append(s)
    steps, per_robot, active, rows = [], [], [], []
    for (_, limit, followers), batch in groups.items():
        policy = controllers.make("mpc", ControlContext.from_scenario(batch[0]))
        rollout(policy, batch)
        robots = len(batch) * (followers + 1)
        seconds = np.asarray(policy.solve_seconds)  # type: ignore[attr-defined]
        solves = np.asarray(policy.osqp_solves)  # type: ignore[attr-defined]
        steps.append(seconds)
        per_robot.append(seconds / robots)
        active.append(solves / robots)
        rows.append({"torque_limit": limit, "followers": followers, "episodes": len(batch), "robots": robots,
                     "steps": int(seconds.size), "step_ms_median": 1e3 * float(np.median(seconds)),
                     "step_ms_p99": 1e3 * float(np.percentile(seconds, 99)),
                     "box_active_share": float(np.mean(solves / robots))})
    every, robot, box = np.concatenate(steps), np.concatenate(per_robot), np.concatenate(active)
    return {"step_ms": {"mean": 1e3 * float(every.mean()), "median": 1e3 * float(np.median(every)),
                        "p99": 1e3 * float(np.percentile(every, 99)), "max": 1e3 * float(every.max())},
            "per_robot_us": {"mean": 1e6 * float(robot.mean()), "median": 1e6 * float(np.median(robot)),
                             "p99": 1e6 * float(np.percentile(robot, 99))},
            "box_active_share": float(box.mean()), "groups": rows}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--suite", default="robustness", help="the suite (default robustness)")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--out", type=Path, default=None, help="write the figures as JSON here")
    args = parser.parse_args()
    os.environ.setdefault("NUMBA_NUM_THREADS", "1")
    load, t0 = os.getloadavg(), time.perf_counter()
    whole_process("pid", "paper")  # warm-up: numba's on-disk cache compiled, files in the page cache
    wall: dict[str, list[float]] = {"pid": [], "mpc": []}
    cpu: dict[str, list[float]] = {"pid": [], "mpc": []}
    for _ in range(args.rounds):
        for name in ("pid", "mpc"):
            w, c = whole_process(name, args.suite)
            wall[name].append(w)
            cpu[name].append(c)
    median = {k: statistics.median(v) for k, v in wall.items()}
    median_cpu = {k: statistics.median(v) for k, v in cpu.items()}
    ratio, ratio_cpu = median["mpc"] / median["pid"], median_cpu["mpc"] / median_cpu["pid"]
    for k in median:
        print(f"{k:>4s}: {median[k]:7.2f} s wall, {median_cpu[k]:7.2f} s CPU (whole process, --suite {args.suite})")
    print(f"mpc/pid: {ratio:.2f} wall, {ratio_cpu:.2f} CPU (target <= {TARGET:g})")
    qp = solve_times(load_suite(args.suite, None).scenarios)
    # The suite's torque limits never bind on its plants; the paper scenario at 3 mN·m does (its 7.5 rad/s²
    # step needs 3.9 mN·m on the right wheel), which times OSQP itself.
    saturated = solve_times([paper_scenario().replace(torque_limit=SATURATED_LIMIT)])
    for label, q in ((args.suite, qp), (f"paper at {SATURATED_LIMIT * 1e3:g} mN·m", saturated)):
        print(f"QP per control step on {label}: median {q['step_ms']['median']:.3f} ms, p99 "
              f"{q['step_ms']['p99']:.3f} ms, max {q['step_ms']['max']:.2f} ms; per robot median "
              f"{q['per_robot_us']['median']:.1f} us; box active on {100 * q['box_active_share']:.3f} % of robot-steps")
    results: dict[str, Any] = {"suite": args.suite, "suite_version": load_suite(args.suite, None).version,
                               "rounds": args.rounds, "seconds": median, "cpu_seconds": median_cpu,
                               "rounds_s": wall, "rounds_cpu_s": cpu,
                               "ratio": {"of": "mpc/pid", "value": ratio, "cpu": ratio_cpu, "target": TARGET},
                               "qp": qp, "qp_saturated": saturated, "saturated_torque_limit": SATURATED_LIMIT,
                               "wall_s": time.perf_counter() - t0, "load_average_before": load,
                               "load_average_after": os.getloadavg()}
    if args.out:  # the machine, the command and the commit are recorded beside the numbers (machine.py)
        write_results(args.out, results)


if __name__ == "__main__":
    main()
