"""Re-simulate a sample of a records file's episodes at this code and list where any differs from its record.

A committed table is only as good as the code that would make it again: [`differences`][] draws
``k`` episodes of a folder's records file (a fixed seed, so the same ones every time), rebuilds each
one's suite *at this code* (a named suite as it is now, which must still hold the recorded scenarios
in the recorded order; scenarios given on the command line from the specs the records file stores, a
built-in one checked against its current definition), builds the policy model, re-runs the episode's
batch and compares its records with the committed ones, field by field.  A folder made by
another code version, a scenario or suite that changed since, a policy whose gains or model changed
(its fingerprint) or any number that moved is a difference: the folder must be regenerated.

Numbers are compared to [`RELATIVE`][] (1e-12) of the larger: the core steps every episode on its
own (batches and threads give the same bits, ``envs/core.py``), a controller's batch is the one it
ran in, and the metrics are float64 reductions of the same float32 trajectory, so an episode re-run
reproduces its record exactly; the margin
only allows a math library that rounds a last bit otherwise, a thousand times below the tables'
printed precision and far below what any change of the physics, a controller or a metric moves.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

import policies
from controllers.base import ControlContext
from envs.scenarios import Scenario, builtin_scenarios, load_scenario
from evaluation.suites import Suite, SuiteEntry, available_suites, load_suite
from harness import records as records_file
from harness.jobs import CODE_VERSION, Job, run_job
from harness.recompute import load
from harness.runner import _batches, _cells

#: Relative tolerance of a re-simulated number against its record (module docstring).
RELATIVE = 1e-12

Episode = tuple[str, str, str, str, int]
"""(suite, policy, member, scenario hash, noise seed): one episode of one model."""


def sample(records: list[dict[str, Any]], k: int, seed: int = 0) -> list[Episode]:
    """``k`` of the records' episodes drawn without replacement by ``numpy.random.default_rng(seed)``, sorted."""
    episodes = sorted({(r["suite"], r["policy"], r["member"], r["scenario_hash"], r["seed"]) for r in records})
    rng = np.random.default_rng(seed)
    picked = rng.choice(len(episodes), size=min(k, len(episodes)), replace=False) if episodes else np.zeros(0, int)
    return sorted(episodes[int(i)] for i in picked)


def _suite(name: str, record: dict[str, Any], header: dict[str, Any], records: list[dict[str, Any]],
           suites: dict[str, Suite | str]) -> Suite | str:
    """Suite ``name`` as it runs at this code, its entries in the recorded order; or why it cannot be rebuilt."""
    if name in suites:
        return suites[name]
    plan = header["plan"].get(name)
    if name in available_suites():
        current = load_suite(name)
        hashes = [_hash(e.scenario) for e in current.entries]
        if current.version != record["suite_version"]:
            found: Suite | str = f"made for version {record['suite_version']} of suite {name} (now {current.version})"
        elif plan is not None and hashes != plan:
            changed = sorted(set(plan) ^ set(hashes))
            found = f"suite {name}'s scenarios changed since ({len(changed)} scenario hash(es) differ" + \
                (")" if changed else ", or their order)")
        else:
            found = current
    else:  # scenarios given on the command line: the recorded specs (a built-in one must still be the same)
        specs = {r["scenario_hash"]: r for r in records if r["suite"] == name}
        entries, found = [], ""
        for h in plan if plan is not None else sorted(specs, key=lambda h: (specs[h]["scenario"], h)):
            if h not in specs:
                continue  # a scenario of the plan the folder has no record of (a shard)
            r = specs[h]
            scenario = Scenario.from_dict(r["scenario_spec"])
            now = _hash(load_scenario(r["scenario"])) if r["scenario"] in builtin_scenarios() else h
            if now != h:
                found = f"built-in scenario {r['scenario']} changed since ({h}, now {now})"
                break
            entries.append(SuiteEntry(scenario, r["dimension"], r["value"]))
        found = found or Suite(name, record["suite_version"], "scenarios given on the command line", tuple(entries))
    suites[name] = found
    return found


def _hash(scenario: Scenario) -> str:
    from common.io import scenario_hash

    return scenario_hash(scenario.as_dict())


def _diff(old: Any, new: Any, where: str, out: list[str]) -> None:
    """Append to ``out`` every place where ``new`` differs from ``old`` (numbers to [`RELATIVE`][])."""
    if isinstance(old, dict) and isinstance(new, dict):
        for key in sorted(set(old) | set(new)):
            if key not in old or key not in new:
                out.append(f"{where}.{key}: {'new' if key not in old else 'gone'}")
            else:
                _diff(old[key], new[key], f"{where}.{key}", out)
    elif isinstance(old, list) and isinstance(new, list):
        if len(old) != len(new):
            out.append(f"{where}: {len(old)} values, now {len(new)}")
        for i, (a, b) in enumerate(zip(old, new, strict=False)):
            _diff(a, b, f"{where}[{i}]", out)
    elif _number(old) and _number(new):
        nan = math.isnan(old) or math.isnan(new)
        if (nan and not (math.isnan(old) and math.isnan(new))) or \
                (not nan and not math.isclose(old, new, rel_tol=RELATIVE, abs_tol=0.0)):
            out.append(f"{where}: {old!r}, now {new!r}")
    elif old != new or type(old) is not type(new):
        out.append(f"{where}: {old!r}, now {new!r}")


def _number(x: Any) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool)


def differences(folder: Any, k: int = 3, seed: int = 0) -> list[str]:
    """Where the re-simulated batches of ``k`` episodes of ``folder``'s records differ from them; [] if none.

    Each drawn episode is re-run in its own batch, the one a run from scratch gives it (the suite's
    cells in order, ``--chunk`` of the header, `harness.runner._batches`): a policy whose network
    multiplies a batch at once (a learned one) rounds its float32 products by the batch's shape, so run
    alone the same episode moves by 1e-7 to 2e-5 relative and no exact comparison would hold.  Every episode of a
    re-run batch is compared, not only the drawn one.
    """
    context, header, records = load(folder)
    problems: list[str] = []
    old = sorted({r["code_version"] for r in records} - {CODE_VERSION})
    if old:
        problems.append(f"records made by code version {', '.join(old)} (this is {CODE_VERSION})")
    by_episode: dict[Episode, list[dict[str, Any]]] = {}
    for r in records:
        by_episode.setdefault((r["suite"], r["policy"], r["member"], r["scenario_hash"], r["seed"]), []).append(r)
    suites: dict[str, Suite | str] = {}
    done: set[Episode] = set()
    for episode in sample(records, k, seed):
        if episode in done:
            continue
        suite_name, policy, member, h, noise_seed = episode
        mine = by_episode[episode]
        what = f"{member} on {suite_name}"
        suite = _suite(suite_name, mine[0], header, records, suites)
        if isinstance(suite, str):
            problems.append(f"{what}: {suite}")
            continue
        batch = next((b for b in _batches(_cells(suite, context.seeds), header["chunk"])
                      if any((c.digest, c.seed) == (h, noise_seed) for c in b)), None)
        if batch is None:
            problems.append(f"{what}: {mine[0]['scenario']} seed {noise_seed} is not one of the suite's episodes at "
                            f"{context.seeds} seed(s)")
            continue
        controller = policies.make(member, ControlContext.from_scenario(batch[0].entry.scenario))
        fingerprint = str(getattr(controller, "fingerprint", "") or "")
        if fingerprint != mine[0]["policy_fingerprint"]:
            problems.append(f"{what}: made by another version of the policy ({mine[0]['policy_fingerprint'][:12]}, "
                            f"now {fingerprint[:12]})")
            continue
        job = Job(suite, policy, member, fingerprint, [{}] * len(batch), batch)
        for cell, (_, new) in zip(batch, run_job(job), strict=True):
            key = (suite_name, policy, member, cell.digest, cell.seed)
            done.add(key)
            if key not in by_episode:
                continue  # an episode the folder did not record (a run with fewer seeds or a shard)
            diffs: list[str] = []
            _compare(by_episode[key], new, diffs)
            if diffs:
                problems.append(f"{what}/{cell.entry.scenario.name} seed {cell.seed}: {'; '.join(diffs[:4])}"
                                f"{' …' if len(diffs) > 4 else ''}")
    return problems


def _compare(old: list[dict[str, Any]], new: list[dict[str, Any]], out: list[str]) -> None:
    """The differences of one episode's re-simulated records ``new`` from its recorded ones ``old``."""
    if [r["agent"] for r in new] != [r["agent"] for r in old]:
        out.append(f"robots {[r['agent'] for r in old]}, now {[r['agent'] for r in new]}")
        return
    ignore = ("scenario_spec", "code_version")  # the spec is its hash's; the code version is checked once
    for a, b in zip(old, new, strict=True):
        _diff({k: v for k, v in a.items() if k not in ignore},
              {k: v for k, v in records_file.kept(b).items() if k not in ignore}, a["agent"], out)
