"""Env-steps/s through each multi-agent client beside the bare env's, and the paper score its example reaches.

1. Throughput (one chain step = one env-step, random actions, episodes reset as they end), measured
   side by side in one run, rounds alternating between the sides (the median round is reported):
   the bare PettingZoo env (full and minimal infos), TorchRL's ``PettingZooWrapper`` rollout (full
   and minimal infos), SuperSuit's tutorial recipe (4 copies, ``num_cpus=1``), RLlib's
   ``ParallelPettingZooEnv`` and RLlib's ``MultiAgentEnvRunner.sample`` (random actions; no
   training).  All with the learnable interface of the examples, 1 follower (the paper scenario).
2. With ``--train-minutes M``: each example of ``examples/`` trains for M minutes (the training
   family), then ``lf-evaluate`` scores its ``policy.pt`` on the paper scenario beside nominal FL.

Usage: ``python benchmarks/bench_marl.py [--steps 20000] [--rounds 3] [--train-minutes 20]
[--clients supersuit,torchrl,rllib] [--out benchmarks/results/marl.json]``.  A client that is not
installed is reported as skipped.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from machine import ROOT, write_results

from envs.leader_follower import parallel_env

EXAMPLES = ROOT / "examples"
sys.path.insert(0, str(EXAMPLES))
from marl_policy import LEARNABLE  # noqa: E402  (the examples' interface, written once there)

CLIENTS = ("supersuit", "torchrl", "rllib")


def _stepper(env: Any, n: int, done: str) -> Callable[[], float]:
    """Env-steps/s of ``n`` random steps of a PettingZoo-style parallel ``env`` (reset when ``done`` ends)."""
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    acts = [dict(zip(env.possible_agents, rng.uniform(-1, 1, (2, 2)).astype(np.float32), strict=True))
            for _ in range(256)]

    def run() -> float:
        t = time.perf_counter()
        for k in range(n):
            _, _, term, trunc, _ = env.step(acts[k % 256])
            if term[done] or trunc[done]:
                env.reset()
        return n / (time.perf_counter() - t)
    return run


def bare(n: int, infos: str) -> Callable[[], float]:
    return _stepper(parallel_env(interface=LEARNABLE, infos=infos), n, "leader")


def torchrl(n: int, infos: str) -> Callable[[], float]:
    from torchrl.envs.libs.pettingzoo import PettingZooWrapper

    env = PettingZooWrapper(parallel_env(interface=LEARNABLE, infos=infos), seed=0)

    def run() -> float:
        t = time.perf_counter()
        env.rollout(n, break_when_any_done=False)
        return n / (time.perf_counter() - t)
    return run


def supersuit(n: int) -> Callable[[], float]:
    import supersuit as ss

    copies = 4
    venv = ss.concat_vec_envs_v1(ss.pettingzoo_env_to_vec_env_v1(parallel_env(interface=LEARNABLE)), copies,
                                 num_cpus=1, base_class="stable_baselines3")
    venv.venv.reset(seed=0)
    rng = np.random.default_rng(0)
    acts = rng.uniform(-1, 1, (256, venv.num_envs, 2)).astype(np.float32)

    def run() -> float:
        calls = max(1, n // copies)
        t = time.perf_counter()
        for k in range(calls):
            venv.step(acts[k % 256])
        return calls * copies / (time.perf_counter() - t)
    return run


def rllib_env(n: int) -> Callable[[], float]:
    from rllib_ppo import make_env

    return _stepper(make_env({"scenario": "paper"}), n, "__all__")


def rllib_runner(n: int) -> Callable[[], float]:
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.rllib.env.multi_agent_env_runner import MultiAgentEnvRunner
    from ray.tune.registry import register_env
    from rllib_ppo import make_env, policy_mapping_fn

    register_env("leader_follower", make_env)
    agents = make_env({"scenario": "paper"}).possible_agents
    config = (PPOConfig().environment("leader_follower", env_config={"scenario": "paper"})
              .multi_agent(policies=set(agents), policy_mapping_fn=policy_mapping_fn).debugging(seed=0))
    runner = MultiAgentEnvRunner(config=config)
    chain = len(agents)

    def run() -> float:
        t = time.perf_counter()
        runner.sample(num_timesteps=n * chain, random_actions=True)
        return n / (time.perf_counter() - t)
    return run


def throughput(steps: int, rounds: int, clients: list[str]) -> dict[str, Any]:
    """Median env-steps/s of each side (``skipped: reason`` for a client that is not installed)."""
    sides: dict[str, Callable[[], float]] = {"bare env, full infos": bare(steps, "full"),
                                             "bare env, minimal infos": bare(steps, "minimal")}
    skipped: dict[str, str] = {}
    makers: dict[str, list[tuple[str, Callable[[], Callable[[], float]]]]] = {
        "torchrl": [("TorchRL PettingZooWrapper, full infos", lambda: torchrl(steps, "full")),
                    ("TorchRL PettingZooWrapper, minimal infos", lambda: torchrl(steps, "minimal"))],
        "supersuit": [("SuperSuit concat_vec_envs_v1 (4 copies)", lambda: supersuit(steps))],
        "rllib": [("RLlib ParallelPettingZooEnv", lambda: rllib_env(steps)),
                  ("RLlib MultiAgentEnvRunner.sample (random actions)", lambda: rllib_runner(steps))]}
    for client in clients:
        for label, make in makers[client]:
            try:
                sides[label] = make()
            except ImportError as err:
                skipped[label] = f"skipped: {err}"
    for run in sides.values():  # warm up (numba, first resets)
        run()
    samples: dict[str, list[float]] = {label: [] for label in sides}
    for _ in range(rounds):
        for label, run in sides.items():
            samples[label].append(run())
    rates = {label: round(statistics.median(v), 1) for label, v in samples.items()}
    base = rates["bare env, full infos"]
    return {"steps_per_round": steps, "rounds": rounds, "env_steps_per_s": {**rates, **skipped},
            "ratio_to_bare": {label: round(r / base, 3) for label, r in rates.items()}}


EXAMPLE_OF = {"supersuit": ("supersuit_ppo.py", "SuperSuitPPO"), "torchrl": ("torchrl_mappo.py", "TorchRLMAPPO"),
              "rllib": ("rllib_ppo.py", "RLlibPPO")}


def scores(results: Path) -> dict[str, float | str]:
    """Mean score per policy of an ``lf-evaluate`` results.json, or the reason of its first failed episode."""
    records = json.loads(results.read_text())["records"]
    by: dict[str, list[float]] = {}
    failed: dict[str, str] = {}
    for r in records:
        by.setdefault(r["policy"], []).append(float(r["score"]))
        if r["failed"]:
            failed.setdefault(r["policy"], f"failed: {r['reason']}")
    return {p: failed.get(p, float(np.mean(v))) for p, v in by.items()}


def train_and_score(minutes: float, clients: list[str], runs: Path) -> dict[str, Any]:
    """Each client's example trained for ``minutes``, then scored on the paper scenario beside nominal FL."""
    out: dict[str, Any] = {"budget_minutes": minutes, "runs": str(runs)}
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(EXAMPLES), str(ROOT)]), "LF_MARL_RUNS": str(runs)}
    lf_evaluate = str(Path(sys.executable).with_name("lf-evaluate"))
    for client in clients:
        script, cls = EXAMPLE_OF[client]
        folder = runs / Path(script).stem
        t = time.monotonic()
        train = subprocess.run([sys.executable, str(EXAMPLES / script), "--minutes", str(minutes), "--out",
                                str(folder)], env=env, capture_output=True, text=True)
        if train.returncode != 0:
            out[client] = {"failed": train.stderr.strip().splitlines()[-1:] or ["(no output)"]}
            continue
        trained = time.monotonic() - t
        proc = subprocess.run([lf_evaluate, "--policy", f"marl_policy:{cls},nominal-fl", "--scenario", "paper",
                               "--quiet", "--out", str(folder / "eval")], env=env, capture_output=True, text=True)
        if proc.returncode != 0:
            out[client] = {"failed": proc.stderr.strip().splitlines()[-1:] or ["(no output)"]}
            continue
        s = scores(folder / "eval" / "results.json")
        out[client] = {"example": f"examples/{script}", "trained_s": round(trained, 1),
                       "training_log": (train.stdout.strip().splitlines() or [""])[-1],
                       "paper_score": s.get(f"marl_policy:{cls}"), "nominal_fl_paper_score": s.get("nominal-fl")}
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20_000, help="env steps per side per round")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--clients", default=",".join(CLIENTS), help=f"comma-separated subset of {CLIENTS}")
    parser.add_argument("--train-minutes", type=float, default=0.0, help="train each example this long (0: no)")
    parser.add_argument("--runs", type=Path, default=None, help="folder of the examples' runs (default: a temp dir)")
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "marl.json")
    args = parser.parse_args()
    clients = [c for c in args.clients.split(",") if c]
    unknown = sorted(set(clients) - set(CLIENTS))
    if unknown:
        parser.error(f"--clients: unknown {unknown}; choose from {list(CLIENTS)}")
    results: dict[str, Any] = {"throughput": throughput(args.steps, args.rounds, clients)}
    for label, rate in results["throughput"]["env_steps_per_s"].items():
        print(f"{label:52s} {rate if isinstance(rate, str) else f'{rate:10.0f} env-steps/s'}")
    if args.train_minutes > 0:
        runs = args.runs if args.runs is not None else Path(tempfile.mkdtemp(prefix="bench_marl_"))
        results["training"] = train_and_score(args.train_minutes, clients, runs)
        for client in clients:
            print(client, results["training"][client])
    write_results(args.out, results)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
