"""Learning curves of the shipped learned policies and of the learner comparison, as PNG files.

    python scripts/plot_learning_curves.py

Writes ``docs/results/learning_curves_{plain,residual,learners}.png``: validation score [rad/s]
against environment steps and wall time, mean and min–max band over the training seeds (the shipped
policies' validation histories recorded in their meta.json; the learner comparison's in
docs/results/learners_ablation.json, one seed each).  Dashed lines: model-based controllers on the
same validation scenarios (computed here, same rollout and score as validation).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

RESULTS = Path("docs/results")


def controller_scores(names: list[str], episodes: int) -> dict[str, float]:
    """Validation score of model-based controllers on the first ``episodes`` validation scenarios."""
    import controllers
    from agents.training import validation_scenarios
    from controllers.base import ControlContext
    from evaluation.rollout import rollout
    from evaluation.scoring import episode_metrics

    scenarios = validation_scenarios(episodes)
    out = {}
    for name in names:
        traj = rollout(controllers.make(name, ControlContext.from_scenario(scenarios[0])), scenarios,
                       [0] * len(scenarios))
        recs = [episode_metrics(traj, b) for b in range(len(scenarios))]
        scores = [r["score"] for r in recs if not r["failed"]]
        out[name] = float(np.mean(scores)) if scores else float("inf")
    return out


def main() -> None:
    """Write the three figures (module docstring)."""
    from agents.catalog import groups, shipped
    from evaluation.figures import learning_curves

    metas = shipped()
    plain: dict[str, list[list[dict]]] = {}
    residual: dict[str, list[list[dict]]] = {}
    episodes: dict[str, int] = {}
    for name, members in groups().items():
        histories = [metas[m].get("validation") or [] for m in members]
        target = residual if metas[members[0]].get("residual") else plain
        target[name] = histories
        episodes[name] = int((metas[members[0]].get("config") or {}).get("eval_episodes") or 8)
    if plain:
        refs = controller_scores(["nominal-fl", "pid", "neurorobust-lp"], max(episodes[n] for n in plain))
        learning_curves(plain, RESULTS / "learning_curves_plain.png", refs)
    if residual:
        bases = sorted({metas[groups()[n][0]]["residual"] for n in residual})
        refs = controller_scores(bases, max(episodes[n] for n in residual))
        learning_curves(residual, RESULTS / "learning_curves_residual.png", {f"{k} alone": v for k, v in refs.items()})
    path = RESULTS / "learners_ablation.json"
    if path.is_file():
        rows = json.loads(path.read_text())
        curves = {name: [r["validation_history"]] for name, r in rows.items() if r.get("validation_history")}
        learning_curves(curves, RESULTS / "learning_curves_learners.png",
                        controller_scores(["nominal-fl", "pid"], 8))


if __name__ == "__main__":
    main()
