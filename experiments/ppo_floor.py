"""A learned policy's error floor: cheap levers, one at a time, seed 0, the shipped budget, recorded.

    python experiments/ppo_floor.py [--design ppo|nominal-fl+ppo|neurorobust-lp+ppo] [--timesteps 1500000] \
        [--rows NAME ...] [--refresh]

``--design ppo`` (the default): plain PPO, results in ``docs/results/ppo_floor.{json,md}``.
``--design nominal-fl+ppo``: the residual over nominal feedback linearization as first shipped (residual scale
0.5, initial log σ −1, 16 validation episodes; its first row, trained here) and one change at a time, results in
``docs/results/residual_floor.{json,md}``; every score is also split by the paper scenario's windows (nominal,
mass change 10–20 s, after it, disturbance 30–40 s, after it).  The row "β 1.0 and σ 0.02" is the design
shipped since (agents/shipped.yml).
``--design neurorobust-lp+ppo``: the residual over ``neurorobust-lp`` as shipped (β 0.05), retrained over the
current base, then its range, exploration and budget, results in ``docs/results/lp_residual_floor.{json,md}``.
A run keeps the model of its best validation (a new one must beat it by 2 %), which for a residual may be its step 0
(the base itself); the column "lowest after step 0" (``--refresh`` fills it from the run folders) is the lowest
validation score the learner reached on its own.

Each row trains plain PPO with the shipped ``ppo`` configuration (agents/shipped.yml: tracking
observation, accelerations, log reward, learning rate 3e-4 annealed to 0) and one change of its
hyperparameters (``TrainConfig.hyperparams`` / ``n_envs`` only), seed 0, into ``runs/ppo_floor/<row>/``
(a finished run is not trained again), and scores it: best validation score (the 8 validation
scenarios), the paper scenario, and the ``nominal`` scenario (the paper's reference and plant, nothing
perturbed: the floor itself).  The first row is the shipped ``ppo@seed0`` (not retrained).  A last
diagnosis splits each row's error on the nominal scenario into its slow part (below 1 Hz: a bias the
mean action leaves) and the rest (the deterministic policy's own chatter), by the power spectrum.
Results go to ``docs/results/ppo_floor.{json,md}`` after every row.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path
from typing import Any

import numpy as np
from filelock import FileLock

from common.cli_args import OneLineParser, positive_int
from common.io import atomic_write_text

ROOT = Path(__file__).resolve().parents[1]
INTERFACE = {"observation": "tracking", "action": "accel", "reward": "log"}
#: The paper scenario's windows [s]: nominal, the mass change, after it, the disturbance, after it.
WINDOWS = ((1.0, 10.0), (10.0, 20.0), (20.0, 30.0), (30.0, 40.0), (40.0, 60.0))


@dataclasses.dataclass(frozen=True)
class Design:
    """A shipped learned design and the levers tried on it."""

    name: str
    """Its ``--policy`` name (its seed 0 is the first row, not retrained)."""
    results: str
    """The stem of its results in docs/results."""
    config: dict[str, Any]
    """TrainConfig fields of the shipped design (agents/shipped.yml)."""
    rows: list[tuple[Any, ...]]
    """(row, hyperparameter overrides, n_envs or None[, a dict of other TrainConfig changes (``interface``
    entries are merged), or the steps of the row]); the first row is ``config`` itself."""
    shipped_first: bool = True
    """Whether the first row is the shipped seed 0 (not retrained); else it is trained like the others."""


#: Plain PPO's rows (run 2026-12-16 before the residual design's were added).
PPO_ROWS: list[tuple[Any, ...]] = [
    ("shipped ppo (log σ₀ = −2, γ = 0.98, 64×64, 16 envs)", {}, None),
    ("log σ₀ = −3 (less initial noise)", {"policy_kwargs": {"net_arch": [64, 64], "log_std_init": -3.0}}, None),
    ("gSDE (use_sde, state-dependent noise)", {"use_sde": True}, None),
    ("64 envs, batch 2048 (4× samples per update)", {"batch_size": 2048}, 64),
    ("γ = 0.99", {"gamma": 0.99}, None),
    ("256×256 network", {"policy_kwargs": {"net_arch": [256, 256], "log_std_init": -2.0}}, None),
    ("64 envs, batch 2048, 6 M steps (the shipped number of updates, 4× the samples)", {"batch_size": 2048}, 64,
     6_000_000),
    ("lumped (the one-step measured lumped uncertainty in the observation)", {}, None,
     {"interface": {"lumped": True}}),
    ("log σ −2 → −4.5 linearly (the noise on a schedule; learned: 0.06 at the end)", {"final_log_std": -4.5}, None),
    ("asymmetric critic (the value function reads the ground truth, the actor the measurements)", {}, None,
     {"interface": {"privileged": True}}),
    ("trained on the nominal scenario only (nothing perturbed: the floor without the family)", {}, None,
     {"scenario": "nominal"}),
    ("observations not normalized (VecNormalize on the reward only)",
     {"normalize": {"norm_obs": False, "norm_reward": True}}, None),
    ("a_max 25 rad/s² (half the action scale: finer commands, less range)", {}, None,
     {"interface": {"accel_scale": 25.0}}),
]
#: The residual's rows: what it sees of the past (error history, the error integral's leak), its budget.
RESIDUAL_ROWS: list[tuple[Any, ...]] = [
    ("nominal-fl+ppo as first shipped (β 0.5, log σ₀ −1, history 3, T_z 2 s, 16 envs)", {}, None),
    ("history 10 (the last 0.1 s of errors)", {}, None, {"interface": {"history": 10}}),
    ("T_z 20 s (an error integral that leaks 10× slower)", {}, None, {"interface": {"integral_time": 20.0}}),
    ("3 M steps (2× the budget)", {}, None, 3_000_000),
    ("σ 0.02 rad/s (the log reward steepest nearer the errors left)", {}, None, {"interface": {"sigma": 0.02}}),
    ("lumped (the one-step measured lumped uncertainty in the observation)", {}, None,
     {"interface": {"lumped": True}}),
    ("β 1.0 (corrections as large as the whole torque range)", {}, None, {"residual_scale": 1.0}),
    ("β 1.0 and lumped", {}, None, {"residual_scale": 1.0, "interface": {"lumped": True}}),
    ("β 1.0 and σ 0.02 rad/s", {}, None, {"residual_scale": 1.0, "interface": {"sigma": 0.02}}),
    ("log σ −1 → −4 linearly (the noise on a schedule, σ 0.37 → 0.018 of β; learned: 0.09 at the end)",
     {"final_log_std": -4.0}, None),
    ("critic 256×256 (the actor 64×64: a more precise value, lower-variance advantages)",
     {"policy_kwargs": {"net_arch": {"pi": [64, 64], "vf": [256, 256]}, "log_std_init": -1.0}}, None),
    ("RecurrentPPO (an LSTM of 64: its own memory of the past)", {}, None, {"algo": "recurrentppo"}),
    ("64 envs, batch 2048, 6 M steps (the shipped number of updates, 4× the samples)", {"batch_size": 2048}, 64,
     6_000_000),
    ("β 1.0, σ 0.02 and an asymmetric critic (the value function reads the ground truth, the actor the measurements)",
     {}, None, {"residual_scale": 1.0, "interface": {"sigma": 0.02, "privileged": True}}),
    ("β 1.0, σ 0.02 and SAC (off-policy, 4 gradient steps per 8 samples, 200 k steps)",
     {"gradient_steps": 4, "learning_rate": 3e-4}, None,
     {"algo": "sac", "residual_scale": 1.0, "interface": {"sigma": 0.02}}, 200_000),
    ("β 1.0, σ 0.02, trained on the nominal scenario only (nothing perturbed: the floor without the family)",
     {}, None, {"residual_scale": 1.0, "interface": {"sigma": 0.02}, "scenario": "nominal"}),
    ("β 1.0, σ 0.02, the rate 1e-4 annealed (smaller steps of the mean)", {"learning_rate": "lin_1e-4"}, None,
     {"residual_scale": 1.0, "interface": {"sigma": 0.02}}),
    ("β 1.0, σ 0.02, the rate 3e-5 annealed (smaller steps of the mean)", {"learning_rate": "lin_3e-5"}, None,
     {"residual_scale": 1.0, "interface": {"sigma": 0.02}}),
    ("β 1.0, σ 0.02, observations not normalized (VecNormalize on the reward only)",
     {"normalize": {"norm_obs": False, "norm_reward": True}}, None,
     {"residual_scale": 1.0, "interface": {"sigma": 0.02}}),
]
#: The residual over ``neurorobust-lp`` (shipped: β 0.05, log σ₀ −2, a constant rate, 1.5 M steps; no seed beat its
#: base by 2 % on validation): its range, its exploration and its budget.
LP_ROWS: list[tuple[Any, ...]] = [
    ("neurorobust-lp+ppo as shipped (β 0.05, log σ₀ −2), over the current base", {}, None),
    ("β 0.5, log σ₀ −1, the rate annealed (nominal-fl+ppo's first design)",
     {"learning_rate": "lin_3e-4", "init_log_std": -1.0}, None, {"residual_scale": 0.5}),
    ("β 1.0, σ 0.02, log σ₀ −1, the rate annealed (nominal-fl+ppo as shipped)",
     {"learning_rate": "lin_3e-4", "init_log_std": -1.0}, None, {"residual_scale": 1.0, "interface": {"sigma": 0.02}}),
    ("β 0.5, log σ₀ −1, the rate annealed, 4.5 M steps (3× the budget)",
     {"learning_rate": "lin_3e-4", "init_log_std": -1.0}, None, {"residual_scale": 0.5}, 4_500_000),
]
DESIGNS = {
    "ppo": Design("ppo", "ppo_floor", {"hyperparams": {"learning_rate": "lin_3e-4"}}, PPO_ROWS),
    "nominal-fl+ppo": Design("nominal-fl+ppo", "residual_floor",
                             {"residual": "nominal-fl", "residual_scale": 0.5, "eval_episodes": 16,
                              "hyperparams": {"learning_rate": "lin_3e-4", "init_log_std": -1.0}}, RESIDUAL_ROWS,
                             shipped_first=False),
    "neurorobust-lp+ppo": Design("neurorobust-lp+ppo", "lp_residual_floor",
                                 {"residual": "neurorobust-lp", "eval_episodes": 16}, LP_ROWS, shipped_first=False),
}


def slug(row: str) -> str:
    """A folder name for ``row``."""
    return "".join(c if c.isalnum() else "_" for c in row.split("(")[0].strip()).strip("_")[:40]


def train_row(design: Design, row: str, overrides: dict[str, Any], n_envs: int | None,
              changes: dict[str, Any], timesteps: int) -> Path:
    """The run folder of ``row`` (trained here unless finished; the first row is the shipped seed 0)."""
    if row == design.rows[0][0] and design.shipped_first:
        return ROOT / "agents" / "pretrained" / design.name / "seed0"
    from agents.runs import read_meta
    from agents.training import TrainConfig, resume_config, train

    run = ROOT / "runs" / design.results / slug(row)
    if run.is_dir() and (run / "meta.json").is_file():
        if read_meta(run).get("status") == "done":
            return run
        return train(resume_config(run, progress_bar=False, tensorboard=False, print_validation=False))
    fields = {"algo": "ppo", **design.config, **{k: v for k, v in changes.items() if k != "interface"}}
    interface = {**INTERFACE, **changes.get("interface", {})}
    fields["hyperparams"] = {**design.config.get("hyperparams", {}), **overrides}
    config = TrainConfig(timesteps=timesteps, seed=0, n_envs=n_envs,
                         interface=interface, out=run.parent, name=run.name,
                         progress_bar=False, tensorboard=False, print_validation=False,
                         command=f"python experiments/ppo_floor.py --design {design.name}  # row {row!r}", **fields)
    return train(config)


def tracking_error(traj: Any) -> np.ndarray:
    """The true tracking error ω − target (T, N, 2) [rad/s] of a one-episode trajectory."""
    return (traj.omega[:, 0] - traj.target[:, 0]).astype(float)


def error_split(traj: Any, dt: float, cutoff_hz: float = 1.0) -> tuple[float, float]:
    """(RMS of the error's part below ``cutoff_hz``, RMS of the rest) [rad/s], every robot and wheel, after 1 s."""
    e = tracking_error(traj)[int(1.0 / dt):]  # the start transient cut
    spec = np.fft.rfft(e - 0.0, axis=0)
    freq = np.fft.rfftfreq(e.shape[0], dt)
    slow = np.fft.irfft(np.where((freq <= cutoff_hz)[:, None, None], spec, 0), n=e.shape[0], axis=0)
    fast = e - slow
    return float(np.sqrt(np.mean(slow**2))), float(np.sqrt(np.mean(fast**2)))


def print_windows(names: list[str]) -> None:
    """Print each policy's paper score and its RMS error by window (`WINDOWS`) as a markdown table."""
    import policies
    from envs.scenarios import paper_scenario
    from evaluation.rollout import rollout
    from evaluation.scoring import episode_metrics

    scenario = paper_scenario()
    print("| policy | paper [rad/s] | " + " | ".join(f"{a:g}–{b:g} s" for a, b in WINDOWS) + " |")
    print("|---|---|" + "---|" * len(WINDOWS))
    for name in names:
        traj = rollout(policies.make(name), [scenario], [scenario.seed])
        windows = " | ".join(f"{w:.4f}" for w in window_rms(traj, scenario.control_dt))
        print(f"| `{name}` | {episode_metrics(traj, 0)['score']:.4f} | {windows} |", flush=True)


def print_episodes(names: list[str], n: int) -> None:
    """Print each policy's score on each of the first ``n`` validation episodes (with their noise and delay)."""
    import policies
    from agents.training import validation_scenarios
    from evaluation.rollout import rollout
    from evaluation.scoring import episode_metrics

    scenarios = validation_scenarios(n)
    scores = {}
    for name in names:
        traj = rollout(policies.make(name), scenarios)
        records = [episode_metrics(traj, b) for b in range(n)]
        scores[name] = [float("inf") if r["failed"] else float(r["score"]) for r in records]
    print("| episode | noise [rad/s] | delay [steps] | " + " | ".join(f"`{m}`" for m in names) + " |")
    print("|---|---|---|" + "---|" * len(names))
    for b, s in enumerate(scenarios):
        print(f"| {b} | {s.sensor_noise:.3f} | {s.measurement_delay} | "
              + " | ".join(f"{scores[m][b]:.4f}" for m in names) + " |")
    print("| mean | | | " + " | ".join(f"{np.mean(scores[m]):.4f}" for m in names) + " |")


def window_rms(traj: Any, dt: float) -> list[float]:
    """RMS tracking error [rad/s] over each of `WINDOWS`, every robot and wheel."""
    e = tracking_error(traj)
    t = np.arange(e.shape[0]) * dt
    return [float(np.sqrt(np.mean(e[(t >= a) & (t < b)] ** 2))) for a, b in WINDOWS]


def lowest_learned(run: Path) -> float | None:
    """The lowest validation score of ``run`` after step 0 (its ``validation.json``), None without one."""
    history = run / "validation.json"
    learned = [float(e["score"]) for e in json.loads(history.read_text()) if e["timesteps"] > 0] \
        if history.is_file() else []
    return min(learned) if learned else None


def results_path(design: Design) -> Path:
    """docs/results/<stem>.json of ``design`` (its table: the same stem, .md)."""
    return (ROOT / "docs" / "results" / design.results).with_suffix(".json")


def score(run: Path) -> dict[str, float]:
    """Validation (recorded best), paper and nominal scores, the nominal error's slow and fast parts, wall time."""
    from agents.loading import load_policy
    from envs.scenarios import load_scenario, paper_scenario
    from evaluation.rollout import rollout
    from evaluation.scoring import episode_metrics

    meta = json.loads((run / "meta.json").read_text())
    best = meta.get("best") or meta["kept"]  # a run folder records ``best``, a shipped model ``kept``
    out: dict[str, float] = {"validation": float(best["score"]), "steps": int(meta.get("steps_done") or 0),
                             "wall_time_s": float(meta["wall_time_s"])}
    learned = lowest_learned(run)  # what the learner reached on its own: a residual's best may be its step 0
    if learned is not None:
        out["validation_learned"] = learned
    for name, scenario in (("paper", paper_scenario()), ("nominal", load_scenario("nominal"))):
        traj = rollout(load_policy("floor", run), [scenario], [scenario.seed])
        rec = episode_metrics(traj, 0)
        out[name] = float("inf") if rec["failed"] else float(rec["score"])
        if name == "paper":
            out["paper_windows"] = window_rms(traj, scenario.control_dt)
        if name == "nominal":
            out["nominal_slow"], out["nominal_fast"] = error_split(traj, scenario.control_dt)
    return out


def table(results: dict[str, dict[str, float]]) -> str:
    """The markdown table of ``results``."""
    windowed = any("paper_windows" in r for r in results.values())
    extra = " paper by window: " + ", ".join(f"{a:g}–{b:g} s" for a, b in WINDOWS) + " [rad/s] |" if windowed else ""
    learned = any("validation_learned" in r for r in results.values())
    after = " lowest after step 0 [rad/s] |" if learned else ""
    lines = ["| change (one at a time, seed 0) | validation [rad/s] |" + after + " paper [rad/s] |" + extra +
             " nominal [rad/s] | nominal error < 1 Hz / > 1 Hz [rad/s] | steps | wall |",
             "|---|---|---|" + "---|" * (windowed + learned) + "---|---|---|---|"]
    for row, r in results.items():
        by_window = " / ".join(f"{w:.4f}" for w in r["paper_windows"]) if "paper_windows" in r else "—"
        windows = f" {by_window} |" if windowed else ""
        own = (f" {r['validation_learned']:.4f} |" if "validation_learned" in r else " — |") if learned else ""
        lines.append(f"| {row} | {r['validation']:.4f} |{own} {r['paper']:.4f} |{windows} {r['nominal']:.4f} | "
                     f"{r['nominal_slow']:.4f} / {r['nominal_fast']:.4f} | {r['steps']:,} | "
                     f"{r['wall_time_s'] / 60:.1f} min |")
    return "\n".join(lines)


def _policy_names(parser: argparse.ArgumentParser, flag: str, text: str) -> list[str]:
    """The policy names of ``--windows``/``--episodes`` (a,b,...), each one the registry knows; else one line."""
    from policies import registry

    names = [n.strip() for n in text.split(",")]
    if not all(names):
        parser.error(f"argument {flag}: expected policy names a,b,..., got {text!r}")
    try:
        return [registry.resolve(n) for n in names]
    except ValueError as err:
        parser.error(f"argument {flag}: {err}")


def main(argv: list[str] | None = None) -> None:
    """Train and score every row, writing the results after each (module docstring)."""
    p = OneLineParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--design", choices=sorted(DESIGNS), default="ppo", help="the shipped design (default ppo)")
    p.add_argument("--timesteps", type=positive_int, default=1_500_000)
    p.add_argument("--rows", nargs="*", default=None, help="row slugs to run (default: all)")
    p.add_argument("--windows", default=None, metavar="NAMES",
                   help="instead: print the paper scenario's error by window of these --policy names (a,b,...)")
    p.add_argument("--episodes", default=None, metavar="NAMES",
                   help="instead: print the score of these --policy names (a,b,...) on each validation episode")
    p.add_argument("--refresh", action="store_true",
                   help="instead: add each recorded row's lowest validation after step 0 (from its run folder) and "
                        "rewrite the table")
    args = p.parse_args(argv)
    if args.windows is not None:
        print_windows(_policy_names(p, "--windows", args.windows))
        return
    if args.episodes is not None:
        print_episodes(_policy_names(p, "--episodes", args.episodes), 16 if args.design != "ppo" else 8)
        return
    design = DESIGNS[args.design]
    known = [slug(r[0]) for r in design.rows]
    unknown = [r for r in args.rows or [] if r not in known]
    if unknown or args.rows == []:
        p.error(f"argument --rows: {unknown or 'no row'} of design {design.name}; its rows are {', '.join(known)}")
    if args.refresh:
        refresh(design)
        return
    path = results_path(design)
    results: dict[str, dict[str, float]] = json.loads(path.read_text()) if path.is_file() else {}
    for row, overrides, n_envs, *more in design.rows:
        if row in results or (args.rows and slug(row) not in args.rows):
            continue
        start = time.time()
        changes = next((m for m in more if isinstance(m, dict)), {})
        steps = next((m for m in more if isinstance(m, int)), args.timesteps)
        run = train_row(design, row, overrides, n_envs, changes, steps)
        scored = score(run)
        print(f"{row}: {scored} ({time.time() - start:.0f} s)", flush=True)
        write(design, {row: scored})


def write(design: Design, rows: dict[str, dict[str, Any]]) -> None:
    """Merge ``rows`` into the design's results (docs/results/<stem>.json, under a lock) and write its table."""
    path = results_path(design)
    what = "the plain policy" if design.name == "ppo" else f"`{design.name}`"
    head = (f"# The floor of {what}: one lever at a time\n\nCommand: `python experiments/ppo_floor.py --design "
            f"{design.name}` (rows in the script; each trains its learner, PPO unless the row says otherwise, seed 0, "
            "1.5 M steps unless its row says otherwise, on a 2-core machine shared with other jobs).\n\n")
    lock = ROOT / "runs" / f"{design.results}.lock"
    lock.parent.mkdir(exist_ok=True)
    with FileLock(str(lock)):  # rows may run in parallel processes (--rows): merge with the file
        results = {**(json.loads(path.read_text()) if path.is_file() else {}), **rows}
        order = [r[0] for r in design.rows]  # the script's order; rows another version wrote stay, last
        results = dict(sorted(results.items(), key=lambda kv: order.index(kv[0]) if kv[0] in order else len(order)))
        atomic_write_text(path, json.dumps(results, indent=1) + "\n")
        atomic_write_text(path.with_suffix(".md"), head + table(results) + "\n")


def refresh(design: Design) -> None:
    """Add the lowest validation after step 0 to recorded rows whose run folder is here, and rewrite the table."""
    path = results_path(design)
    results = json.loads(path.read_text()) if path.is_file() else {}
    rows = {}
    for row, r in results.items():
        learned = lowest_learned(ROOT / "runs" / design.results / slug(row))
        if learned is not None:
            rows[row] = {**r, "validation_learned": learned}
    write(design, rows)


if __name__ == "__main__":
    main()
