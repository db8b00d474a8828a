"""Periodic validation during training: the current policy on held-apart scenarios, best model kept.

Validation uses this project's own evaluation (the same rollout and primary score as the
leaderboard) on randomized scenarios from [`envs.randomize.VALIDATION_SEEDS`][], seeds that
neither training nor the heldout suite draw.  The best model's files are hashed into meta.json
with its score (``best``), so a resumed run only replaces it with a better one.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from agents import normalization
from agents.policy import SB3Policy
from agents.runs import record_hashes
from common.io import atomic_write_text
from controllers.base import ControlContext
from controllers.classical import make as make_controller
from envs.interface import Interface
from envs.scenarios import Scenario
from evaluation.rollout import rollout
from evaluation.scoring import episode_metrics


def validation_score(policy: Any, scenarios: list[Scenario]) -> tuple[float, float]:
    """(mean primary score of the episodes that did not fail [rad/s] (inf if all did), failure rate).

    One episode per scenario from reset seed 0, the leaderboard's rollout and score.
    """
    traj = rollout(policy, scenarios, [0] * len(scenarios))
    recs = [episode_metrics(traj, b) for b in range(len(scenarios))]
    scores = [r["score"] for r in recs if not r["failed"]]
    return (float(np.mean(scores)) if scores else float("inf"), float(np.mean([r["failed"] for r in recs])))


#: ``report(steps, score, failure_rate) -> keep_going``: told each validation (hyperparameter search prunes with it).
Report = Callable[[int, float, float], bool]


class ValidationCallback(BaseCallback):
    """Every ``every`` calls: score the policy on ``scenarios``; save ``best_model.zip`` when it improves.

    The history (steps, wall time, score, failure rate) goes to ``validation.json``: the run's
    learning curve.  With ``margin`` m > 0 a model replaces the kept one only if it fails less, or
    as often with a score lower by more than the fraction m (residuals: m = 0.02, so a residual
    keeps its base, scored at step 0, unless training beats it by more than 2 % on validation;
    smaller gains on 16 scenarios did not carry over to the suites).  ``report`` returning False
    stops training (a pruned search trial).  ``echo`` is told one line per validation (``lf-train``
    prints it above the progress bar).
    """

    def __init__(self, config: Any, run: Path, meta: dict[str, Any], scenarios: list[Scenario], every: int,
                 clock: Any = None, report: Report | None = None, margin: float = 0.0,
                 echo: Callable[[str], None] | None = None) -> None:
        super().__init__(verbose=0)
        self.config, self.run, self.meta, self.scenarios, self.every = config, run, meta, scenarios, every
        self.clock, self.report, self.margin, self.echo = clock, report, margin, echo
        best = meta.get("best")
        self.best: tuple[float, float] | None = (best["failure_rate"], best["score"]) if best else None
        path = run / "validation.json"
        self.history: list[dict[str, float]] = json.loads(path.read_text()) if path.is_file() else []

    def _on_training_start(self) -> None:
        """A new run validates its untrained model first (the learning curve's origin).

        For a residual (zero output) that is its base's score, which a trained model must beat to
        become the best model.
        """
        if self.num_timesteps == 0 and not self.history:
            self._validate()

    def _on_step(self) -> bool:
        if self.n_calls % self.every:
            return True
        return self._validate()

    def _validate(self) -> bool:
        vn = self.model.get_vec_normalize_env()
        interface = Interface.from_mapping(self.meta.get("interface"))
        context = ControlContext.from_scenario(self.scenarios[0])
        driver = self.config.driver if self.config.agent != "shared" else None
        policy = SB3Policy("validation", self.model, vn, self.config.agent,
                           make_controller(driver, context) if driver else None,
                           make_controller(self.config.residual, context) if self.config.residual else None,
                           self.config.residual_scale, context, interface,
                           self.meta.get("task", "wheel_speed"), self.meta.get("residual_level", "torque"))
        score, failed = validation_score(policy, self.scenarios)
        self.logger.record("validation/score", score)
        self.logger.record("validation/failure_rate", failed)
        self.history.append({"timesteps": int(self.num_timesteps), "score": score, "failure_rate": failed,
                             **({"wall_time_s": self.clock.total()} if self.clock is not None else {})})
        atomic_write_text(self.run / "validation.json", json.dumps(self.history, indent=1))
        # fewer failures first, then a score lower by more than the margin; the first validation always saves
        if self.best is None or failed < self.best[0] or (failed == self.best[0]
                                                          and score < self.best[1] * (1.0 - self.margin)):
            key = (failed, score)
            self.best = key
            self.model.save(str(self.run / "best_model.zip"))
            files = ["best_model.zip"]
            if vn is not None:
                normalization.write(vn, self.run / "best_vecnormalize.json")
                files.append("best_vecnormalize.json")
            self.meta["best"] = {"timesteps": int(self.num_timesteps), "score": score, "failure_rate": failed}
            record_hashes(self.run, self.meta, files)
        if self.echo is not None:
            best = self.meta.get("best")
            kept = "  (best so far)" if best and best["timesteps"] == int(self.num_timesteps) else (
                f"  (best: {_score_text(best['score'], best['failure_rate'])} at {best['timesteps']:,})"
                if best else "")
            self.echo(f"validation at {int(self.num_timesteps):,} steps: {_score_text(score, failed)}{kept}")
        if self.report is not None:
            return bool(self.report(int(self.num_timesteps), score, failed))
        return True


def _score_text(score: float, failure_rate: float) -> str:
    return f"score {score:.4f} rad/s, {100 * failure_rate:.0f} % diverged"  # the leaderboards' word


def summary(run: Path) -> list[str]:
    """Lines on a finished run's validation: its final score and its best (the model ``lf-evaluate`` loads).

    Read from the run's ``validation.json`` and ``meta.json``; empty when it never validated (``--eval-freq 0``).
    """
    path = Path(run) / "validation.json"
    history = json.loads(path.read_text()) if path.is_file() else []
    if not history:
        return []
    last = history[-1]
    lines = [f"final validation ({last['timesteps']:,} steps): {_score_text(last['score'], last['failure_rate'])}"]
    meta_path = Path(run) / "meta.json"
    best = (json.loads(meta_path.read_text()) if meta_path.is_file() else {}).get("best")
    if best:
        lines.append(f"best validation ({best['timesteps']:,} steps): "
                     f"{_score_text(best['score'], best['failure_rate'])}, kept as best_model.zip (what lf-evaluate "
                     f"loads); lower is better")
    return lines
