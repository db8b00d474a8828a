"""Evaluation speed of learned policies against a classical controller on one suite, in one run.

Each policy is evaluated as ``lf-evaluate --policy NAME --suite SUITE --seeds 1`` does (a fresh
[`harness.runner.Runner`][], no output folder), and the time reported is the runner's own
``timings_s`` entry for it: building the controllers (loading a model and checking its sha256), every
batch's rollout and scoring; not the process start-up, nor numba's compilation (a warm-up round on a
short cut of the suite runs first).  The cache of loaded models is emptied before every policy, so a
learned policy pays its loading as in a process of its own.

Target (issue 21): ``ppo`` (3 seeds) on the robustness suite at most 3× ``pid``'s time, same run.
``--predict`` also times every learned policy through SB3's ``model.predict`` (the path before
[`agents.inference`][]), as ``NAME (predict)``, for a before/after in the same run (the seed group still
steps in one rollout, [`harness.group`][], and models are still loaded once).

Rounds alternate between the policies; the median round is reported (shared, noisy machines), with the
CPU seconds beside the wall ones (a busy machine stretches the wall time of whoever it preempts).

Where a learned policy's time went before (cProfile of ``evaluate.py --policy ppo --scenario paper``, 3 seeds
of one 6 000-step episode, 48 s of rollouts under the profiler): SB3's ``predict`` 30 s (``set_training_mode``
walking 16 modules every call 9.6 s, building and validating a torch ``Normal`` 6.6 s, the actor's three
``Linear`` 2.7 s, ``obs_to_tensor``/clipping the rest), loading models 13 s (each seed built once for its
fingerprint and again for every batch, with torch's 2 threads: 0.3 s a load on a busy machine against 0.035 s
with one), the interface features 2.5 s, ``VecNormalize.normalize_obs`` 2.0 s (a deep copy per call), the
kernel 0.6 s.  ``pid`` on the same episode: its control law and the rollout's logging, about equally.

Usage (the full measurement takes a few minutes)::

    python benchmarks/bench_eval.py --out benchmarks/results/eval.json
    python benchmarks/bench_eval.py --policies all --suite heldout --rounds 1 --predict   # every policy's time
    python benchmarks/bench_eval.py --duration 5 --rounds 1                              # a quick check
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import os
import statistics
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from machine import write_results

from agents import loading, policy
from evaluation.suites import Suite, load_suite
from harness.cli import resolve_policies
from harness.runner import RunConfig, Runner
from policies import registry


def cut(suite: Suite, duration: float | None) -> Suite:
    """``suite`` with every scenario cut to its first ``duration`` seconds (None: as it is)."""
    if duration is None:
        return suite
    entries = tuple(dataclasses.replace(e, scenario=e.scenario.truncate(min(duration, e.scenario.duration)))
                    for e in suite.entries)
    return dataclasses.replace(suite, entries=entries)


@contextlib.contextmanager
def through_predict(enabled: bool) -> Iterator[None]:
    """While ``enabled``, learned policies act through SB3's ``model.predict`` (no [`agents.inference`][])."""
    if not enabled:
        yield
        return
    saved = policy.numpy_actor
    policy.numpy_actor = lambda model: None  # type: ignore[assignment]
    try:
        yield
    finally:
        policy.numpy_actor = saved


def evaluate(name: str, suite: Suite, predict: bool = False) -> tuple[float, float]:
    """(wall, CPU) seconds of ``name`` on ``suite`` (one seed per noisy scenario, no output folder).

    The wall time is the runner's own ``timings_s`` entry; the CPU time is this process's over the run
    (less sensitive to other processes on a shared machine).
    """
    loading._LOADED.clear()  # a process of its own loads its models
    with through_predict(predict):
        runner = Runner(RunConfig([name], [suite], seeds=1))
        cpu = time.process_time()
        runner.run()
        cpu = time.process_time() - cpu
    return float(runner.timings[f"{name}/{suite.name}"]), cpu


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--suite", default="robustness", help="the suite (default robustness)")
    parser.add_argument("--policies", default="pid,ppo", help="comma list or 'all' (default pid,ppo)")
    parser.add_argument("--target", default="ppo/pid", metavar="LEARNED/CLASSICAL",
                        help="the ratio reported against the target of 3 (default ppo/pid)")
    parser.add_argument("--duration", type=float, default=None, metavar="SECONDS",
                        help="cut every scenario to its first SECONDS (quick checks; default: the whole suite)")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--predict", action="store_true",
                        help="also time the learned policies through model.predict (the path before)")
    parser.add_argument("--out", type=Path, default=None, help="write the figures as JSON here")
    args = parser.parse_args()
    names = resolve_policies(args.policies)
    suite = cut(load_suite(args.suite, None), args.duration)
    learned = [n for n in names if registry.kind(n).startswith("RL")]
    variants = [(n, False) for n in names] + ([(n, True) for n in learned] if args.predict else [])
    for n, p in variants:  # warm-up: imports, numba's compilation, torch's first calls
        evaluate(n, cut(suite, 0.5), p)
    times: dict[str, list[float]] = {}
    cpu: dict[str, list[float]] = {}
    t0, load = time.perf_counter(), os.getloadavg()
    for _ in range(args.rounds):
        for n, p in variants:
            wall, used = evaluate(n, suite, p)
            times.setdefault(f"{n} (predict)" if p else n, []).append(wall)
            cpu.setdefault(f"{n} (predict)" if p else n, []).append(used)
    median = {k: statistics.median(v) for k, v in times.items()}
    median_cpu = {k: statistics.median(v) for k, v in cpu.items()}
    where = args.suite if args.duration is None else f"{args.suite} (cut to {args.duration:g} s)"
    for k, v in median.items():
        print(f"{k:>28s}: {v:7.2f} s ({median_cpu[k]:.2f} s of CPU) on {where}")
    results: dict[str, Any] = {"suite": args.suite, "suite_version": suite.version, "episodes": len(suite.entries),
                               "duration_cut_s": args.duration, "rounds": args.rounds, "seconds": median,
                               "cpu_seconds": median_cpu, "rounds_s": times, "wall_s": time.perf_counter() - t0,
                               "load_average_before": load, "load_average_after": os.getloadavg()}
    learned_name, _, classical = args.target.partition("/")
    if learned_name in median and classical in median:
        ratio = median[learned_name] / median[classical]
        results["ratio"] = {"of": args.target, "value": ratio, "cpu": median_cpu[learned_name] / median_cpu[classical],
                            "target": 3.0}
        line = f"{args.target}: {ratio:.2f} (CPU {results['ratio']['cpu']:.2f}; target <= 3)"
        if f"{learned_name} (predict)" in median:
            before = median[f"{learned_name} (predict)"] / median[classical]
            results["ratio"]["through_predict"] = before
            line += f"; through model.predict {before:.2f}"
        print(line)
    if args.out:  # the machine, the command and the commit are recorded beside the numbers (machine.py)
        write_results(args.out, results)


if __name__ == "__main__":
    main()
