"""Choose the l–ψ law's gain and wheel-speed cap on validation scenarios (never the heldout seeds).

    python experiments/tune_formation.py     # → docs/results/formation_gains.md

A grid of k = k_l = k_ψ [1/s] × wheel-speed cap [rad/s], the law over ``neurorobust``, scored on the
paper's wedge and on `N_VALIDATION` scenarios of the formation family drawn from
``VALIDATION_SEEDS`` (30 s, as in training).  The choice (fewest failures, then the lowest mean score
on the validation set, the paper's wedge within 2 cm) is written into
``controllers/formation.py::DEFAULTS`` by hand; this file records the search.
"""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "experiments"))

GAINS = (0.5, 1.0, 2.0, 3.0)
CAPS = (20.0, 40.0, 60.0)
N_VALIDATION = 40


def main() -> None:
    """Score the grid and write the table."""
    from formation_ablation import scores

    from agents.training import validation_scenarios
    from common.io import atomic_write_text
    from envs.scenarios import load_scenario

    paper = [load_scenario("formation")]
    validation = validation_scenarios(N_VALIDATION, "formation")
    rows = []
    for k in GAINS:
        for cap in CAPS:
            options = {"k_separation": k, "k_bearing": k, "max_wheel_speed": cap}
            v, p = scores("neurorobust", options, validation), scores("neurorobust", options, paper)
            rows.append((k, cap, v, p))
            print(k, cap, round(v["mean"], 5), round(v["iqm"], 5), v["failure_rate"], round(p["mean"], 6), flush=True)
    best = min(rows, key=lambda r: (r[2]["failure_rate"], r[2]["mean"]))
    lines = ["| k [1/s] | cap [rad/s] | validation mean [m] | validation IQM [m] | failed | collisions | "
             "paper wedge [m] |",
             "|---|---|---|---|---|---|---|"]
    for k, cap, v, p in rows:
        mark = " **(chosen)**" if (k, cap) == best[:2] else ""
        lines.append(f"| {k:g}{mark} | {cap:g} | {v['mean']:.4f} | {v['iqm']:.4f} | {100 * v['failure_rate']:.0f} % | "
                     f"{v['collisions']} | {p['mean']:.2e} |")
    lines += ["", f"The l–ψ law over neurorobust on {N_VALIDATION} validation scenarios of the formation family "
              "(seeds from VALIDATION_SEEDS, 30 s) and the paper's wedge; chosen: fewest failures, then the lowest "
              "validation mean.  Made by `python experiments/tune_formation.py`."]
    atomic_write_text(ROOT / "docs" / "results" / "formation_gains.md", "\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
