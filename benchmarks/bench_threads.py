"""The batched core on one thread and on several, measured side by side in one run.

10 000 episodes of the paper scenario (1 follower, 10 RK4 sub-steps per control step), constant actions,
stepped by the serial build of the kernel and by the multi-threaded build on 1, 2 (and on every count up to
numba's ``NUMBA_NUM_THREADS``) threads, in alternating rounds; the median round is reported in episode-steps/s, with
``auto`` ([`envs.core.ThreadChoice`][]: what ``lf-evaluate`` uses by default) beside them and the load
average before and after (``os.getloadavg``, what ``uptime`` prints).  Target (issue 21): two threads at
least 1.6× one thread on an idle machine; on a shared one a second thread can lose, which is why ``auto``
measures.  "one thread" is the multi-threaded build on one thread, what large batches run on one thread once
that build is ready (it is about twice as fast as the serial build, which is reported beside it as ``serial``).
The multi-threaded build is compiled first, or loaded from numba's disk cache (not timed; its CPU seconds are
recorded as ``compile_cpu_s``).

Usage: ``python benchmarks/bench_threads.py [--episodes 10000] [--steps 40] [--rounds 7] [--out FILE]``
(``--steps 5 --rounds 1`` for a quick check).
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from pathlib import Path

from machine import write_results

from envs import core as corelib
from envs import kernel
from envs.scenarios import paper_scenario


def rate(step, args: tuple, episodes: int, steps: int) -> float:
    """Episode-steps per second of ``steps`` calls of ``step(*args)``."""
    t = time.perf_counter()
    for _ in range(steps):
        step(*args)
    return episodes * steps / (time.perf_counter() - t)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=10_000)
    parser.add_argument("--steps", type=int, default=40, help="control steps a measurement (default 40)")
    parser.add_argument("--rounds", type=int, default=7)
    parser.add_argument("--out", type=Path, default=None, help="write the figures as JSON here")
    args = parser.parse_args()
    corelib.set_threads("auto")
    core = corelib.LeaderFollowerCore(paper_scenario(), args.episodes)
    core.reset(seeds=list(range(args.episodes)))
    core.action[...] = 0.1
    kernel_args = core._kernel_args
    choice = core.threads
    counts = sorted({1, 2, corelib.max_threads()} & set(range(1, corelib.max_threads() + 1)))
    load_before = os.getloadavg()
    t0 = time.process_time()
    kernel.step_serial(*kernel_args)
    for t in counts:  # compile (the multi-threaded kernel) and warm up
        choice._call(t, kernel_args)
    compile_cpu_s = time.process_time() - t0
    rates: dict[str, list[float]] = {}
    for _ in range(args.rounds):
        rates.setdefault("serial", []).append(rate(kernel.step_serial, kernel_args, args.episodes, args.steps))
        for t in counts:
            rates.setdefault(str(t), []).append(rate(lambda *a, t=t: choice._call(t, a), kernel_args, args.episodes,
                                                     args.steps))
        rates.setdefault("auto", []).append(rate(choice.step, kernel_args, args.episodes, args.steps))
    median = {k: statistics.median(v) for k, v in rates.items()}
    load_after = os.getloadavg()
    one = median["1"]
    for k, v in median.items():
        label = k if k in ("auto", "serial") else f"{k} thread{'s' if k != '1' else ''}"
        print(f"{label:>10s}: {v / 1e6:.2f} M episode-steps/s ({v / one:.2f}x one thread)")
    print(f"load average {load_before[0]:.2f} before, {load_after[0]:.2f} after; auto chose "
          f"{[h[0] for h in choice.history]}")
    if "2" in median:
        print(f"two threads / one: {median['2'] / one:.2f} (target >= 1.6 on an idle machine); "
              f"two threads / the serial build: {median['2'] / median['serial']:.2f}")
    if args.out:  # the machine, the command and the commit are recorded beside the numbers (machine.py)
        write_results(args.out, {"episodes": args.episodes, "steps_per_measurement": args.steps, "rounds": args.rounds,
                                 "episode_steps_per_s": median, "rounds_episode_steps_per_s": rates,
                                 "ratio_two_to_one": median["2"] / one if "2" in median else None,
                                 "ratio_two_to_serial": median["2"] / median["serial"] if "2" in median else None,
                                 "auto_choices": [h[0] for h in choice.history],
                                 "load_average_before": load_before, "load_average_after": load_after,
                                 "compile_cpu_s": compile_cpu_s})


if __name__ == "__main__":
    main()
