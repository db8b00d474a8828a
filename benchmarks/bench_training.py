"""PPO training speed on LeaderFollower-v0 against Pendulum-v1 with the same settings, in one run.

Both sides: stable-baselines3 PPO, MlpPolicy [64, 64], n_envs = 8, n_steps = 256,
batch_size = 256, n_epochs = 4, CPU, one torch thread, the same number of timesteps.
LeaderFollower-v0 runs through its native batched SB3 VecEnv (8 episodes, one kernel call per
step); Pendulum-v1 through SB3's DummyVecEnv of 8 ``gymnasium.make`` envs.  Ours is measured
three ways: the raw interface, the shipped learned policies' interface (tracking observation,
accelerations through the nominal model, log reward) on the same VecEnv, and that interface through
``AgentVecEnv`` (what ``train.py`` trains on: 8 episodes × 2 robots as 16 learning slots of one shared
policy).  Target: every ratio (ours / Pendulum) >= 0.8.  Rounds alternate; the median is reported.

Usage: ``python benchmarks/bench_training.py [--timesteps 20480] [--rounds 3] [--out FILE]``.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import torch
from machine import write_results
from stable_baselines3 import PPO
from stable_baselines3.common.env_util import make_vec_env

from agents.vec_env import AgentVecEnv
from envs.sb3_vec_env import LeaderFollowerSB3VecEnv
from envs.scenarios import paper_scenario

SHIPPED = {"observation": "tracking", "action": "accel", "reward": "log"}

SETTINGS: dict[str, Any] = {"n_steps": 256, "batch_size": 256, "n_epochs": 4, "policy_kwargs": {"net_arch": [64, 64]}}
N_ENVS = 8


def steps_per_second(env, timesteps: int) -> float:
    model = PPO("MlpPolicy", env, seed=0, device="cpu", verbose=0, **SETTINGS)
    t = time.perf_counter()
    model.learn(timesteps)
    return timesteps / (time.perf_counter() - t)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--timesteps", type=int, default=20480)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args()
    torch.set_num_threads(1)
    envs = {"raw": LeaderFollowerSB3VecEnv(N_ENVS, "paper"),
            "tracking": LeaderFollowerSB3VecEnv(N_ENVS, "paper", interface=SHIPPED),
            "training_slots": AgentVecEnv(N_ENVS, paper_scenario(), "shared", interface=SHIPPED),
            "pendulum": make_vec_env(lambda: gym.make("Pendulum-v1"), n_envs=N_ENVS, seed=0)}
    for env in envs.values():
        steps_per_second(env, 2048)  # warm up, compile the kernel
    rates: dict[str, list[float]] = {k: [] for k in envs}
    for _ in range(args.rounds):
        for k, env in envs.items():
            rates[k].append(steps_per_second(env, args.timesteps))
    med = {k: statistics.median(v) for k, v in rates.items()}
    p = med["pendulum"]
    ratios = {k: med[k] / p for k in ("raw", "tracking", "training_slots")}
    for k, r in ratios.items():
        print(f"PPO on LeaderFollower-v0 ({k}) {med[k]:.0f} steps/s, on Pendulum-v1 {p:.0f} steps/s -> ratio "
              f"{r:.2f} (target >= 0.8)")
    if args.out:  # the machine, the command and the commit are recorded beside the numbers (machine.py)
        write_results(args.out, {"leaderfollower_steps_per_s": med["raw"], "pendulum_steps_per_s": p,
                                 "ratio": ratios["raw"], "ratios": ratios, "steps_per_s": med,
                                 "interface": SHIPPED, "settings": SETTINGS, "n_envs": N_ENVS,
                                 "timesteps": args.timesteps})


if __name__ == "__main__":
    main()
