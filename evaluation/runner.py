"""Evaluate policies on suites: batched rollouts, per-episode records, atomic result files, resume.

``run(config)`` is what ``evaluate.py`` calls.  For every suite and policy it runs all the
suite's episodes (scenarios × seeds) as batches through the batched core (one batch per
control period, torque limit and chain length, since a controller is built for one of each;
at most ``chunk`` episodes at a time), scores every episode, and after every batch rewrites
``results.json``, ``leaderboard.md`` and ``leaderboard.csv`` atomically, so a run killed at
any moment leaves complete files and ``resume`` skips the episodes already recorded.
"""

from __future__ import annotations

import dataclasses
import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

import controllers
from controllers.base import ControlContext
from controllers.registry import kind, training_budget
from evaluation import figures
from evaluation.io import atomic_write_text, dump_json, provenance, scenario_hash
from evaluation.leaderboard import csv_text, markdown, table
from evaluation.rollout import rollout
from evaluation.scoring import PRIMARY_SCORE_TEXT, episode_metrics
from evaluation.suites import ROBUSTNESS_GRID, Suite

RESULTS_VERSION = 1


@dataclasses.dataclass
class RunConfig:
    """What to evaluate and where to write it."""

    policies: list[str]
    """Registered policy names."""
    suites: list[Suite]
    """Suites to run (``--scenario`` arguments form an ad-hoc suite ``scenarios``)."""
    seeds: int = 1
    """Seeds per noisy scenario (reset seeds 0 … seeds − 1: noise realizations); noise-free ones run once."""
    out: Path | None = None
    """Folder for results.json, leaderboard.md/.csv and figures (None: print only)."""
    resume: bool = False
    """Skip episodes already in ``out/results.json``."""
    chunk: int = 256
    """Most episodes in one batch (bounds the logged trajectories' memory)."""
    figures_for: list[str] = dataclasses.field(default_factory=list)
    """Policies whose Figures 3–7 are drawn on each suite's first scenario."""


def _key(r: dict[str, Any]) -> tuple[str, str, str, int]:
    return (r["policy"], r["suite"], r["scenario_hash"], int(r["seed"]))


def load_records(path: Path) -> list[dict[str, Any]]:
    """Records of an existing results.json (empty if there is none); a corrupt file raises naming it."""
    if not path.is_file():
        return []
    try:
        data = json.loads(path.read_text())
        return list(data["records"])
    except (ValueError, KeyError) as err:
        raise ValueError(f"{path} is not a results file of this project ({err}); move it away or drop --resume") \
            from None


def _records_for(traj: Any, b: int, policy: str, suite: Suite, entry: Any, seed: int, spec: dict[str, Any],
                 digest: str) -> list[dict[str, Any]]:
    ep = episode_metrics(traj, b)
    out = []
    for name, agent in ep["agents"].items():
        out.append({
            "policy": policy, "kind": kind(policy), "suite": suite.name, "suite_version": suite.version,
            "scenario": entry.scenario.name, "scenario_hash": digest, "dimension": entry.dimension,
            "value": entry.value, "seed": seed, "agent": name, "failed": ep["failed"], "reason": ep["reason"],
            "score": ep["score"], "string_stability": ep["string_stability"], "metrics": agent,
            "events": [{"index": e["index"], "start": e["start"], "end": e["end"], **e["agents"][name]}
                       for e in ep["events"]],
            "scenario_spec": spec,
        })
    return out


class Runner:
    """Holds the records of one evaluation and writes them (see the module docstring)."""

    def __init__(self, config: RunConfig, progress: Callable[[str, int, int], None] | None = None) -> None:
        unknown = [p for p in config.policies if p not in controllers.available()]
        if unknown:
            raise ValueError(f"unknown policy {unknown}; available: {', '.join(controllers.available())}")
        if config.seeds < 1:
            raise ValueError(f"--seeds must be at least 1, got {config.seeds}")
        self.config = config
        self.progress = progress
        self.records: list[dict[str, Any]] = []
        if config.out is not None and config.resume:
            self.records = load_records(config.out / "results.json")
        self.done = {_key(r) for r in self.records}
        self.meta = {"results_version": RESULTS_VERSION, "primary_score": PRIMARY_SCORE_TEXT,
                     "provenance": provenance(), "started": time.strftime("%Y-%m-%dT%H:%M:%S"),
                     "suites": {s.name: {"version": s.version, "description": s.description,
                                         "scenarios": len(s.entries)} for s in config.suites}}
        self.timings: dict[str, float] = {}

    def run(self) -> list[dict[str, Any]]:
        """Run everything not yet recorded; returns all records."""
        for suite in self.config.suites:
            for policy in self.config.policies:
                t0 = time.perf_counter()
                self._run_policy(suite, policy)
                self.timings[f"{policy}/{suite.name}"] = time.perf_counter() - t0
        self.write(final=True)
        return self.records

    def _run_policy(self, suite: Suite, policy: str) -> None:
        jobs = []
        for entry in suite.entries:
            spec = entry.scenario.as_dict()
            digest = scenario_hash(spec)
            # A scenario without sensor noise is deterministic: more seeds would only repeat it and
            # shrink the bootstrap CIs with copies, so it runs once.
            for seed in range(self.config.seeds if entry.scenario.sensor_noise > 0 else 1):
                if (policy, suite.name, digest, seed) not in self.done:
                    jobs.append((entry, seed, spec, digest))
        groups: dict[tuple[float, float, int], list[Any]] = {}
        for job in jobs:
            s = job[0].scenario
            groups.setdefault((s.control_dt, s.torque_limit, s.followers), []).append(job)
        total = len(jobs)
        finished = 0
        for (dt, limit, _), group in groups.items():
            for start in range(0, len(group), self.config.chunk):
                batch = group[start:start + self.config.chunk]
                controller = controllers.make(policy, ControlContext(dt, limit))
                label = f"{policy} on {suite.name} ({finished + len(batch)}/{total} episodes)"
                report = self.progress
                callback = (lambda k, T, label=label, report=report: report(label, k, T)) if report else None
                traj = rollout(controller, [j[0].scenario for j in batch], [j[1] for j in batch], callback)
                for b, (entry, seed, spec, digest) in enumerate(batch):
                    recs = _records_for(traj, b, policy, suite, entry, seed, spec, digest)
                    self.records.extend(recs)
                    self.done.add(_key(recs[0]))
                finished += len(batch)
                self.write()
        if policy in self.config.figures_for and self.config.out is not None and suite.entries:
            first = suite.entries[0].scenario
            traj = rollout(controllers.make(policy, ControlContext(first.control_dt, first.torque_limit)), [first], [0])
            figures.paper_figures(traj, 0, self.config.out / "figures" / suite.name / policy, policy)

    def leaderboards(self) -> dict[str, list[dict[str, Any]]]:
        """Leaderboard rows per suite of this run."""
        kinds = {p: kind(p) for p in self.config.policies}
        budgets = {p: training_budget(p) for p in self.config.policies}
        return {s.name: table(self.records, s.name, kinds, budgets) for s in self.config.suites}

    def write(self, final: bool = False) -> None:
        """Rewrite the result files atomically (no-op without ``out``)."""
        out = self.config.out
        if out is None:
            return
        boards = self.leaderboards()
        updated = time.strftime("%Y-%m-%dT%H:%M:%S")
        meta = {**self.meta, "updated": updated, "complete": final, "timings_s": self.timings}
        dump_json(out / "results.json", {**meta, "leaderboards": boards, "records": self.records})
        prov: dict[str, Any] = self.meta["provenance"]  # type: ignore[assignment]
        source = f"(commit {prov['git_commit'][:12]}, {updated[:10]}, seeds per noisy scenario: " \
                 f"{self.config.seeds})"
        atomic_write_text(out / "leaderboard.md",
                          "\n".join(markdown(rows, suite, source) for suite, rows in boards.items()))
        atomic_write_text(out / "leaderboard.csv", "".join(
            csv_text(rows, suite) if i == 0 else csv_text(rows, suite).split("\n", 1)[1]
            for i, (suite, rows) in enumerate(boards.items())))
        if final:
            for suite, rows in boards.items():
                if rows and any(np.isfinite(r["iqm"]) for r in rows):
                    figures.leaderboard_bars(rows, suite, out / f"leaderboard_{suite}.png")
            if any(s.name == "robustness" for s in self.config.suites):
                figures.robustness_curves(self.records, out, {k: v[1] for k, v in ROBUSTNESS_GRID.items()})
