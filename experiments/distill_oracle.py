"""Learning offline what the RHONN learns online, by supervision: a residual over nominal FL distilled from the truth.

    python experiments/distill_oracle.py [--teacher lumped|oracle] [--lumped] [--iterations 5] [--steps 3000]
                                         [--width 64] [--out runs/distill_oracle] [--commit]

A residual over ``nominal-fl`` (β = 1.0 and the interface of the shipped ``nominal-fl+ppo``: tracking observation,
accelerations through An⁻¹; ``--lumped`` adds the one-step measured lumped uncertainty to what it observes) can be
told at every step of a simulation which correction it should add (normalized accelerations, clipped to [−1, 1]):

* ``--teacher lumped`` (the default): the RHONN's own target.  The paper's law is nominal FL with b̂ in place of
  b_n(ω); with b̂ the true lumped uncertainty ξ of the last step (``truth[..., TRUTH.lumped]``: b + (A − An)τ + d)
  the correction is u* = −(ξ − b_n(ω)) / (β a_max), ω the measured speeds the base used;
* ``--teacher oracle``: the oracle's action (``oracle*``: the true A, b, d and ω), u* = An (a_oracle − a_base)
  τ_max / (β a_max).

So what the RHONN estimates online can be learned offline without a reward: DAgger (Ross, Gordon & Bagnell, 2011)
runs the training family (64 episodes of the sampler, seeds of their own, never a validation or heldout one) for
``--steps`` control steps, labels every visited state with u*, fits the 64×64 tanh actor of the shipped residual
(observations standardized by the data, mean squared error, Adam, 30 epochs) on everything collected so far, and
runs the next iteration with the student in the loop (iteration 0 with the teacher itself: behaviour cloning).

Each iteration's student is scored as the leaderboard scores a policy ([`evaluation.scoring.episode_metrics`][]
of an [`agents.policy.SB3Policy`][] holding it) on the paper scenario and the ``nominal`` one, and its fit on
its own data is reported as R² (1 − MSE / variance of u*).  A run writes its rows to ``--out``
(``distill_oracle.{json,md}`` there, default ``runs/distill_oracle``); the committed results,
``docs/results/distill_oracle.{json,md}``, change only with ``--commit`` (an explicit step, never a side effect
of trying options).  ``--iterations`` is an integer >= 0, ``--steps``, ``--width`` integers >= 1, ``--seed`` >= 0.
"""

from __future__ import annotations

import argparse
import json
import time
import types
from pathlib import Path
from typing import Any

import numpy as np

from common.cli_args import OneLineParser, nonnegative_int, positive_int
from common.io import atomic_write_text

ROOT = Path(__file__).resolve().parents[1]
BETA = 1.0
EPISODES = 64
SEED = 4242  # the DAgger runs' sampler seeds: SEED + iteration (validation seeds are VALIDATION_SEEDS, heldout its own)


def interface(lumped: bool) -> Any:
    """The shipped ``nominal-fl+ppo``'s interface (agents/shipped.yml), with the measured lumped uncertainty or not."""
    from envs.interface import Interface

    return Interface(observation="tracking", action="accel", reward="log", sigma=0.02, lumped=lumped)


def environment(scenario: str, episodes: int, seed: int, lumped: bool) -> tuple[Any, Any]:
    """The residual's training VecEnv over ``scenario`` (``random``: the training family) and the oracle teacher."""
    from agents.training import TrainConfig, make_env
    from controllers.base import ControlContext
    from controllers.classical import make

    env = make_env(TrainConfig(residual="nominal-fl", residual_scale=BETA, scenario=scenario), episodes, seed,
                   interface(lumped))
    return env, make("oracle", ControlContext.from_scenario(env.core.scenarios[0]))


def oracle_action(env: Any, oracle: Any) -> np.ndarray:
    """The oracle's normalized action (B, N, 2) on the env's current state (it reads the ground truth)."""
    from controllers.base import observation_for

    return np.clip(np.asarray(oracle.act(observation_for(oracle, env.core.observation), env.core.truth), float), -1, 1)


def label(env: Any, action: np.ndarray) -> np.ndarray:
    """u* (B·N, 2): the policy output that makes the residual's action ``action`` (B, N, 2) (``--teacher oracle``)."""
    tau = (action - env._base) * env.io.limit[:, None, None]  # the torque correction [N·m]
    return np.clip(tau @ (env.io.An / env.interface.accel_scale).T / BETA, -1.0, 1.0).reshape(-1, 2)


def lumped_label(env: Any) -> np.ndarray:
    """u* (B·N, 2) = −(ξ − b_n(ω)) / (β a_max): the base's b_n replaced by the true lumped uncertainty (``lumped``)."""
    from envs.fields import TRUTH

    xi = env.core.truth[..., TRUTH.lumped]
    return np.clip(-(xi - env.base.estimate) / (BETA * env.interface.accel_scale), -1.0, 1.0).reshape(-1, 2)


def target(env: Any, oracle: Any, teacher: str) -> np.ndarray:
    """The label of the env's current state by ``teacher`` (module docstring)."""
    return lumped_label(env) if teacher == "lumped" else label(env, oracle_action(env, oracle))


def collect(student: Any, steps: int, seed: int, lumped: bool, teacher: str) -> tuple[np.ndarray, np.ndarray]:
    """(observations, labels) of ``steps`` control steps of 64 episodes, the student acting (None: the teacher)."""
    env, oracle = environment("random", EPISODES, seed, lumped)
    obs = env.reset()
    oracle.reset()
    xs, ys = [], []
    for _ in range(steps):
        y = target(env, oracle, teacher)
        xs.append(obs.copy())
        ys.append(y)
        action = y if student is None else student(obs)
        obs, _, done, _ = env.step(action.astype(np.float32))
        if done.any():
            oracle.reset(np.flatnonzero(done.reshape(EPISODES, -1).any(axis=1)))
    return np.concatenate(xs), np.concatenate(ys)


def fit(x: np.ndarray, y: np.ndarray, seed: int, epochs: int = 30, width: int = 64) -> tuple[Any, float]:
    """A width×width tanh MLP fitted to (x, y) on standardized inputs, and its R² on them."""
    import torch

    torch.manual_seed(seed)
    mean, std = x.mean(axis=0), x.std(axis=0) + 1e-6
    net = torch.nn.Sequential(torch.nn.Linear(x.shape[1], width), torch.nn.Tanh(), torch.nn.Linear(width, width),
                              torch.nn.Tanh(), torch.nn.Linear(width, 2))
    opt = torch.optim.Adam(net.parameters(), 1e-3)
    xt = torch.as_tensor((x - mean) / std, dtype=torch.float32)
    yt = torch.as_tensor(y, dtype=torch.float32)
    for epoch in range(epochs):
        for group in opt.param_groups:  # annealed to 1e-5
            group["lr"] = 1e-3 * (1 - epoch / epochs) + 1e-5
        perm = torch.randperm(len(xt))
        for i in range(0, len(xt), 1024):
            idx = perm[i:i + 1024]
            loss = ((net(xt[idx]) - yt[idx]) ** 2).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
    with torch.no_grad():
        r2 = 1.0 - float(((net(xt) - yt) ** 2).mean()) / float(yt.var())
    student = types.SimpleNamespace(net=net, mean=mean, std=std)
    return student, r2


def act(student: Any) -> Any:
    """The student's deterministic output (rows, 2) of raw observations (rows, F)."""
    import torch

    def run(obs: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            return student.net(torch.as_tensor((obs - student.mean) / student.std, dtype=torch.float32)).numpy()
    return run


def as_policy(student: Any, lumped: bool) -> Any:
    """The student as an [`agents.policy.SB3Policy`][]: what the leaderboard scores and `ship` writes.

    Its model is a PPO model whose actor is the student; its normalizer a ``VecNormalize`` holding the student's
    input statistics.
    """
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    from agents.policy import SB3Policy
    from controllers.base import ControlContext
    from controllers.classical import make

    env, _ = environment("paper", 1, 0, lumped)
    width = student.net[0].out_features
    model = PPO("MlpPolicy", env, policy_kwargs={"net_arch": [width, width]}, device="cpu", n_steps=64, batch_size=64)
    with torch.no_grad():
        for dst, src in ((model.policy.mlp_extractor.policy_net[0], student.net[0]),
                         (model.policy.mlp_extractor.policy_net[2], student.net[2]), (model.policy.action_net,
                                                                                     student.net[4])):
            dst.weight.copy_(src.weight)
            dst.bias.copy_(src.bias)
    normalizer = VecNormalize(env, norm_obs=True, norm_reward=False, clip_obs=1e9, epsilon=0.0)
    normalizer.obs_rms.mean = student.mean.astype(float)
    normalizer.obs_rms.var = student.std.astype(float) ** 2
    normalizer.training = False
    context = ControlContext()
    return SB3Policy("distilled", model, normalizer, "shared", None, make("nominal-fl", context), BETA, context,
                     interface(lumped), "wheel_speed", "torque")


def ship(folder: Path, policy: Any, meta: dict[str, Any]) -> None:
    """Write ``folder``: the student's `as_policy` as a shipped model, ``meta.json`` holding both files' sha256.

    ``model.zip`` is its SB3 PPO model (the actor is the student; the rest is PPO's initialization, unused);
    ``vecnormalize.json`` its ``VecNormalize``'s statistics ([`agents.normalization`][]).
    """
    import io

    from agents import normalization
    from agents.runs import record_hashes

    folder.mkdir(parents=True)
    buffer = io.BytesIO()
    policy.model.save(buffer)
    (folder / "model.zip").write_bytes(buffer.getvalue())
    normalization.write(policy.normalizer, folder / "vecnormalize.json")
    record_hashes(folder, meta, ["model.zip", "vecnormalize.json"])


def score(policy: Any) -> dict[str, float]:
    """The leaderboard score [rad/s] of ``policy`` on the paper and nominal scenarios."""
    from envs.scenarios import load_scenario, paper_scenario
    from evaluation.rollout import rollout
    from evaluation.scoring import episode_metrics

    out = {}
    for name, scenario in (("paper", paper_scenario()), ("nominal", load_scenario("nominal"))):
        rec = episode_metrics(rollout(policy, [scenario], [scenario.seed]), 0)
        out[name] = float("inf") if rec["failed"] else float(rec["score"])
    return out


def main(argv: list[str] | None = None) -> None:
    """Run DAgger and record each iteration (module docstring)."""
    p = OneLineParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--iterations", type=nonnegative_int, default=5,
                   help="DAgger iterations after behaviour cloning (default 5)")
    p.add_argument("--steps", type=positive_int, default=3000, help="control steps of 64 episodes per iteration")
    p.add_argument("--lumped", action="store_true", help="the one-step measured lumped uncertainty observed too")
    p.add_argument("--teacher", choices=("lumped", "oracle"), default="lumped", help="what labels a state")
    p.add_argument("--width", type=positive_int, default=64,
                   help="hidden layer width of the student (default 64, PPO's)")
    p.add_argument("--out", type=Path, default=Path("runs") / "distill_oracle",
                   help="folder of this run's rows (distill_oracle.json, .md; default runs/distill_oracle)")
    p.add_argument("--commit", action="store_true",
                   help="write the rows into the committed docs/results/distill_oracle.{json,md} instead of --out")
    p.add_argument("--ship", action="store_true",
                   help="instead of a results row: keep the iteration of the best validation score (the 16 validation "
                        "episodes) and write it to --dest/seed<--seed> as a shipped model")
    p.add_argument("--seed", type=nonnegative_int, default=0, help="with --ship: the training seed (data and fit)")
    p.add_argument("--dest", type=Path, default=ROOT / "agents" / "pretrained" / "nominal-fl+dagger")
    args = p.parse_args(argv)
    if args.out.exists() and not args.out.is_dir():
        p.error(f"argument --out: {args.out} is a file, not a folder")
    import torch

    from agents.training import validation_scenarios
    from agents.validation import validation_score
    from common.io import provenance

    torch.set_num_threads(1)
    variant = f"teacher {args.teacher}, " + ("lumped observed" if args.lumped else "the shipped interface") \
        + (f", {args.width}×{args.width}" if args.width != 64 else "")
    folder = args.dest / f"seed{args.seed}"
    if args.ship and folder.exists():
        raise SystemExit(f"{folder} already exists; remove it to ship this seed again")
    validation = validation_scenarios(16) if args.ship else []
    rows: list[dict[str, Any]] = []
    xs, ys = [], []
    student: Any = None
    best: tuple[tuple[float, float], int, Any] | None = None
    start = time.time()
    for k in range(args.iterations + 1):
        x, y = collect(None if student is None else act(student), args.steps, SEED + 1000 * args.seed + k,
                       args.lumped, args.teacher)
        xs.append(x)
        ys.append(y)
        student, r2 = fit(np.concatenate(xs), np.concatenate(ys), seed=1000 * args.seed + k, width=args.width)
        policy = as_policy(student, args.lumped)
        row = {"iteration": k, "samples": int(sum(len(v) for v in xs)), "r2": r2, **score(policy),
               "wall_time_s": time.time() - start}
        if args.ship:
            value, failed = validation_score(policy, validation)
            row |= {"score": value, "failure_rate": failed}
            if best is None or (failed, value) < best[0]:
                best = ((failed, value), k, policy)
        rows.append(row)
        print(json.dumps(row), flush=True)
    command = (f"python experiments/distill_oracle.py --teacher {args.teacher}" + (" --lumped" if args.lumped else "")
               + (f" --iterations {args.iterations}" if args.iterations != 5 else "")
               + (f" --steps {args.steps}" if args.steps != 3000 else "")
               + (f" --width {args.width}" if args.width != 64 else ""))
    if not args.ship:
        folder = ROOT / "docs" / "results" if args.commit else args.out
        write(variant, {"command": command, "rows": rows}, folder)
        print(f"rows written to {folder / 'distill_oracle.json'}" + ("" if args.commit else
              " (the committed results change only with --commit)"))
        return
    assert best is not None
    (failed, value), kept, policy = best
    recipe = {"learner": "dagger", "teacher": args.teacher, "iterations": args.iterations, "steps": args.steps,
              "episodes": EPISODES, "epochs": 30, "width": args.width, "seed": args.seed}
    # steps are robot-steps (samples), as SB3 counts PPO's: one per learning slot (robot) and control step
    meta = {"algo": "ppo", "learner": "dagger", "agent": "shared", "residual": "nominal-fl", "task": "wheel_speed",
            "residual_level": "torque", "residual_scale": BETA, "driver": None, "scenario": "random",
            "seed": args.seed, "n_envs": EPISODES, "timesteps": int(rows[-1]["samples"]),
            "hyperparams": {"normalize": {"norm_obs": True, "norm_reward": False},
                            "policy_kwargs": {"net_arch": [args.width, args.width]}},
            "config": recipe, "interface": interface(args.lumped).as_dict(),
            "command": f"{command} --ship --seed {args.seed}", "provenance": provenance(), "status": "done",
            "wall_time_s": time.time() - start, "steps_done": int(rows[-1]["samples"]),
            "kept": {"iteration": kept, "timesteps": int(rows[kept]["samples"]), "score": value,
                     "failure_rate": failed},
            "checkpoint": "best validation score (the DAgger iteration kept)",
            "validation": [{"timesteps": r["samples"], "score": r["score"], "failure_rate": r["failure_rate"],
                            "wall_time_s": r["wall_time_s"], "iteration": r["iteration"], "r2": r["r2"],
                            "paper": r["paper"], "nominal": r["nominal"]} for r in rows]}
    ship(folder, policy, meta)
    print(f"kept iteration {kept} (validation {value:.4f}); shipped to {folder}")


def write(variant: str, result: dict[str, Any], folder: Path) -> None:
    """Merge ``result`` into ``folder/distill_oracle.json`` (locked: variants run side by side), and the table."""
    from filelock import FileLock

    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "distill_oracle.json"
    committed = folder.resolve() == (ROOT / "docs" / "results").resolve()
    lock = (ROOT / "runs" if committed else folder) / "distill_oracle.lock"  # never a lock file among the results
    lock.parent.mkdir(exist_ok=True)
    with FileLock(str(lock)):
        results = {**(json.loads(path.read_text()) if path.is_file() else {}), variant: result}
        atomic_write_text(path, json.dumps(results, indent=1) + "\n")
        lines = ["# A residual over nominal FL distilled from the truth (DAgger)", "",
                 "`python experiments/distill_oracle.py [--teacher lumped|oracle] [--lumped]` (module docstring: the "
                 "method).  Iteration 0 is behaviour cloning of the teacher; each later one adds the states the "
                 "student itself visits, labelled by the teacher.  For comparison (paper / nominal): `nominal-fl` "
                 "0.0903 / 0.0013, `nominal-fl+ppo` (seed 0) 0.0155 / 0.0076, `neurorobust-nolearn` 0.0073, "
                 "`neurorobust` 0.0050 rad/s.", "",
                 "| teacher, inputs | iteration | samples | R² of the fit | paper [rad/s] | nominal [rad/s] | wall |",
                 "|---|---|---|---|---|---|---|"]
        for name, res in results.items():
            for r in res["rows"]:
                lines.append(f"| {name} | {r['iteration']} | {r['samples']:,} | {r['r2']:.3f} | {r['paper']:.4f} | "
                             f"{r['nominal']:.4f} | {r['wall_time_s'] / 60:.1f} min |")
        atomic_write_text(path.with_suffix(".md"), "\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
