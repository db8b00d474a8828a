"""Evaluate policies on suites: batched rollouts, per-episode records, atomic result files, resume.

``run(config)`` is what ``evaluate.py`` calls.  For every suite and policy it runs all the
suite's episodes (scenarios × seeds) as batches through the batched core (one batch per
control period, torque limit and chain length, since a controller is built for one of each;
at most ``chunk`` episodes at a time), scores every episode, and after every batch rewrites
``results.json``, ``leaderboard.md`` and ``leaderboard.csv`` atomically, so a run killed at
any moment leaves complete files and ``resume`` skips the episodes already recorded.

An output folder is never silently mixed: a non-empty folder is refused unless the run resumes
it (``resume``) or replaces this project's files in it (``overwrite``).  A record is one *cell*,
keyed by (policy, suite, scenario hash, seed) and stamped with the code version and the policy's
fingerprint (its gains, or its model's sha256); on resume, a recorded cell of a policy and suite
being run that is no longer in the plan, or was made by other code or another version of the
policy, is dropped and run again, and :attr:`Runner.notices` says which.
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
from controllers import registry
from controllers.base import ControlContext, Controller
from controllers.registry import kind, training_budget
from envs.scenarios import Scenario
from evaluation import figures
from evaluation.io import atomic_write_text, dump_json, provenance, scenario_hash
from evaluation.leaderboard import csv_text, markdown, table
from evaluation.rollout import rollout
from evaluation.scoring import PRIMARY_SCORE_TEXT, episode_metrics
from evaluation.suites import ROBUSTNESS_GRID, Suite, SuiteEntry

RESULTS_VERSION = 2

#: Version of everything that changes a score (physics, scenarios' meaning, metrics); a recorded cell of
#: another code version is re-run on resume.  Bump it with any change that alters a number in results.json.
CODE_VERSION = "2"

#: Files and folders this project writes into an output folder (what ``overwrite`` replaces).
OUTPUTS = ("results.json", "leaderboard.md", "leaderboard.csv", "figures", "leaderboard_*.png", "robustness_*.png")

#: Memory one batch's logged trajectories may take [bytes] (the batch is split to fit; an episode that
#: alone exceeds it is refused with its size).
MEMORY_BUDGET = 2 * 1024**3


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
    overwrite: bool = False
    """Replace this project's files in a non-empty ``out`` (see :data:`OUTPUTS`)."""


def prepare_out(out: Path, resume: bool, overwrite: bool) -> None:
    """Check ``out`` before anything is simulated.

    A non-empty folder is refused unless resuming or overwriting; overwriting removes this
    project's files (:data:`OUTPUTS`) and nothing else; the folder is proved writable.
    """
    out = Path(out)
    if resume and overwrite:
        raise ValueError("--resume and --overwrite exclude each other")
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out} exists and is not a folder")
    if out.is_dir() and any(out.iterdir()) and not (resume or overwrite):
        raise ValueError(f"--out {out} is not empty; pass --resume to continue its results or --overwrite to "
                         f"replace them")
    if out.is_dir() and overwrite:
        import shutil

        for pattern in OUTPUTS:
            for path in out.glob(pattern):
                shutil.rmtree(path) if path.is_dir() else path.unlink()
    try:
        out.mkdir(parents=True, exist_ok=True)
        atomic_write_text(out / ".write_test", "")
        (out / ".write_test").unlink()
    except OSError as err:
        raise ValueError(f"--out {out} is not writable ({err.strerror or err})") from None


def fingerprint(policy: Any) -> str:
    """What identifies this version of a policy: its ``fingerprint`` attribute, or '' if it has none."""
    return str(getattr(policy, "fingerprint", "") or "")


def trajectory_bytes(scenario: Any) -> int:
    """Bytes :func:`evaluation.rollout.rollout` logs for one episode of ``scenario``."""
    from evaluation.rollout import FORMATION_FLOATS_PER_ROBOT, LOGGED_FLOATS_PER_ROBOT

    floats = LOGGED_FLOATS_PER_ROBOT + (FORMATION_FLOATS_PER_ROBOT if scenario.task == "formation" else 0)
    return (scenario.num_steps + 1) * (scenario.followers + 1) * floats * 4


def load_records(path: Path) -> list[dict[str, Any]]:
    """Records of an existing results.json (empty if there is none); a file of any other shape raises naming it."""
    if not path.is_file():
        return []
    try:
        data = json.loads(path.read_text())
    except (ValueError, UnicodeDecodeError) as err:
        raise ValueError(f"{path} is not valid JSON ({err}); move it away or pass --overwrite") from None
    records = data.get("records") if isinstance(data, dict) else None
    if not isinstance(records, list) or not all(isinstance(r, dict) and {"policy", "suite", "scenario_hash", "seed"}
                                                <= set(r) for r in records):
        raise ValueError(f"{path} is not a results file of this project (it must be an object with a list of "
                         f"records); move it away or pass --overwrite")
    return records


def _records_for(traj: Any, b: int, policy: str, member: str, version: str, suite: Suite, entry: Any, seed: int,
                 spec: dict[str, Any], digest: str) -> list[dict[str, Any]]:
    ep = episode_metrics(traj, b)
    out = []
    for name, agent in ep["agents"].items():
        out.append({
            "policy": policy, "member": member, "kind": kind(policy), "suite": suite.name,
            "suite_version": suite.version, "task": entry.scenario.task,
            "scenario": entry.scenario.name, "scenario_hash": digest, "dimension": entry.dimension,
            "value": entry.value, "seed": seed, "agent": name, "code_version": CODE_VERSION,
            "policy_fingerprint": version, "failed": ep["failed"], "reason": ep["reason"],
            "score": ep["score"], "string_stability": ep["string_stability"], "metrics": agent,
            "events": [{"index": e["index"], "start": e["start"], "end": e["end"], **e["agents"][name]}
                       for e in ep["events"]],
            "scenario_spec": spec,
        })
    return out


@dataclasses.dataclass(frozen=True)
class _Cell:
    """One episode to run: a suite entry with a noise seed."""

    entry: SuiteEntry
    seed: int
    spec: dict[str, Any]
    digest: str


def _cells(suite: Suite, seeds: int) -> list[_Cell]:
    """Every episode of ``suite``: a noise-free scenario once, a noisy one ``seeds`` times."""
    cells = []
    for entry in suite.entries:
        spec = entry.scenario.as_dict()
        digest = scenario_hash(spec)
        # A scenario without sensor noise is deterministic: more seeds would only repeat it and
        # shrink the bootstrap CIs with copies, so it runs once.
        for seed in range(seeds if entry.scenario.sensor_noise > 0 else 1):
            cells.append(_Cell(entry, seed, spec, digest))
    return cells


def _batches(cells: list[_Cell], chunk: int) -> list[list[_Cell]]:
    """Cells in batches of at most ``chunk`` episodes whose logs fit :data:`MEMORY_BUDGET`.

    Grouped first by what a controller is built for: control period, torque limit, chain length, task
    and formation offset.
    """
    groups: dict[tuple[Any, ...], list[_Cell]] = {}
    for c in cells:
        s = c.entry.scenario
        offset = s.formation.offset if s.formation is not None else None
        groups.setdefault((s.control_dt, s.torque_limit, s.followers, s.task, offset), []).append(c)
    out: list[list[_Cell]] = []
    for group in groups.values():
        batch: list[_Cell] = []
        used = 0
        for c in group:
            size = trajectory_bytes(c.entry.scenario)
            if size > MEMORY_BUDGET:
                raise ValueError(f"scenario {c.entry.scenario.name!r}: one episode logs {size / 1024**3:.1f} GiB "
                                 f"({c.entry.scenario.num_steps:,} steps), more than the "
                                 f"{MEMORY_BUDGET / 1024**3:.0f} GiB an evaluation batch may use; shorten its "
                                 f"duration")
            if batch and (len(batch) >= chunk or used + size > MEMORY_BUDGET):
                out.append(batch)
                batch, used = [], 0
            batch.append(c)
            used += size
        if batch:
            out.append(batch)
    return out


class Runner:
    """Holds the records of one evaluation and writes them (see the module docstring)."""

    def __init__(self, config: RunConfig, progress: Callable[[str, int, int], None] | None = None) -> None:
        unknown = [p for p in config.policies if p not in controllers.available()]
        if unknown:
            raise ValueError(f"unknown policy {unknown}; available: {', '.join(controllers.available())}")
        if config.seeds < 1:
            raise ValueError(f"--seeds must be at least 1, got {config.seeds}")
        if config.chunk < 1:
            raise ValueError(f"--chunk must be at least 1, got {config.chunk}")
        self.config = config
        self.progress = progress
        self.records: list[dict[str, Any]] = []
        self.notices: list[str] = []
        if config.out is not None:
            prepare_out(config.out, config.resume, config.overwrite)
            if config.resume:
                self.records = load_records(config.out / "results.json")
        self.meta = {"results_version": RESULTS_VERSION, "code_version": CODE_VERSION,
                     "primary_score": PRIMARY_SCORE_TEXT, "provenance": provenance(),
                     "started": time.strftime("%Y-%m-%dT%H:%M:%S"),
                     "suites": {s.name: {"version": s.version, "description": s.description,
                                         "scenarios": len(s.entries)} for s in config.suites}}
        self.timings: dict[str, float] = {}
        self.fingerprints: dict[str, str] = {}

    def run(self) -> list[dict[str, Any]]:
        """Run everything not yet recorded; returns all records."""
        for suite in self.config.suites:
            for policy in self.config.policies:
                t0 = time.perf_counter()
                self._run_policy(suite, policy)
                self.timings[f"{policy}/{suite.name}"] = time.perf_counter() - t0
        self.write(final=True)
        return self.records

    def _controller(self, policy: str, scenario: Scenario) -> Controller:
        controller = controllers.make(policy, ControlContext.from_scenario(scenario))
        self.fingerprints.setdefault(policy, fingerprint(controller))
        return controller

    def _todo(self, suite: Suite, policy: str, member: str, cells: list[_Cell], version: str) -> list[_Cell]:
        """The cells of ``member`` not validly recorded yet; drops (with a notice) recorded cells that are stale."""
        planned = {(c.digest, c.seed) for c in cells}
        members = registry.members(policy)
        valid, stale = set(), []
        kept = []
        for r in self.records:
            owner = r.get("member", r["policy"])
            if r["policy"] != policy or r["suite"] != suite.name or (owner != member and owner in members):
                kept.append(r)
            elif owner != member:
                stale.append(f"{r['scenario']} seed {r['seed']} (model {owner} is no longer one of {policy}'s)")
            elif (r["scenario_hash"], int(r["seed"])) not in planned:
                stale.append(f"{r['scenario']} seed {r['seed']} (scenario changed or no longer in the suite)")
            elif r.get("code_version") != CODE_VERSION or r.get("policy_fingerprint", "") != version:
                stale.append(f"{r['scenario']} seed {r['seed']} (recorded by code version {r.get('code_version')}, "
                             f"policy version {r.get('policy_fingerprint', '')[:12] or '?'})")
            else:
                kept.append(r)
                valid.add((r["scenario_hash"], int(r["seed"])))
        if stale:
            unique = sorted(set(stale))
            self.notices.append(f"{member} on {suite.name}: re-running {len(unique)} stale cell(s): "
                                f"{'; '.join(unique[:5])}{' …' if len(unique) > 5 else ''}")
        self.records = kept
        return [c for c in cells if (c.digest, c.seed) not in valid]

    def _run_policy(self, suite: Suite, policy: str) -> None:
        cells = _cells(suite, self.config.seeds)
        if not cells:
            return
        for member in registry.members(policy):  # a policy trained with several seeds: every seed's model
            self._controller(member, cells[0].entry.scenario)
            todo = self._todo(suite, policy, member, cells, self.fingerprints[member])
            finished = 0
            for batch in _batches(todo, self.config.chunk):
                controller = self._controller(member, batch[0].entry.scenario)
                label = f"{member} on {suite.name} ({finished + len(batch)}/{len(todo)} episodes)"
                report = self.progress
                callback = (lambda k, T, label=label, report=report: report(label, k, T)) if report else None
                traj = rollout(controller, [c.entry.scenario for c in batch], [c.seed for c in batch], callback)
                for b, c in enumerate(batch):
                    self.records.extend(_records_for(traj, b, policy, member, self.fingerprints[member], suite,
                                                     c.entry, c.seed, c.spec, c.digest))
                finished += len(batch)
                self.write()
        if policy in self.config.figures_for and self.config.out is not None:
            first = suite.entries[0].scenario
            traj = rollout(self._controller(policy, first), [first], [0])
            folder = self.config.out / "figures" / suite.name / policy.replace(":", "_")
            if first.task == "formation":
                from evaluation.formation_figures import formation_figures

                formation_figures(traj, 0, folder, policy)
            else:
                figures.paper_figures(traj, 0, folder, policy)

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
