"""Learning curves of the shipped learned policies and of the learner comparison, as PNG files.

    python experiments/plot_learning_curves.py

Writes ``docs/results/learning_curves_{plain,residual,learners}.png``: validation score [rad/s]
against environment steps and wall time, mean and min–max band over the training seeds (the shipped
policies' validation histories recorded in their meta.json; the learner comparison's in
docs/results/learners_ablation.json, one seed each).  Dashed lines: model-based controllers on the
same validation scenarios (computed here, same rollout and score as validation).
"""

from __future__ import annotations

import json
from pathlib import Path

RESULTS = Path("docs/results")


def controller_scores(names: list[str], episodes: int) -> dict[str, float]:
    """Validation score of model-based controllers on the first ``episodes`` validation scenarios."""
    import policies
    from agents.training import validation_scenarios
    from agents.validation import validation_score
    from controllers.base import ControlContext

    scenarios = validation_scenarios(episodes)
    context = ControlContext.from_scenario(scenarios[0])
    return {name: validation_score(policies.make(name, context), scenarios)[0] for name in names}


def main() -> None:
    """Write the three figures (module docstring)."""
    from evaluation.figures import learning_curves
    from policies.catalog import shipped, trained_groups

    metas = shipped()
    plain: dict[str, list[list[dict]]] = {}
    residual: dict[str, list[list[dict]]] = {}
    episodes: dict[str, int] = {}
    bases: set[str] = set()
    for name, members in trained_groups(metas).items():  # the models the catalog offers: none kept at step 0
        first = metas[members[0]]
        histories = [metas[m].get("validation") or [] for m in members]
        (residual if first.get("residual") else plain)[name] = histories
        episodes[name] = int((first.get("config") or {}).get("eval_episodes") or 8)
        if first.get("residual"):
            bases.add(first["residual"])
    if plain:
        refs = controller_scores(["nominal-fl", "pid", "neurorobust-lp"], max(episodes[n] for n in plain))
        learning_curves(plain, RESULTS / "learning_curves_plain.png", refs)
    if residual:
        refs = controller_scores(sorted(bases), max(episodes[n] for n in residual))
        learning_curves(residual, RESULTS / "learning_curves_residual.png", {f"{k} alone": v for k, v in refs.items()})
    path = RESULTS / "learners_ablation.json"
    if path.is_file():
        rows = json.loads(path.read_text())
        curves = {name: [r["validation_history"]] for name, r in rows.items() if r.get("validation_history")}
        learning_curves(curves, RESULTS / "learning_curves_learners.png",
                        controller_scores(["nominal-fl", "pid"], 8))


if __name__ == "__main__":
    main()
