"""PPO training speed on LeaderFollower-v0 against Pendulum-v1 with the same settings, in one run.

Both sides: stable-baselines3 PPO, MlpPolicy [64, 64], n_envs = 8, n_steps = 256,
batch_size = 256, n_epochs = 4, CPU, one torch thread, the same number of timesteps.
LeaderFollower-v0 runs through its native batched SB3 VecEnv (8 episodes, one kernel call per
step); Pendulum-v1 through SB3's DummyVecEnv of 8 ``gymnasium.make`` envs.  Target: ratio
(ours / Pendulum) >= 0.8.  Rounds alternate; the median is reported.

Usage: ``python benchmarks/bench_training.py [--timesteps 20480] [--rounds 3] [--out FILE]``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.env_util import make_vec_env

from envs.vector_env import LeaderFollowerSB3VecEnv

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
    ours_env = LeaderFollowerSB3VecEnv(N_ENVS, "paper")
    pend_env = make_vec_env(lambda: gym.make("Pendulum-v1"), n_envs=N_ENVS, seed=0)
    steps_per_second(ours_env, 2048), steps_per_second(pend_env, 2048)  # warm up, compile the kernel
    ours, pend = [], []
    for _ in range(args.rounds):
        ours.append(steps_per_second(ours_env, args.timesteps))
        pend.append(steps_per_second(pend_env, args.timesteps))
    o, p = statistics.median(ours), statistics.median(pend)
    print(f"PPO on LeaderFollower-v0 {o:.0f} steps/s, on Pendulum-v1 {p:.0f} steps/s -> ratio {o / p:.2f} "
          f"(target >= 0.8)")
    if args.out:
        args.out.write_text(json.dumps({"leaderfollower_steps_per_s": o, "pendulum_steps_per_s": p, "ratio": o / p,
                                        "settings": SETTINGS, "n_envs": N_ENVS, "timesteps": args.timesteps,
                                        "date": time.strftime("%Y-%m-%d")}, indent=2))


if __name__ == "__main__":
    main()
