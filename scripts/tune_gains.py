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

The oracle is not tuned (k = 20, MODEL.md §7; it is the bound, tracking to 5e-4 rad/s).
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

from controllers.base import ControlContext
from controllers.registry import _CLASSES, GAINS_FILE
from envs.safe_yaml import load_yaml
from envs.scenarios import paper_scenario
from evaluation.io import atomic_write_text
from evaluation.rollout import rollout
from evaluation.scoring import episode_metrics

TV_FACTOR = 3.0
BANDWIDTH_CEILING = 30.0  # rad/s
MARGIN_DELAY = 1  # control steps
MARGIN_GAIN = 2.0  # 6 dB
MARGIN_SCORE = 0.135  # rad/s: nominal FL with k = 20 on the paper scenario (MODEL.md §7 gain)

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
    n = len(candidates)
    options = {key: np.array([c[key] for c in candidates], dtype=float).reshape(n, 1, 1) for key in candidates[0]}
    base = _CLASSES[name].defaults
    delayed = scenario.replace(measurement_delay=MARGIN_DELAY)
    options2 = {k: np.concatenate([v, v]) for k, v in options.items()}
    fixed = {k: v for k, v in base.items() if k not in options}
    context = ControlContext.from_scenario(scenario)
    policy = _CLASSES[name](context, **fixed, **options2)
    # Gain margin: the controller believes the torque limit is half the real one, so every torque
    # it commands reaches the plant doubled.
    doubled = _CLASSES[name](dataclasses.replace(context, torque_limit=context.torque_limit / MARGIN_GAIN), **fixed,
                             **options)
    with np.errstate(all="ignore"):  # diverging candidates overflow before they are flagged failed
        traj = rollout(policy, [scenario] * n + [delayed] * n)
        traj_gain = rollout(doubled, [scenario] * n)
    out = []
    for b, c in enumerate(candidates):
        rec = episode_metrics(traj, b)
        tv = float(np.mean([np.sum(a["torque_variation"]) for a in rec["agents"].values()]))
        margins_ok = all(not t.failed[i] and episode_metrics(t, i)["score"] <= MARGIN_SCORE
                         for t, i in ((traj, n + b), (traj_gain, b)))
        out.append({"gains": c, "score": rec["score"], "failed": rec["failed"] or not margins_ok, "tv": tv})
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


def main(argv: list[str] | None = None) -> None:
    """Tune, print and write the gains file (``controllers/gains.yaml`` unless ``--out``)."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--only", nargs="*", default=list(GRIDS), choices=list(GRIDS))
    parser.add_argument("--out", type=Path, default=GAINS_FILE, help="gains file to update (default: the shipped one)")
    args = parser.parse_args(argv)
    t0 = time.time()
    ref = evaluate("nominal-fl", [{"k": 20.0}])[0]
    data = load_yaml(args.out.read_text(), str(args.out)) if args.out.is_file() else {}
    gains = data.get("gains", {})
    scores = data.get("scores", {})
    for name in args.only:
        t = time.time()
        win = tune(name, ref["tv"])
        gains[name] = {k: round(float(v), 6) for k, v in win["gains"].items()}
        scores[name] = {"score": round(win["score"], 6), "torque_variation": round(win["tv"], 6)}
        print(f"{name:18s} {gains[name]}  score {win['score']:.5f}  TV {win['tv']:.4f}  ({time.time() - t:.0f} s)")
    record = {
        "procedure": "scripts/tune_gains.py: grid then x{0.7,1,1.4} refinement on the paper scenario; admissible "
                     f"if not failed, torque total variation <= {TV_FACTOR} x nominal-fl(k=20) and linear feedback "
                     f"bandwidth <= {BANDWIDTH_CEILING} rad/s, and margins: no failure with {MARGIN_DELAY} step of "
                     f"measurement delay nor with the actuator gain x{MARGIN_GAIN}; best primary score wins.",
        "reference_torque_variation": round(ref["tv"], 6),
        "gains": gains,
        "scores": scores,
    }
    atomic_write_text(args.out, yaml.safe_dump(record, sort_keys=False))
    print(f"wrote {args.out} in {time.time() - t0:.0f} s")


if __name__ == "__main__":
    main()
