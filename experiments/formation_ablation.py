"""What the formation layer's score is owed to: the l–ψ law with parts removed or changed, on the formation suites.

    python experiments/formation_ablation.py     # → docs/results/formation_ablation.{json,md}

Rows: the law as shipped over ``neurorobust``; without its leader-velocity feed-forward; slower and
faster gains; a higher wheel-speed cap; other wheel controllers under the same law (the oracle as
the bound); and the wheel-replay followers of the wheel-speed task (``neurorobust`` alone).  Columns:
the paper's wedge (``envs/data/formation.yaml``), the ``formation`` suite and the ``formation-heldout``
suite, each as IQM and mean of the primary score [m], failures, and collisions.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

#: (row label, wheel controller, law options; None: the wheel controller alone, no law).
ROWS: list[tuple[str, str, dict[str, float] | None]] = [
    ("l–ψ law over neurorobust (shipped: k = 2 s⁻¹, feed-forward, cap 20 rad/s)", "neurorobust", {}),
    ("… without the leader-velocity feed-forward", "neurorobust", {"feedforward": 0.0}),
    ("… k = 1 s⁻¹", "neurorobust", {"k_separation": 1.0, "k_bearing": 1.0}),
    ("… k = 3 s⁻¹", "neurorobust", {"k_separation": 3.0, "k_bearing": 3.0}),
    ("… wheel-speed cap 40 rad/s", "neurorobust", {"max_wheel_speed": 40.0}),
    ("l–ψ law over pid", "pid", {}),
    ("l–ψ law over neurorobust-lp", "neurorobust-lp", {}),
    ("l–ψ law over nominal-fl", "nominal-fl", {}),
    ("l–ψ law over the oracle (bound)", "oracle", {}),
    ("wheel replay: neurorobust alone (the wheel-speed task's followers)", "neurorobust", None),
]


def _policy(wheel: str, options: dict[str, float] | None, scenario: Any) -> Any:
    """The wheel controller alone (``options`` None) or ``formation:WHEEL`` with the law's ``options``."""
    import policies
    from controllers.base import ControlContext

    context = ControlContext.from_scenario(scenario)
    if options is None:
        return policies.make(wheel, context)
    return policies.make(f"formation:{wheel}", context, **options)


def scores(wheel: str, options: dict[str, float] | None, scenarios: list[Any]) -> dict[str, Any]:
    """IQM and mean of the episode scores [m], failure rate and collisions over ``scenarios`` (batched by length)."""
    from evaluation.aggregate import iqm
    from evaluation.rollout import rollout
    from evaluation.scoring import episode_metrics

    values, failed, collisions = [], 0, 0
    for followers in sorted({s.followers for s in scenarios}):
        group = [s for s in scenarios if s.followers == followers]
        traj = rollout(_policy(wheel, options, group[0]), group, [0] * len(group))
        for b in range(len(group)):
            ep = episode_metrics(traj, b)
            failed += ep["failed"]
            collisions += sum(a["collisions"] for a in ep["agents"].values()) // 2
            if not ep["failed"]:
                values.append(ep["score"])
    return {"iqm": iqm(values) if values else float("nan"), "mean": float(np.mean(values)) if values else float("nan"),
            "failure_rate": failed / len(scenarios), "collisions": collisions, "episodes": len(scenarios)}


def main() -> None:
    """Run every row on every set and write the JSON and the Markdown table."""
    from common.io import atomic_write_text
    from envs.scenarios import load_scenario
    from evaluation.suites import load_suite

    sets = {"paper wedge": [load_scenario("formation")], "formation": load_suite("formation").scenarios,
            "formation-heldout": load_suite("formation-heldout").scenarios}
    results = []
    for label, wheel, options in ROWS:
        measured = {k: scores(wheel, options, v) for k, v in sets.items()}
        results.append({"row": label, "wheel": wheel, "options": options, **measured})
        print(label, {k: round(m["iqm"], 5) for k, m in measured.items()}, flush=True)
    out = ROOT / "docs" / "results"
    atomic_write_text(out / "formation_ablation.json", json.dumps(results, indent=1))
    lines = ["| design | paper wedge | formation IQM (mean) | failed, collisions | formation-heldout IQM (mean) | "
             "failed, collisions |", "|---|---|---|---|---|---|"]
    for r in results:
        cells = [f"{r['paper wedge']['mean']:.2e}"]  # type: ignore[index]
        for key in ("formation", "formation-heldout"):
            s: Any = r[key]
            cells += [f"{s['iqm']:.4f} ({s['mean']:.3f})", f"{100 * s['failure_rate']:.0f} %, {s['collisions']}"]
        lines.append(f"| {r['row']} | " + " | ".join(cells) + " |")
    lines += ["", "Primary score of the formation task [m] (slot error RMS after the first 5 s, less 5 s after each "
              "formation change), one episode per scenario (noise seed 0); collisions summed over pairs and episodes. "
              "Made by `python experiments/formation_ablation.py`."]
    atomic_write_text(out / "formation_ablation.md", "\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
