"""Environment speed against Gymnasium's Pendulum-v1, measured side by side in one run.

1. One step of the PettingZoo env (1 follower, 10 RK4 sub-steps per control step) against
   one step of ``gymnasium.make("Pendulum-v1")``, with the full ground-truth infos (target: ratio
   (ours / Pendulum) <= 1) and with ``infos="minimal"`` (the lean step; target <= 0.6, issue 21).
2. Episode-steps per second of the batched env with 10 000 episodes against Gymnasium's
   ``SyncVectorEnv`` of 64 Pendulum-v1.  Target: ratio (ours / Pendulum) >= 30.  On ``--threads``
   threads (default 1, as Pendulum's side; ``benchmarks/bench_threads.py`` compares thread counts).

Rounds alternate between the two sides and the median round is reported (shared, noisy
machines).  Usage: ``python benchmarks/bench_env.py [--rounds 7] [--out benchmarks/results/env_speed.json]``.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
from machine import write_results

from envs.core import set_threads
from envs.leader_follower import parallel_env
from envs.vector_env import LeaderFollowerVectorEnv


def per_step_us(step, n: int) -> float:
    t = time.perf_counter()
    for _ in range(n):
        step()
    return (time.perf_counter() - t) / n * 1e6


def single(rounds: int, n: int) -> dict:
    def stepper(env):
        env.reset(seed=0)
        act = {a: np.zeros(2, np.float32) for a in env.agents}

        def step():
            if not env.agents:
                env.reset()
            env.step(act)

        return step

    step_ours, step_lean = stepper(parallel_env()), stepper(parallel_env(infos="minimal"))
    pend = gym.make("Pendulum-v1")
    pend.reset(seed=0)
    u = np.zeros(1, np.float32)

    def step_pend():
        _, _, term, trunc, _ = pend.step(u)
        if term or trunc:
            pend.reset()

    per_step_us(step_ours, 500), per_step_us(step_lean, 500), per_step_us(step_pend, 500)  # warm up (and compile)
    a, lean, b = [], [], []
    for _ in range(rounds):
        a.append(per_step_us(step_ours, n))
        lean.append(per_step_us(step_lean, n))
        b.append(per_step_us(step_pend, n))
    ours_us, lean_us, pend_us = statistics.median(a), statistics.median(lean), statistics.median(b)
    return {"pettingzoo_step_us": ours_us, "pendulum_step_us": pend_us, "ratio": ours_us / pend_us,
            "lean_step_us": lean_us, "lean_ratio": lean_us / pend_us}


def batched(rounds: int, n: int, num_envs: int = 10_000, sync_envs: int = 64) -> dict:
    ours = LeaderFollowerVectorEnv(num_envs)
    ours.reset(seed=0)
    act = np.zeros((num_envs, 4), np.float32)
    sync = gym.vector.SyncVectorEnv([lambda: gym.make("Pendulum-v1") for _ in range(sync_envs)])
    sync.reset(seed=0)
    u = np.zeros((sync_envs, 1), np.float32)
    per_step_us(lambda: ours.step(act), 5), per_step_us(lambda: sync.step(u), 5)
    a, b = [], []
    for _ in range(rounds):
        a.append(num_envs / (per_step_us(lambda: ours.step(act), n) * 1e-6))
        b.append(sync_envs / (per_step_us(lambda: sync.step(u), n) * 1e-6))
    ours_sps, sync_sps = statistics.median(a), statistics.median(b)
    return {"batched_episode_steps_per_s": ours_sps, "sync64_pendulum_steps_per_s": sync_sps,
            "ratio": ours_sps / sync_sps, "num_envs": num_envs}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--rounds", type=int, default=7)
    parser.add_argument("--single-only", action="store_true", help="only the single step (no 10 000-episode batch)")
    parser.add_argument("--threads", default="1", metavar="N|auto", help="threads of the batched env (default 1)")
    parser.add_argument("--out", type=Path, default=None, help="write the figures as JSON here")
    args = parser.parse_args()
    set_threads(args.threads)
    one = single(args.rounds, 5000)
    if args.single_only:
        print(f"single step : PettingZoo env {one['pettingzoo_step_us']:.2f} us (lean {one['lean_step_us']:.2f} us), "
              f"Pendulum-v1 {one['pendulum_step_us']:.2f} us -> ratios {one['ratio']:.2f}, {one['lean_ratio']:.2f}")
        return
    many = batched(args.rounds, 40)
    print(f"single step : PettingZoo env {one['pettingzoo_step_us']:.2f} us, "
          f"Pendulum-v1 {one['pendulum_step_us']:.2f} us  -> ratio {one['ratio']:.2f} (target <= 1)")
    print(f"lean step   : PettingZoo env, infos='minimal' {one['lean_step_us']:.2f} us  -> ratio "
          f"{one['lean_ratio']:.2f} (target <= 0.6)")
    print(f"batched     : {many['batched_episode_steps_per_s']:.3g} episode-steps/s (10 000 episodes), "
          f"SyncVectorEnv(64 Pendulum) {many['sync64_pendulum_steps_per_s']:.3g}  "
          f"-> ratio {many['ratio']:.1f} (target >= 30)")
    if args.out:  # the machine, the command and the commit are recorded beside the numbers (machine.py)
        write_results(args.out, {"single": one, "batched": {**many, "threads": args.threads}, "numpy": np.__version__,
                                 "gymnasium": gym.__version__})


if __name__ == "__main__":
    main()
