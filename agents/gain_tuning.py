"""One tuning protocol for every tunable controller: the RL search's data and budget, the leaderboard's statistic.

What a learned policy gets, a classical or neuro-robust gain set gets too:

* **Data**: the family RL trains on ([`agents.training.training_spec`][], 20 s episodes), scored on
  its validation seeds only ([`agents.training.validation_scenarios`][], the first
  [`VALIDATION_EPISODES`][] of [`envs.randomize.VALIDATION_SEEDS`][]: what the shipped policies select
  their kept model on); the heldout seeds are never drawn.  One episode per scenario from reset seed 0,
  the leaderboard's rollout and score.
* **Budget**: the Optuna search of ``train.py --tune`` ([`agents.tuning`][]):
[`SEARCH_TRIALS`][agents.tuning.SEARCH_TRIALS]
  trials, its seeded TPE sampler and its median pruner.  A trial reports its running objective after a
  quarter, half and all of its episodes ([`stages`][]), so the pruner can stop it after the half.
* **Objective**: the IQM of the capped score over the validation episodes (a diverged episode counts as
  its scenario's divergence bound, [`evaluation.success.capped_score`][]): the leaderboard's ranking
  statistic.  Lower is better.
* **Search space**: what the controller class declares (``search_space``, [`controllers.search_space`][]),
  log-uniform where gains span decades; the top of each bandwidth gain's range is the 30 rad/s ceiling.
* **Admissibility** (physical, kept from the paper-scenario procedure): the torque's total variation
  (chattering, wear of the actuator) over all the validation episodes at most [`TV_FACTOR`][] × that of
  nominal feedback linearization with its class gain (k = 20) on the same episodes; and the margins the class
  declares (``tuning_margins``: delay and actuator gain on the paper scenario, each run not failing and
  scoring at most [`MARGIN_SCORE`][]).  An inadmissible trial scores [`INADMISSIBLE`][] (every
  episode counted as diverged) and ends pruned.

A new controller joins by declaring its ``search_space`` and one line in [`TUNABLE`][].
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Mapping
from typing import Any

import numpy as np

from agents.training import validation_scenarios
from agents.tuning import SEARCH_TRIALS, search_pruner, search_sampler
from controllers.base import ControlContext, ControllerBase
from controllers.classical import CLASSES
from envs.scenarios import Scenario, paper_scenario
from evaluation.aggregate import iqm
from evaluation.rollout import rollout
from evaluation.scoring import episode_metrics
from evaluation.success import capped_score

#: Validation episodes per trial: the shipped learned policies' ``eval_episodes`` (agents/shipped.yml).
VALIDATION_EPISODES = 16
#: Chattering bound: torque total variation at most this × nominal FL's (k = 20) on the same episodes.
TV_FACTOR = 3.0
#: The objective of an inadmissible trial [rad/s]: every episode counted as diverged (ω_max).
INADMISSIBLE = 100.0
#: A margin run passes at or below this score [rad/s]: untuned nominal FL (k = 20) on the paper scenario.
MARGIN_SCORE = 0.135
#: Every controller the protocol tunes (the oracle is the bound, untuned; ablations run their base's gains).
TUNABLE = ("nominal-fl", "pid", "adrc", "dob", "smc", "super-twisting", "neurorobust", "neurorobust-sp",
           "neurorobust-lp", "lqi")


@dataclasses.dataclass(frozen=True)
class Protocol:
    """The protocol's budget: trials, validation episodes per trial, the sampler's seed."""

    trials: int = SEARCH_TRIALS
    """Optuna trials (the RL search's count)."""
    episodes: int = VALIDATION_EPISODES
    """Validation episodes per trial, the first of [`envs.randomize.VALIDATION_SEEDS`][]."""
    seed: int = 0
    """The TPE sampler's seed (the RL search seeds it with the run's seed, 0 by default)."""

    def __post_init__(self) -> None:
        if self.trials < 1 or self.episodes < 1:
            raise ValueError(f"the protocol needs at least 1 trial and 1 episode, got {self.trials} and "
                             f"{self.episodes}")

    def text(self) -> str:
        """The protocol in one line, for gains files and the tables' tuning column."""
        return (f"training family, {self.episodes} validation episodes x {self.trials} trials "
                f"(TPE seed {self.seed}, median pruner)")


@dataclasses.dataclass(frozen=True)
class Result:
    """A tuned gain set with its scores."""

    name: str
    gains: dict[str, float]
    """The declared options' winning values."""
    validation_iqm: float
    """The objective [rad/s]: IQM of the capped score over the validation episodes."""
    validation_failure_rate: float
    torque_variation: float
    """Mean torque total variation over the validation episodes [N·m]."""
    paper_score: float
    """The winner's primary score on the paper scenario [rad/s] (reported, never the objective)."""
    trials: list[dict[str, Any]]
    """Every trial: number, state, value, params, admissible, tv_ratio."""
    seconds: float
    kept_start: bool = False
    """No trial was admissible: the gains are the incumbent's (``start``), kept."""


def tunable(name: str) -> type[ControllerBase]:
    """The class of controller ``name`` if the protocol can tune it; ``ValueError`` (one line) otherwise."""
    cls = CLASSES.get(name)
    if cls is None or not cls.search_space or cls.gains_from:
        raise ValueError(f"{name!r} declares no search space of its own; tunable: {', '.join(TUNABLE)}")
    return cls


def stages(episodes: int) -> list[int]:
    """Cumulative episode counts at which a trial reports to the pruner: a quarter, a half, all."""
    return sorted({max(1, episodes // 4), max(1, episodes // 2), episodes})


def _tv(rec: dict[str, Any]) -> float:
    """An episode's torque total variation [N·m]: mean over robots of the sum over wheels."""
    return float(np.mean([np.sum(a["torque_variation"]) for a in rec["agents"].values()]))


def _episodes(cls: type[ControllerBase], gains: dict[str, float], scenarios: list[Scenario],
              context: ControlContext) -> list[dict[str, Any]]:
    """The episode records of ``cls(gains)`` on ``scenarios`` (one batch, reset seed 0)."""
    with np.errstate(all="ignore"):  # a diverging gain set overflows before the core flags it failed
        traj = rollout(cls(context, **gains), scenarios, [0] * len(scenarios))
    return [episode_metrics(traj, b) for b in range(len(scenarios))]


def margins_hold(cls: type[ControllerBase], gains: dict[str, float]) -> bool:
    """Whether ``cls(gains)`` keeps every margin the class declares (``tuning_margins``) on the paper scenario.

    An actuator gain factor g is the plant receiving g × every torque commanded (the controller is told a
    torque limit 1/g of the real one).
    """
    paper = paper_scenario()
    context = ControlContext.from_scenario(paper)
    for delay, gain in cls.tuning_margins:
        scaled = dataclasses.replace(context, torque_limit=context.torque_limit / gain)
        rec = _episodes(cls, gains, [paper.replace(measurement_delay=delay)], scaled)[0]
        if rec["failed"] or not rec["score"] <= MARGIN_SCORE:
            return False
    return True


def search(name: str, protocol: Protocol = Protocol(), start: Mapping[str, float] | None = None) -> Any:
    """The protocol's Optuna study of controller ``name`` after its trials.

    Each trial's ``user_attrs`` hold ``admissible`` and, unless a margin failed (``margins``: False),
    ``failure_rate`` and ``tv_ratio`` (its torque variation over nominal FL's).  An inadmissible trial
    reports [`INADMISSIBLE`][] and ends pruned, so that the median pruner compares a trial only with
    admissible ones.  ``start`` (the incumbent gains, e.g. the paper-scenario ones) is the first trial,
    clipped into the declared ranges, one of the budget's trials: the search keeps it unless it finds
    better on validation.
    """
    import optuna

    cls = tunable(name)
    scenarios = validation_scenarios(protocol.episodes)
    context = ControlContext.from_scenario(scenarios[0])
    reference = [_tv(r) for r in _episodes(CLASSES["nominal-fl"], {}, scenarios, context)]
    bounds = stages(protocol.episodes)

    def objective(trial: Any) -> float:
        gains = {key: trial.suggest_float(key, r.low, r.high, log=r.log) for key, r in cls.search_space.items()}
        if not margins_hold(cls, gains):
            trial.set_user_attr("admissible", False)
            trial.set_user_attr("margins", False)
            trial.report(INADMISSIBLE, 0)
            raise optuna.TrialPruned()
        records: list[dict[str, Any]] = []
        for step, end in enumerate(bounds):
            records += _episodes(cls, gains, scenarios[len(records):end], context)
            # chatter is judged on all the episodes, as the objective is: a trial is not refused on its first few
            ratio = float(np.mean([_tv(r) for r in records])) / float(np.mean(reference[:end]))
            admissible = end < protocol.episodes or (math.isfinite(ratio) and ratio <= TV_FACTOR)
            value = iqm([capped_score(r) for r in records]) if admissible else INADMISSIBLE
            trial.set_user_attr("admissible", admissible)
            trial.set_user_attr("failure_rate", float(np.mean([r["failed"] for r in records])))
            trial.set_user_attr("tv_ratio", ratio)
            trial.report(value, step)
            if not admissible or trial.should_prune():
                raise optuna.TrialPruned()
        return value

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(direction="minimize", sampler=search_sampler(protocol.seed), pruner=search_pruner())
    if start is not None:
        study.enqueue_trial({key: min(max(float(start[key]), r.low), r.high) for key, r in cls.search_space.items()
                             if key in start})
    study.optimize(objective, n_trials=protocol.trials)
    return study


def tune(name: str, protocol: Protocol = Protocol(), start: Mapping[str, float] | None = None) -> Result:
    """Tune controller ``name``'s declared options under ``protocol`` (module docstring, [`search`][]).

    Deterministic for a protocol.  When no trial is admissible the result keeps ``start`` (``kept_start``;
    ``RuntimeError`` without one).
    """
    import optuna

    cls = tunable(name)
    t0 = time.time()
    study = search(name, protocol, start)
    done = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]
    if done:
        best = min(done, key=lambda t: (t.value, t.number))
        # the file's gains, to 4 significant digits, are what is scored from here on
        gains = {key: float(f"{best.params[key]:.4g}") for key in cls.search_space}
    elif start is not None:
        gains = {key: float(start[key]) for key in cls.search_space if key in start}
    else:
        raise RuntimeError(f"{name}: no admissible gain set in {protocol.trials} trials")
    scenarios = validation_scenarios(protocol.episodes)
    records = _episodes(cls, gains, scenarios, ControlContext.from_scenario(scenarios[0]))
    paper = paper_scenario()
    paper_rec = _episodes(cls, gains, [paper], ControlContext.from_scenario(paper))[0]
    trials = [{"number": t.number, "state": t.state.name.lower(), "value": t.value, "params": dict(t.params),
               "admissible": t.user_attrs.get("admissible"), "tv_ratio": t.user_attrs.get("tv_ratio"),
               "margins": t.user_attrs.get("margins", True)}
              for t in study.trials]
    return Result(name, gains, iqm([capped_score(r) for r in records]), float(np.mean([r["failed"] for r in records])),
                  float(np.mean([_tv(r) for r in records])), capped_score(paper_rec), trials, time.time() - t0,
                  kept_start=not done)


def scores(name: str, gains: Mapping[str, float], protocol: Protocol = Protocol()) -> dict[str, float]:
    """Gain set ``gains`` of controller ``name`` scored as the protocol scores its winner (no search).

    Returns validation_iqm [rad/s], validation_failure_rate, tv_ratio (torque variation over nominal FL's
    with k = 20 on the same episodes) and paper_score [rad/s].
    """
    cls = tunable(name)
    own = {key: float(gains[key]) for key in cls.search_space if key in gains}
    scenarios = validation_scenarios(protocol.episodes)
    context = ControlContext.from_scenario(scenarios[0])
    records = _episodes(cls, own, scenarios, context)
    reference = _episodes(CLASSES["nominal-fl"], {}, scenarios, context)
    paper = paper_scenario()
    paper_rec = _episodes(cls, own, [paper], ControlContext.from_scenario(paper))[0]
    return {"validation_iqm": iqm([capped_score(r) for r in records]),
            "validation_failure_rate": float(np.mean([r["failed"] for r in records])),
            "tv_ratio": float(np.mean([_tv(r) for r in records])) / float(np.mean([_tv(r) for r in reference])),
            "paper_score": capped_score(paper_rec)}


def comparison_table(names: list[str], tuned: Mapping[str, Mapping[str, float]],
                     paper: Mapping[str, Mapping[str, float]], protocol: Protocol = Protocol()) -> str:
    """A markdown table of each controller's protocol gains against its paper-scenario gains, both scored."""
    def text(gains: Mapping[str, float]) -> str:
        return ", ".join(f"{k} = {v:g}" for k, v in gains.items())

    lines = ["| controller | protocol gains | validation IQM | TV / FL | paper score | paper-scenario gains | "
             "validation IQM | TV / FL | paper score |", "|---|---|---|---|---|---|---|---|---|"]
    for name in names:
        space = tunable(name).search_space
        new = {k: float(v) for k, v in tuned[name].items() if k in space}
        old = {k: float(v) for k, v in paper.get(name, {}).items() if k in space}
        a = scores(name, new, protocol)
        row = (f"| `{name}` | {text(new)} | {a['validation_iqm']:.4f} | {a['tv_ratio']:.2f} | "
               f"{a['paper_score']:.4f} | ")
        if old == new or not old:
            row += "the same | | | |"
        else:
            b = scores(name, old, protocol)
            row += (f"{text(old)} | {b['validation_iqm']:.4f} | {b['tv_ratio']:.2f} | {b['paper_score']:.4f} |")
        lines.append(row)
    return "\n".join(lines)


def procedure_text(protocol: Protocol) -> str:
    """The procedure of a gains file written under ``protocol``, in words."""
    return (f"agents/gain_tuning.py (scripts/tune_gains.py): Optuna over each controller's declared search space "
            f"(its search_space), {protocol.trials} trials (the RL search's), TPE sampler seed {protocol.seed}, "
            f"median pruner (3 start-up trials, reports after 1/4, 1/2 and all episodes), the first trial the "
            f"previous procedure's gains (controllers/gains_paper.yaml); objective the IQM of the capped score over "
            f"{protocol.episodes} validation episodes of the training family (envs.randomize.VALIDATION_SEEDS, "
            f"never the heldout seeds); admissible if the torque total variation <= {TV_FACTOR:g} x "
            f"nominal-fl(k=20)'s on the same episodes and the class's declared margins hold (neurorobust-lp: "
            f"2 steps of delay, actuator gain x3, both; each not failing and scoring <= {MARGIN_SCORE:g} on the "
            f"paper scenario); lowest objective wins.")


def gains_record(results: list[Result], protocol: Protocol, previous: Mapping[str, Any] | None = None
                 ) -> dict[str, Any]:
    """A gains file's mapping: ``previous``'s entries with ``results``' controllers replaced."""
    previous = previous or {}
    gains, tuning, scores = (dict(previous.get(key, {})) for key in ("gains", "tuning", "scores"))
    for r in results:
        gains[r.name] = dict(r.gains)
        tuning[r.name] = protocol.text() + ("; no trial admissible, paper-scenario gains kept" if r.kept_start else "")
        scores[r.name] = {"validation_iqm": round(r.validation_iqm, 6),
                          "validation_failure_rate": round(r.validation_failure_rate, 6),
                          "torque_variation": round(r.torque_variation, 6), "paper_score": round(r.paper_score, 6)}
    return {"procedure": procedure_text(protocol), "gains": gains, "tuning": tuning, "scores": scores}
