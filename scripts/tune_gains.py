"""Tune every classical controller's gains on the paper scenario alone, by one documented procedure.

Procedure (the same for every controller):
1. A grid over the controller's gains (``GRIDS`` below), every candidate run on the paper
   scenario in one batch (gains as per-episode arrays).
2. Candidates are admissible if the episode does not fail, the torque's total variation
   (chattering) stays within ``TV_FACTOR`` × the nominal feedback linearization's, the
   linear feedback bandwidth stays within ``BANDWIDTH_CEILING`` = 30 rad/s (a twentieth of
   the 100 Hz sampling rate in rad/s, the conservative end of the usual 1/20–1/10 rule,
   because this plant's differential-mode input gain grows fourfold when d halves, and
   4 × 30 rad/s × Δ = 1.2 stays inside the sampled loop's limit of 2), and
   the design keeps the classical margins a sampled design is fielded with: a delay margin
   of one control step (the paper scenario with one step of measurement delay must not
   fail) and a gain margin of 2, i.e. 6 dB (the paper scenario with the actuator's gain
   doubled must not fail; the differential-mode input gain of this plant varies by a factor
   of four when d halves).  A margin test passes when the run does not fail and still tracks
   at least as well as the untuned nominal FL (k = 20) does on the paper scenario, i.e. the
   loop stays well-behaved, not merely bounded.  These are admissibility tests only: the
   objective stays the paper score, on the paper scenario.
3. The admissible candidate with the best primary score wins.  Then one refinement: a grid
   of ×{0.7, 1, 1.4} around the winner on every gain, same rules.
4. The winners are written to ``controllers/gains.yaml`` with their scores.

The robust variant ``neurorobust-lp`` has its own procedure (``ROBUST_GRIDS``), designed for the
heldout family's delays and gain mismatches rather than for the paper scenario alone, and never
looking at the heldout seeds:
1. The grid is pruned by the sampled-loop analysis (:mod:`controllers.stability`): a candidate
   is kept only if its linear gain-ratio bound is at least 3 with one step of delay and at least
   2 with two (``ROBUST_BOUNDS``).
   The gain identifier's rate μ is in the grid, its ε and projection are fixed (``ROBUST_FIXED``,
   reasons in :mod:`controllers.input_gain`); the analysis region is the fixed-gain loop's, which
   must cover the common case by itself: the identifier is the net beyond it.
2. Admissible if, on the paper scenario, it does not fail and every robot's RMSE is at most
   ``PAPER_FACTOR`` = 0.25 × nominal FL's (the bar the paper's controller meets), and the margins
   hold on the real plant with two steps of measurement delay, with the actuator gain ×3, and with
   both at once (each not failing and tracking at least as well as untuned nominal FL), chatter
   within ``TV_FACTOR``.
3. Among those, the fewest failures and then the lowest IQM of the primary score on
   ``ROBUST_VALIDATION`` = 100 scenarios of the heldout family drawn from
   :data:`envs.randomize.VALIDATION_SEEDS` (enough to see a 1 % failure rate) wins.  No refinement step.

The oracle is not tuned (k = 20, docs/model.md §7; it is the bound, tracking to 5e-4 rad/s).
Usage: ``python scripts/tune_gains.py [--only NAME ...]``.
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import time
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from scipy.stats import trim_mean

from common.io import atomic_write_text
from common.safe_yaml import load_yaml
from controllers.base import ControlContext
from controllers.classical import CLASSES as _CLASSES
from controllers.classical import GAINS_FILE, option_defaults
from envs.scenarios import paper_scenario
from evaluation.rollout import rollout
from evaluation.scoring import episode_metrics

TV_FACTOR = 3.0
BANDWIDTH_CEILING = 30.0  # rad/s
MARGIN_DELAY = 1  # control steps
MARGIN_GAIN = 2.0  # 6 dB
MARGIN_SCORE = 0.135  # rad/s: nominal FL with k = 20 on the paper scenario (docs/model.md §7 gain)

GRIDS: dict[str, dict[str, list[float]]] = {
    "nominal-fl": {"k": [5, 10, 15, 20, 25, 30]},
    "neurorobust": {"k": [10, 20, 30], "lam": [25, 50, 75], "gamma": [1000, 2500, 5000, 10000]},
    "neurorobust-sp": {"k": [10, 20, 30], "lam": [25, 50, 75], "gamma": [0.1, 0.25, 0.5, 1.0]},
    "pid": {"kp": [10, 20, 30], "ki": [25, 100, 225, 400], "kd": [0.0, 0.02]},
    "adrc": {"omega_c": [10, 20, 30], "omega_o": [40, 80, 160, 240]},
    "dob": {"k": [10, 20, 30], "l": [10, 25, 50, 100, 150]},
    "smc": {"k": [5, 10, 20], "eta": [1, 2.5, 5, 10], "phi": [0.1, 0.2, 0.5, 1.0]},
    "super-twisting": {"k": [10, 20, 30], "k1": [0.5, 1, 2, 4], "k2": [10, 30, 100, 300], "phi": [0.0, 0.01, 0.05]},
}


#: neurorobust-lp: the grid of the robust procedure; σ and the projection radius are fixed (σ = 1e-4 holds
#: ‖W − W₀‖ at about 12 over a 10-minute noisy run where the plain law keeps drifting; w_max = 100 ≫ that).
ROBUST_GRIDS: dict[str, dict[str, list[float]]] = {
    "neurorobust-lp": {"k": [8, 10, 12], "lam": [50, 75], "p": [0.75, 0.8, 0.85], "gamma": [250, 500],
                       "gain_rate": [0.02, 0.05, 0.1]},
}
ROBUST_FIXED: dict[str, dict[str, float]] = {"neurorobust-lp": {"sigma": 1e-4, "w_max": 100.0, "order": 1,
                                                                "gain_eps": 25.0, "gain_max": 10.0,
                                                                "gain_min": 0.25}}
ROBUST_BOUNDS = {1: 3.0, 2: 2.0}  # steps of delay -> least linear gain-ratio bound
ROBUST_DELAY, ROBUST_GAIN = 2, 3.0
ROBUST_VALIDATION = 100
PAPER_FACTOR = 0.25


def _batched(name: str, candidates: list[dict[str, float]], scenarios: list[Any], context: ControlContext,
             fixed: dict[str, float]) -> Any:
    """Every candidate on every scenario in one rollout (candidate-major), gains as per-episode arrays."""
    m = len(scenarios)
    options = {key: np.repeat([c[key] for c in candidates], m).astype(float).reshape(-1, 1, 1)
               for key in candidates[0]}
    with np.errstate(all="ignore"):  # diverging candidates overflow before they are flagged failed
        return rollout(_CLASSES[name](context, **fixed, **options), scenarios * len(candidates))


def _gain_scaled(context: ControlContext, gain: float) -> ControlContext:
    """The context of the gain-margin test: every torque commanded reaches the plant × ``gain``.

    The controller believes the torque limit is 1/gain of the real one.
    """
    return dataclasses.replace(context, torque_limit=context.torque_limit / gain)


def _tv(rec: dict[str, Any]) -> float:
    """Torque total variation of an episode record [N·m], mean over robots of the sum over wheels."""
    return float(np.mean([np.sum(a["torque_variation"]) for a in rec["agents"].values()]))


def _tracks(traj: Any, j: int) -> bool:
    """A margin episode passes: it does not fail and tracks at least as well as untuned nominal FL."""
    return not traj.failed[j] and episode_metrics(traj, j)["score"] <= MARGIN_SCORE


def bandwidth(name: str, g: dict[str, float]) -> float:
    """The linear feedback bandwidth [rad/s] of a gain set (the ceiling's argument)."""
    if name == "pid":
        return g["kp"]
    if name == "adrc":
        return g["omega_c"]
    if name == "smc":
        return g["k"] + g["eta"] / g["phi"]
    return g["k"]


def evaluate(name: str, candidates: list[dict[str, float]]) -> list[dict[str, Any]]:
    """Run every candidate on the paper scenario in one batch; return their scores and TV."""
    scenario = paper_scenario()
    context = ControlContext.from_scenario(scenario)
    traj = _batched(name, candidates, [scenario, scenario.replace(measurement_delay=MARGIN_DELAY)], context, {})
    traj_gain = _batched(name, candidates, [scenario], _gain_scaled(context, MARGIN_GAIN), {})
    out = []
    for b, c in enumerate(candidates):
        rec = episode_metrics(traj, 2 * b)
        margins_ok = _tracks(traj, 2 * b + 1) and _tracks(traj_gain, b)
        out.append({"gains": c, "score": rec["score"], "failed": rec["failed"] or not margins_ok, "tv": _tv(rec)})
    return out


def best(name: str, results: list[dict[str, Any]], tv_ref: float) -> dict[str, Any]:
    """The admissible candidate with the lowest score (rules in the module docstring)."""
    ok = [r for r in results if not r["failed"] and np.isfinite(r["score"]) and r["tv"] <= TV_FACTOR * tv_ref
          and bandwidth(name, r["gains"]) <= BANDWIDTH_CEILING]
    if not ok:
        raise RuntimeError(f"{name}: no admissible gain set in the grid")
    return min(ok, key=lambda r: r["score"])


def tune(name: str, tv_ref: float) -> dict[str, Any]:
    """Grid search, then the ×{0.7, 1, 1.4} refinement around the winner."""
    grid = GRIDS[name]
    keys = list(grid)
    candidates = [dict(zip(keys, vals, strict=True)) for vals in itertools.product(*(grid[k] for k in keys))]
    first = best(name, evaluate(name, candidates), tv_ref)
    around = [dict(zip(keys, vals, strict=True)) for vals in itertools.product(
        *([first["gains"][k] * f for f in (0.7, 1.0, 1.4)] if first["gains"][k] else [0.0] for k in keys))]
    return best(name, evaluate(name, around), tv_ref)


def _agent_rmse(rec: dict[str, Any]) -> np.ndarray:
    return np.array([a["rmse_mean"] for a in rec["agents"].values()])


def tune_robust(name: str, tv_ref: float) -> dict[str, Any]:
    """The robust procedure of the module docstring; returns the winner with its scores."""
    from controllers.stability import gain_ratio_bound
    from envs.randomize import PERTURBATION_FAMILY, VALIDATION_SEEDS, sample_scenario

    grid, fixed = ROBUST_GRIDS[name], ROBUST_FIXED[name]
    keys = list(grid)
    paper = paper_scenario()
    context = ControlContext.from_scenario(paper)
    dt = context.control_dt
    candidates = [c for c in (dict(zip(keys, v, strict=True)) for v in itertools.product(*(grid[k] for k in keys)))
                  if all(gain_ratio_bound(1 - c["lam"] * dt, c["p"], c["k"], dt, d, int(fixed["order"])) >= bound
                         for d, bound in ROBUST_BOUNDS.items())]
    nominal = _agent_rmse(episode_metrics(rollout(_CLASSES["nominal-fl"](context, **option_defaults("nominal-fl")),
                                                  [paper]), 0))
    margins = [paper, paper.replace(measurement_delay=ROBUST_DELAY)]
    traj = _batched(name, candidates, margins, context, fixed)
    gain = _batched(name, candidates, margins, _gain_scaled(context, ROBUST_GAIN), fixed)  # gain ×3, and with delay
    val = [sample_scenario(s, PERTURBATION_FAMILY) for s in VALIDATION_SEEDS[:ROBUST_VALIDATION]]
    vtraj = _batched(name, candidates, val, context, fixed)
    out = []
    for i, c in enumerate(candidates):
        rec = episode_metrics(traj, 2 * i)
        margin_ok = _tracks(traj, 2 * i + 1) and _tracks(gain, 2 * i) and _tracks(gain, 2 * i + 1)
        tv = _tv(rec)
        ok = not rec["failed"] and margin_ok and tv <= TV_FACTOR * tv_ref and \
            bool(np.all(_agent_rmse(rec) <= PAPER_FACTOR * nominal))
        vals = [episode_metrics(vtraj, i * len(val) + b) for b in range(len(val))]
        scores = np.array([v["score"] for v in vals if not v["failed"]])
        out.append({"gains": {**c, **fixed}, "score": rec["score"], "tv": tv, "admissible": ok,
                    "validation_failure_rate": float(np.mean([v["failed"] for v in vals])),
                    "validation_iqm": float(trim_mean(scores, 0.25)) if scores.size else float("inf")})
    admissible = [r for r in out if r["admissible"]]
    if not admissible:
        raise RuntimeError(f"{name}: no admissible gain set in the grid")
    win = min(admissible, key=lambda r: (r["validation_failure_rate"], r["validation_iqm"]))
    print(f"{name}: {len(candidates)} of {len(list(itertools.product(*grid.values())))} candidates pass the "
          f"analysis, {len(admissible)} are admissible")
    return win


def main(argv: list[str] | None = None) -> None:
    """Tune, print and write the gains file (``controllers/gains.yaml`` unless ``--out``)."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--only", nargs="*", default=[*GRIDS, *ROBUST_GRIDS], choices=[*GRIDS, *ROBUST_GRIDS])
    parser.add_argument("--out", type=Path, default=GAINS_FILE, help="gains file to update (default: the shipped one)")
    args = parser.parse_args(argv)
    t0 = time.time()
    ref = evaluate("nominal-fl", [{"k": 20.0}])[0]
    data = load_yaml(args.out.read_text(), str(args.out)) if args.out.is_file() else {}
    gains = data.get("gains", {})
    scores = data.get("scores", {})
    for name in args.only:
        t = time.time()
        win = tune_robust(name, ref["tv"]) if name in ROBUST_GRIDS else tune(name, ref["tv"])
        gains[name] = {k: round(float(v), 6) for k, v in win["gains"].items()}
        scores[name] = {"score": round(win["score"], 6), "torque_variation": round(win["tv"], 6)}
        if "validation_iqm" in win:
            scores[name].update(validation_iqm=round(win["validation_iqm"], 6),
                                validation_failure_rate=round(win["validation_failure_rate"], 6))
        print(f"{name:18s} {gains[name]}  score {win['score']:.5f}  TV {win['tv']:.4f}  ({time.time() - t:.0f} s)")
    record = {
        "procedure": "scripts/tune_gains.py: grid then x{0.7,1,1.4} refinement on the paper scenario; admissible "
                     f"if not failed, torque total variation <= {TV_FACTOR} x nominal-fl(k=20) and linear feedback "
                     f"bandwidth <= {BANDWIDTH_CEILING} rad/s, and margins: no failure with {MARGIN_DELAY} step of "
                     f"measurement delay nor with the actuator gain x{MARGIN_GAIN}; best primary score wins. "
                     f"neurorobust-lp: grid pruned by the linear analysis (gain-ratio bound >= {ROBUST_BOUNDS[1]:g} at "
                     f"1 step, >= {ROBUST_BOUNDS[2]:g} at 2 steps of delay), admissible if paper RMSE <= "
                     f"{PAPER_FACTOR} x nominal-fl per robot and no "
                     f"failure with {ROBUST_DELAY} steps of delay, actuator gain x{ROBUST_GAIN} nor both; fewest "
                     f"failures then lowest IQM on {ROBUST_VALIDATION} validation-seed scenarios of the heldout "
                     "family wins.",
        "reference_torque_variation": round(ref["tv"], 6),
        "gains": gains,
        "scores": scores,
    }
    atomic_write_text(args.out, yaml.safe_dump(record, sort_keys=False))
    print(f"wrote {args.out} in {time.time() - t0:.0f} s")


if __name__ == "__main__":
    main()
