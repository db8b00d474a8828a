"""Evaluate policies on suites: batched rollouts, per-episode cell files, atomic result files, resume, shards.

``run(config)`` is what ``evaluate.py`` calls.  For every suite and policy it runs all the
suite's episodes (scenarios × seeds) as batches through the batched core (one batch per
control period, torque limit and chain length, since a controller is built for one of each;
at most ``chunk`` episodes at a time), scores every episode, writes each episode's records as
its own *cell file* ([`harness.cells`][]), and after every batch rewrites ``results.json``,
``leaderboard.md`` and ``leaderboard.csv`` atomically from the cell files, so a run killed at any
moment leaves complete files and ``resume`` skips the cells already written.  ``shard = (i, N)``
runs only the cells whose digest is i modulo N (batch schedulers); the serial, sharded and Ray
([`harness.distributed`][]) paths write the same cell files, and a run with every cell present
only merges.

An output folder is never silently mixed ([`harness.outfolder`][]): a non-empty folder is refused
unless the run resumes it (``resume``) or replaces what evaluations wrote there (``overwrite``, by the
folder's manifest: a user's files stay).  A cell is keyed by (policy, member, the policy's fingerprint
(its gains, or its model's sha256), suite and its version, scenario hash, seed, code version).  On
resume a valid cell is never removed because this run did not ask for it (another scenario, fewer
seeds); an invalid one (other code, another version of the policy or the suite, an edited scenario
file of the same name) is moved to ``cells/stale/`` and run again if planned, and
`Runner.notices` says which and why.  Every write merges the cell files on disk under the
folder's lock, so two processes writing one folder (or the shards of a batch array) lose nothing, and
a table ranks only policies that ran the same episodes.
"""

from __future__ import annotations

import dataclasses
import json
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import policies
from common.io import provenance, read_capped, scenario_hash
from controllers.base import ControlContext, Controller
from envs.scenarios import Scenario
from evaluation import analysis, memory
from evaluation.episode_figures import episode_figures
from evaluation.rollout import rollout
from evaluation.scoring import PRIMARY_SCORE_TEXT
from evaluation.suites import ROBUSTNESS_GRID, Suite
from harness import cells as cellfiles
from harness import outfolder, results
from harness import records as records_file
from harness.distributed import run_on_ray
from harness.group import run_group, stack_jobs
from harness.jobs import CODE_VERSION, Job, _Cell, trajectory_bytes
from policies import registry
from policies.registry import kind, training_budget

RESULTS_VERSION = results.RESULTS_VERSION

#: Largest results.json read when importing a folder of the format before cells [bytes].
MAX_RESULTS_BYTES = 2**30

#: Memory one batch's logged trajectories may take [bytes] ([`evaluation.memory.MEMORY_BUDGET`][]).
MEMORY_BUDGET = memory.MEMORY_BUDGET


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
    """Replace what earlier evaluations wrote into a non-empty ``out`` (its manifest: [`harness.outfolder`][])."""
    shard: tuple[int, int] | None = None
    """(i, N): run only the cells of shard i of N (their digest modulo N); None: every cell."""
    ray: str | None = None
    """Run the cells as Ray tasks on this cluster address (``local``, ``auto``, ``ray://…``); None: serially."""
    success_tolerance: float | None = None
    """Success tolerance for every suite's tables (a fraction, [`evaluation.success`][]); None: each suite's own."""
    compare: list[tuple[str, str]] = dataclasses.field(default_factory=list)
    """Pairs of policies compared paired on every suite beside the top five ([`evaluation.paired`][])."""
    allow_unverified: bool = False
    """Load model files whose sha256 is missing or differs (``--allow-unverified-models``)."""


def prepare_out(out: Path, resume: bool, overwrite: bool, suites: list[Suite] | None = None) -> list[str]:
    """Check ``out`` before anything is simulated (see [`harness.outfolder`][]); returns notices.

    A folder this project did not make is refused unless empty; a non-empty one of its own unless
    resuming or overwriting; overwriting removes the files that evaluations wrote there (its manifest)
    and nothing else; a user's file at a name this run writes (``suites``' tables and figures) is
    refused; the folder is proved writable.
    """
    return outfolder.prepare(out, resume, overwrite, planned_files(suites or []))


def planned_files(suites: list[Suite]) -> list[str]:
    """The top-level files a run of ``suites`` writes besides [`harness.outfolder.RESULT_FILES`][]."""
    names = []
    for suite in suites:
        stem = analysis.file_stem(suite.name)
        names += [f"leaderboard_{stem}.png", f"profile_{stem}.png", f"paired_{stem}.md", f"paired_{stem}.png"]
        if suite.name == "robustness":
            names += ["robustness_scores.md", "robustness_success.png"]
            names += [f"robustness_{d}.png" for d in ROBUSTNESS_GRID]
    return names


#: The first line of a leaderboard.md written before its run finished (and the comment line of its CSV).
PARTIAL = "PARTIAL: {done} of {total} cells of this run are done (the run is still going, or was stopped: " \
          "--resume completes it); these tables rank only the episodes run so far."
#: The same for the tables of one shard's run (``--shard I/N``).
SHARD_PARTIAL = "PARTIAL: the cells of shard {shard} only; a last run with --resume and no --shard merges every " \
                "shard's cells into the full tables."


def fingerprint(policy: Any) -> str:
    """What identifies this version of a policy: its ``fingerprint`` attribute, or '' if it has none."""
    return str(getattr(policy, "fingerprint", "") or "")


def load_records(path: Path) -> list[dict[str, Any]]:
    """Records of an existing results.json (empty if there is none); a file of any other shape raises naming it."""
    if not path.is_file():
        return []
    try:
        data = json.loads(read_capped(path, MAX_RESULTS_BYTES, "a results file", follow=False))
    except (ValueError, UnicodeDecodeError) as err:
        raise ValueError(f"{path} is not valid JSON ({err}); move it away or pass --overwrite") from None
    records = data.get("records") if isinstance(data, dict) else None
    if not isinstance(records, list) or not all(isinstance(r, dict) and {"policy", "suite", "scenario_hash", "seed"}
                                                <= set(r) for r in records):
        raise ValueError(f"{path} is not a results file of this project (it must be an object with a list of "
                         f"records); move it away or pass --overwrite")
    for i, r in enumerate(records):
        bad = [f for f, t in (("policy", str), ("suite", str), ("scenario_hash", str), ("seed", int))
               if not isinstance(r[f], t) or isinstance(r[f], bool)]
        if bad:
            raise ValueError(f"{path}: record {i} has a {' and a '.join(bad)} of the wrong type "
                             f"({', '.join(f'{f}={r[f]!r}' for f in bad)}); move the file away or pass --overwrite")
    return records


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
    """Cells in batches of at most ``chunk`` episodes whose logs fit [`MEMORY_BUDGET`][].

    Grouped first by what a controller is built for: control period, torque limit, chain length, task
    and formation offset.
    """
    groups: dict[tuple[Any, ...], list[_Cell]] = {}
    for c in cells:
        s = c.entry.scenario
        offset = ControlContext.from_scenario(s).formation_offset  # the task's offset (formation: d)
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
        unknown = [p for p in config.policies if p not in policies.available()]
        if unknown:
            raise ValueError(registry.unknown(unknown[0]))
        if config.seeds < 1:
            raise ValueError(f"--seeds must be at least 1, got {config.seeds}")
        if config.chunk < 1:
            raise ValueError(f"--chunk must be at least 1, got {config.chunk}")
        self.config = config
        self.progress = progress
        self.cells: dict[str, dict[str, Any]] = {}
        """Every cell of the output folder (and of this run) by digest: {"key", "records"}."""
        self.notices: list[str] = []
        self.planned: set[str] | None = None
        """Digests of every cell this run asks for ([`plan`][]; None until planned)."""
        self._plan: dict[tuple[str, str], list[tuple[str, str, _Cell]]] = {}
        self._hold: outfolder.Hold | None = None
        if config.out is not None:
            self.notices += prepare_out(config.out, config.resume, config.overwrite, config.suites)
            self._hold = outfolder.hold(config.out)  # shared while this run writes: --overwrite waits for it
            if config.resume:
                self.cells = cellfiles.read_cells(config.out)
                if not self.cells:  # a folder of the previous format, or a committed one (its records file only):
                    # its records become cell files
                    committed = config.out / records_file.RECORDS_FILE
                    self._import(load_records(config.out / "results.json") or
                                 (records_file.read(committed)[1] if committed.is_file() else []))
                self._set_aside_other_code()
        self.meta = {"results_version": RESULTS_VERSION, "code_version": CODE_VERSION,
                     "primary_score": PRIMARY_SCORE_TEXT, "provenance": provenance(),
                     "started": time.strftime("%Y-%m-%dT%H:%M:%S"),
                     "suites": {s.name: {"version": s.version, "description": s.description,
                                         "scenarios": len(s.entries)} for s in config.suites}}
        self.timings: dict[str, float] = {}
        self.fingerprints: dict[str, str] = {}
        self.simulation = {"provenance": self.meta["provenance"], "code_version": CODE_VERSION, "chunk": config.chunk,
                           "plan": {s.name: [scenario_hash(e.scenario.as_dict()) for e in s.entries]
                                    for s in config.suites}}
        """What the records file's header says of this run ([`harness.records.SIMULATION_FIELDS`][])."""

    def run(self) -> list[dict[str, Any]]:
        """Run everything not yet recorded (serially, or on Ray); returns all records."""
        try:
            self.plan()
            if self.config.ray is not None:
                t0 = time.perf_counter()
                run_on_ray(self, self.config.ray)
                self.timings["ray"] = time.perf_counter() - t0
            else:
                for suite in self.config.suites:
                    for policy in self.config.policies:
                        t0 = time.perf_counter()
                        self._run_policy(suite, policy)
                        self.timings[f"{policy}/{suite.name}"] = time.perf_counter() - t0
            self.write(final=True)
        finally:
            if self._hold is not None:
                self._hold.release()
        return self.records

    def plan(self) -> set[str]:
        """The digests of every cell this run asks for (each member built once for its fingerprint); cached."""
        if self.planned is None:
            shard = self.config.shard
            self._plan = {}
            for suite in self.config.suites:
                cells = _cells(suite, self.config.seeds)
                for policy in self.config.policies:
                    mine = self._plan.setdefault((suite.name, policy), [])
                    for member in registry.members(policy) if cells else []:
                        if member not in self.fingerprints:
                            self._controller(member, cells[0].entry.scenario)
                        mine += [(member, d, c) for c in cells
                                 for d in [cellfiles.digest(self._key(suite, policy, member,
                                                                      self.fingerprints[member], c))]
                                 if shard is None or cellfiles.shard_of(d, shard[1]) == shard[0]]
            self.planned = {d for cells in self._plan.values() for _, d, _ in cells}
        return self.planned

    def left(self, suite: Suite, policy: str) -> list[tuple[str, _Cell]]:
        """The planned cells of ``policy`` on ``suite`` not recorded yet, as (member, cell)."""
        self.plan()
        return [(m, c) for m, d, c in self._plan.get((suite.name, policy), []) if d not in self.cells]

    def kept_of(self, suite: Suite, policy: str) -> int:
        """How many planned cells of ``policy`` on ``suite`` are recorded (every member's)."""
        self.plan()
        return sum(d in self.cells for _, d, _ in self._plan.get((suite.name, policy), []))

    def kept(self) -> tuple[int, int]:
        """(cells of this run's plan that are done and kept, cells planned): what an interrupted run reports."""
        planned = self.plan() if self.planned is None else self.planned
        return len(planned & set(self.cells)), len(planned)

    def _controller(self, policy: str, scenario: Scenario) -> Controller:
        controller = policies.make(policy, ControlContext.from_scenario(scenario),
                                   allow_unverified=self.config.allow_unverified)
        self.fingerprints.setdefault(policy, fingerprint(controller))
        return controller

    @property
    def records(self) -> list[dict[str, Any]]:
        """Every record of every cell, in the deterministic order of [`harness.cells.merged_records`][]."""
        return cellfiles.merged_records(self.cells.values())

    def _import(self, records: list[dict[str, Any]]) -> None:
        """Cell files from the records of a results.json written before cells existed."""
        grouped: dict[str, dict[str, Any]] = {}
        for r in records:
            key = cellfiles.cell_key(r["policy"], r.get("member", r["policy"]), r.get("policy_fingerprint", ""),
                                     r["suite"], r.get("suite_version", 0), r["scenario_hash"], r["seed"],
                                     str(r.get("code_version")))
            grouped.setdefault(cellfiles.digest(key), {"key": key, "records": []})["records"].append(r)
        for cell in grouped.values():
            problem = cellfiles.problem_of(cell)
            if problem:
                raise ValueError(f"{self.config.out}/results.json is not a results file of this project ({problem}); "
                                 f"move it away or pass --overwrite")
            self.store(cell["key"], cell["records"])

    def store(self, key: dict[str, Any], records: list[dict[str, Any]]) -> None:
        """Keep a finished cell, written to its file first when there is an output folder (once per key)."""
        out = self.config.out
        d = cellfiles.write_cell(out, key, records) if out is not None else cellfiles.digest(key)
        self.cells[d] = {"key": key, "records": records}

    def _set_aside(self, d: str) -> None:
        """Stop merging an invalid cell; its file moves to ``cells/stale/`` (kept: nothing is deleted)."""
        self.cells.pop(d, None)
        if self.config.out is not None:
            cellfiles.set_aside(self.config.out, d)

    def _set_aside_other_code(self) -> None:
        """Set aside every cell recorded by another code version (its scores may differ from today's)."""
        old = sorted((d for d, c in self.cells.items() if c["key"]["code_version"] != CODE_VERSION),
                     key=lambda d: (self.cells[d]["key"]["policy"], d))
        if old:
            versions = sorted({self.cells[d]["key"]["code_version"] for d in old})
            policies = sorted({self.cells[d]["key"]["policy"] for d in old})
            for d in old:
                self._set_aside(d)
            self.notices.append(f"set aside {len(old)} cell(s) recorded by code version {', '.join(versions)} (this "
                                f"is {CODE_VERSION}) in {cellfiles.CELLS_DIR}/{cellfiles.STALE_DIR}/: "
                                f"{', '.join(policies)}; the cells of this run's plan among them are run again")

    def _key(self, suite: Suite, policy: str, member: str, version: str, c: _Cell) -> dict[str, Any]:
        return cellfiles.cell_key(policy, member, version, suite.name, suite.version, c.digest, c.seed, CODE_VERSION)

    def _todo(self, suite: Suite, policy: str, member: str, cells: list[_Cell],
              version: str) -> list[tuple[dict[str, Any], _Cell]]:
        """The cells of ``member`` not written yet (keys and cells); sets aside (with a notice) the invalid ones.

        A cell is invalid when its scenario (by name) is planned with another spec (the file was edited), when
        this member's current version (fingerprint) or the suite's version differs from the one it was made
        with, or when its model is no longer one of the policy's; a valid cell that this run does not plan
        (another scenario, more seeds) is kept as it is.
        """
        planned = {cellfiles.digest(k): (k, c) for c in cells for k in [self._key(suite, policy, member, version, c)]}
        pairs = {(c.digest, c.seed) for c in cells}
        hashes: dict[str, set[str]] = {c.entry.scenario.name: set() for c in cells}
        for c in cells:
            hashes[c.entry.scenario.name].add(c.digest)
        members = registry.members(policy)
        done, invalid = set(), []
        for d, cell in list(self.cells.items()):
            k = cell["key"]
            if k["policy"] != policy or k["suite"] != suite.name:
                continue
            if k["member"] == member and d in planned:
                done.add(d)
                continue
            scenario = cell["records"][0]["scenario"] if cell["records"] else k["scenario_hash"][:12]
            if k["member"] == member and k["scenario_hash"] not in hashes.get(scenario, {k["scenario_hash"]}):
                why = "its scenario file changed since"
            elif k["member"] == member and k["policy_fingerprint"] != version:
                why = f"made by another version of the policy ({k['policy_fingerprint'][:12] or '?'}, now " \
                      f"{version[:12] or '?'})"
            elif k["member"] == member and k["suite_version"] != suite.version:
                why = f"made for version {k['suite_version']} of the suite (now {suite.version})"
            elif k["member"] not in members:
                why = f"model {k['member']} is no longer one of {policy}'s"
            else:
                continue  # a valid cell this run does not plan, or another member's
            rerun = "run again" if (k["scenario_hash"], k["seed"]) in pairs else \
                "its new spec is run" if why.startswith("its scenario") else "not in this run"
            invalid.append(f"{scenario} seed {k['seed']} ({why}; {rerun})")
            self._set_aside(d)
        if invalid:
            unique = sorted(set(invalid))
            self.notices.append(f"{member} on {suite.name}: set aside {len(unique)} invalid cell(s) in "
                                f"{cellfiles.CELLS_DIR}/{cellfiles.STALE_DIR}/: "
                                f"{'; '.join(unique[:5])}{' …' if len(unique) > 5 else ''}")
        shard = self.config.shard
        return [(k, c) for d, (k, c) in planned.items()
                if d not in done and (shard is None or cellfiles.shard_of(d, shard[1]) == shard[0])]

    def jobs(self, suite: Suite, policy: str) -> list[Job]:
        """The batches of cells of ``policy`` on ``suite`` still to run (every member's), stale cells deleted."""
        cells = _cells(suite, self.config.seeds)
        out: list[Job] = []
        for member in registry.members(policy) if cells else []:  # a policy trained with several seeds: every seed
            if member not in self.fingerprints:
                self._controller(member, cells[0].entry.scenario)
            todo = self._todo(suite, policy, member, cells, self.fingerprints[member])
            keys = {id(c): k for k, c in todo}
            for batch in _batches([c for _, c in todo], self.config.chunk):
                out.append(Job(suite, policy, member, self.fingerprints[member], [keys[id(c)] for c in batch], batch,
                               self.config.allow_unverified))
        return out

    def _run_policy(self, suite: Suite, policy: str) -> None:
        kept = self.kept_of(suite, policy)  # recorded before (--resume): counted as done, not as this run's rate
        jobs = self.jobs(suite, policy)
        total, finished = kept + sum(len(j.cells) for j in jobs), kept
        for group in stack_jobs(jobs, self.config.chunk, MEMORY_BUDGET):  # a seed group's members in one loop
            size = sum(len(j.cells) for j in group)
            label = f"{group[0].member if len(group) == 1 else policy} on {suite.name} ({finished + size}/{total} " \
                    f"episodes{f', {kept} kept' if kept else ''})"
            report = self.progress
            callback = (lambda k, T, label=label, report=report: report(label, k, T)) if report else None
            for key, records in run_group(group, callback):
                self.store(key, records)
            finished += size
            self.write()
        self.figures(suite, policy)

    def figures(self, suite: Suite, policy: str) -> None:
        """Draw the figures ``--figures`` asks for of ``policy`` on ``suite``'s first scenario."""
        if policy in self.config.figures_for and self.config.out is not None:
            first = suite.entries[0].scenario
            traj = rollout(self._controller(policy, first), [first], [0])
            into = f"figures/{suite.name}/{registry.folder_name(policy)}"
            with tempfile.TemporaryDirectory(prefix="lf-evaluate-figures-") as staged:
                episode_figures(traj, 0, Path(staged), policy)  # drawn apart, then installed with no link followed
                with outfolder.locked(self.config.out):  # the manifest has one writer at a time
                    outfolder.install(self.config.out, Path(staged), into)

    def leaderboards(self, records: list[dict[str, Any]] | None = None) -> dict[str, list[dict[str, Any]]]:
        """Leaderboard rows per suite and set of episodes (of ``records``: the merged cells unless given).

        Every suite of the folder's records has a table, this run's suites first.  A table ranks only
        policies that ran the same episodes ([`evaluation.leaderboard.episode_sets`][]): the policies of
        a suite that ran other ones (another scenario file, other seeds) get a table of their own, titled
        ``SUITE (episode set N)``.
        """
        records = self.records if records is None else records
        return results.leaderboards(records, self.context(records))

    def context(self, records: list[dict[str, Any]], updated: str = "", final: bool = False) -> results.Context:
        """What this run's tables need beside ``records`` ([`harness.results.Context`][])."""
        kinds = {r["policy"]: r.get("kind", "") for r in records}
        kinds.update({p: kind(p) for p in self.config.policies})
        names = results.board_names(records, [s.name for s in self.config.suites])
        prov: dict[str, Any] = self.meta["provenance"]  # type: ignore[assignment]
        return results.Context(tuple(s.name for s in self.config.suites), tuple(self.config.policies), kinds,
                               {p: training_budget(p) for p in kinds}, {s: self.tolerance(s) for s in names},
                               tuple(self.config.compare), self.config.seeds, str(prov["git_commit"]), updated,
                               final)

    def tolerance(self, suite: str) -> float | None:
        """The success tolerance of ``suite``'s tables: ``--success-tolerance``, else the suite's, else None."""
        if self.config.success_tolerance is not None:
            return self.config.success_tolerance
        return next((s.success_tolerance for s in self.config.suites if s.name == suite), None)

    def write(self, final: bool = False) -> None:
        """Rewrite the result files atomically from every cell file of the folder (no-op without ``out``).

        The merge holds the folder's lock and first reads the cells another writer added
        ([`harness.cells.sync`][]), so two evaluations of one folder lose neither's records.
        """
        out = self.config.out
        if out is None:
            return
        with outfolder.locked(out):
            cellfiles.sync(out, self.cells)
            self._write(out, final)

    def _write(self, out: Path, final: bool) -> None:
        records = self.records  # the merge of the cells, once per write
        updated = time.strftime("%Y-%m-%dT%H:%M:%S")
        meta = {**self.meta, "updated": updated, "complete": final, "timings_s": self.timings}
        done, total = self.kept()
        partial = "" if final and done == total else PARTIAL.format(done=done, total=total)
        if final and self.config.shard is not None:  # complete as a shard, partial as a table
            partial = SHARD_PARTIAL.format(shard=f"{self.config.shard[0]}/{self.config.shard[1]}")
        results.write(out, records, self.context(records, updated, final), meta, self.simulation, partial)
