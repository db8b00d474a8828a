"""Measured input-gain margins of the controllers under delay, and what the heldout suite asks of them.

Usage: ``python experiments/margins.py [--out docs/results/margins.md]``.

1. For each estimator-based controller and D = 0, 1, 2 steps of measurement delay: the largest
   uniform input-gain ratio r (true/nominal, applied by telling the controller a torque limit
   r times too small) at which a 10 s constant-curvature run still tracks (RMS error of the last
   2 s below 0.05 rad/s), found by bisection on the real plant; beside it the linear bound of
   [`controllers.stability`][] for the designs it models (frozen-weight RHONN and its filter, with
   a fixed input gain: ``neurorobust-nolearn`` and ``neurorobust-lp-fixedgain``, the ablation of
   ``neurorobust-lp`` without its input-gain identifier; and the linear controllers ``lqi`` and ``hinf``,
   whose K(z) closes the same sampled loop).
2. The heldout suite's measurement delays and the gain ratios its plants reach: the common-mode
   (both wheels alike) and differential-mode ratios of the true input matrix A over An, taken
   over each scenario's base plant and every parameter event.
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

import numpy as np

import policies
from common.io import atomic_write_text
from controllers.base import ControlContext
from controllers.classical import option_defaults
from controllers.hinf import hinf_design
from controllers.lqi import lqi_transfer
from controllers.stability import gain_ratio_bound, linear_gain_ratio_bound
from envs.dynamics import input_matrix
from envs.params import PlantParams
from envs.reference_kinds import ConstantWheels
from envs.scenarios import Scenario
from evaluation.rollout import rollout
from evaluation.suites import load_suite

POLICIES = ("neurorobust", "neurorobust-nolearn", "neurorobust-lp", "neurorobust-lp-fixedgain", "neurorobust-sp", "dob",
            "adrc", "pid", "lqi", "hinf")
TRACKS = 0.05  # rad/s: RMS error of the last 2 s below which the loop still tracks
SEARCH_END = 64.0  # the largest ratio tried
#: The designs the linear analysis models (fixed input gain), with the gains they run.
ANALYZED = ("neurorobust-nolearn", "neurorobust-lp-fixedgain")
#: The linear controllers whose K(z) closes the same sampled loop (controllers.stability.linear_gain_ratio_bound).
LINEAR = ("lqi", "hinf")


def tracks(name: str, r: float, delay: int) -> bool:
    """Whether ``name`` tracks a 10 s arc with D = ``delay`` and the actuator gain × r."""
    scenario = Scenario(name="arc", duration=10.0, followers=0, reference=ConstantWheels((6.0, 4.0)),
                        measurement_delay=delay)
    context = ControlContext.from_scenario(scenario)
    context = dataclasses.replace(context, torque_limit=context.torque_limit / r)
    with np.errstate(all="ignore"):
        traj = rollout(policies.make(name, context), [scenario])
    e = (traj.omega - traj.target)[:, 0, 0].astype(float)
    return not traj.failed[0] and float(np.sqrt(np.mean(e[-200:] ** 2))) < TRACKS


def limit(name: str, delay: int, hi: float = SEARCH_END, steps: int = 14) -> float:
    """Bisection from the nominal gain for the largest tracking r in [1, hi].

    Returns ``hi`` if it still tracks there, and 0 if it does not track at r = 1 (the nominal plant).
    """
    if tracks(name, hi, delay):
        return hi
    lo = 1.0
    if not tracks(name, lo, delay):
        return 0.0
    for _ in range(steps):
        mid = np.sqrt(lo * hi)
        lo, hi = (mid, hi) if tracks(name, mid, delay) else (lo, mid)
    return lo


def analysis(name: str, delay: int) -> str | None:
    """The linear bound for the designs the analysis models (`ANALYZED`), else None."""
    g = option_defaults(name)
    dt = 0.01
    if name in LINEAR:
        num, den = (lqi_transfer(dt, g["q_int"], g["q_err"]) if name == "lqi" else
                    hinf_design(dt, *(float(g[k]) for k in ("gain_min", "gain_max", "delay", "bandwidth", "ms")))
                    .transfer())
        return f"{linear_gain_ratio_bound(num, den, dt, delay):.2f}"
    if name not in ANALYZED:
        return None
    p = g.get("p", 0.0)
    return f"{gain_ratio_bound(1 - g['lam'] * dt, p, g['k'], dt, delay, int(g.get('order', 1))):.2f}"


def mode_ratios(params: PlantParams) -> tuple[float, float]:
    """(common-mode, differential-mode) input-gain ratios of ``params`` over Table 1 nominal."""
    A, An = input_matrix(params), input_matrix(PlantParams())
    return ((A[0, 0] + A[0, 1]) / (An[0, 0] + An[0, 1]), (A[0, 0] - A[0, 1]) / (An[0, 0] - An[0, 1]))


def heldout_table() -> list[str]:
    """The heldout suite's delays and gain-ratio ranges, as Markdown lines."""
    suite = load_suite("heldout")
    rows = []
    for s in (e.scenario for e in suite.entries):
        plants = [s.params] + [dataclasses.replace(s.params, **dict(e.params)) for e in s.events if e.params]
        ratios = np.array([mode_ratios(p) for p in plants])
        rows.append((s.measurement_delay, ratios[:, 0].min(), ratios[:, 0].max(), ratios[:, 1].min(),
                     ratios[:, 1].max()))
    arr = np.array(rows)
    lines = ["| delay [steps] | scenarios | common-mode r (min–max) | differential r (min–max) | "
             "scenarios with differential r > 2 | > 3 |", "|---|---|---|---|---|---|"]
    for d in range(int(arr[:, 0].max()) + 1):
        sel = arr[arr[:, 0] == d]
        lines.append(f"| {d} | {len(sel)} | {sel[:, 1].min():.2f}–{sel[:, 2].max():.2f} | "
                     f"{sel[:, 3].min():.2f}–{sel[:, 4].max():.2f} | {int((sel[:, 4] > 2).sum())} | "
                     f"{int((sel[:, 4] > 3).sum())} |")
    return lines


def main(argv: list[str] | None = None) -> None:
    """Measure and write the tables."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=Path("docs/results/margins.md"))
    parser.add_argument("--policies", nargs="*", default=list(POLICIES))
    args = parser.parse_args(argv)
    lines = ["# Input-gain margins under measurement delay", "",
             "Produced by `python experiments/margins.py`. Largest uniform input-gain ratio r = A/An at which a 10 s "
             f"arc still tracks (last 2 s RMS error < {TRACKS} rad/s), measured on the real plant by bisection; "
             "in parentheses the linear bound of `controllers/stability.py` where it models the design; "
             f"0 means it does not track even at the nominal gain r = 1; ≥ {SEARCH_END:g} that it still tracks at "
             "the search's end.", "",
             "| policy | D = 0 | D = 1 | D = 2 |", "|---|---|---|---|"]
    for name in args.policies:
        cells = []
        for d in (0, 1, 2):
            r, bound = limit(name, d), analysis(name, d)
            measured = f"≥ {SEARCH_END:g}" if r >= SEARCH_END else f"{r:.2f}"
            cells.append(measured + (f" ({bound})" if bound is not None else ""))
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
        print(lines[-1])
    lines += ["", "## What the heldout suite asks", "",
              "Measurement delay and the input-gain ratios of each scenario's plants (its base plant and every "
              "parameter event): common mode (both wheels alike, set by M) and differential mode (set by d and J).",
              "", *heldout_table(), ""]
    atomic_write_text(args.out, "\n".join(lines))
    print("\n".join(lines[-8:]))


if __name__ == "__main__":
    main()
