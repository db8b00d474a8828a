"""One job of an evaluation: a batch of cells of one policy member, what a worker runs, and its records.

A [`Job`][] holds names, keys and scenarios only (picklable: [`harness.distributed`][] sends it to Ray
workers); [`run_job`][] builds the member once from its name, runs the cells as one batched rollout and
scores every episode into its records.  The serial path ([`harness.runner.Runner`][]), seed groups
([`harness.group`][]) and Ray tasks all run this.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import numpy as np

import policies
from controllers.base import ControlContext
from evaluation.memory import episode_bytes
from evaluation.rollout import rollout
from evaluation.scoring import episode_metrics
from evaluation.suites import Suite, SuiteEntry
from policies.registry import kind

#: Version of everything that changes a score (physics, scenarios' meaning, metrics); a recorded cell of
#: another code version is re-run on resume.  Bump it with any change that alters a number in results.json.
CODE_VERSION = "5"  # 5: reset seeds mix the scenario's seed (noise_seed); records carry window_error

def trajectory_bytes(scenario: Any) -> int:
    """Bytes one episode of ``scenario`` may hold: log, core arrays, scoring's scratch ([`evaluation.memory`][])."""
    return episode_bytes(scenario)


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
            "score": ep["score"], "window_error": ep["window_error"], "reference_rms": ep["reference_rms"],
            "episode_collisions": ep["collisions"],
            "string_stability": ep["string_stability"], "metrics": agent,
            "events": [{"index": e["index"], "start": e["start"], "end": e["end"], **e["agents"][name]}
                       for e in ep["events"]],
            "scenario_spec": spec,
        })
    return out


def noise_seed(scenario_seed: int, realization: int) -> int:
    """The reset seed of noise realization ``realization`` (0, 1, …) of a scenario whose ``seed`` is ``scenario_seed``.

    Both count: two scenarios that differ only in ``seed`` draw different noise, and the k-th realization of
    each is its own stream (numpy's ``SeedSequence`` mixes the pair, so nearby pairs give unrelated streams).
    """
    state = np.random.SeedSequence([int(scenario_seed), int(realization)]).generate_state(1, dtype=np.uint64)
    return int(state[0] >> np.uint64(1))  # below 2**63: any int seed numpy and the core accept


@dataclasses.dataclass(frozen=True)
class _Cell:
    """One episode to run: a suite entry with its noise realization ``seed`` (0 … seeds − 1, the records' ``seed``)."""

    entry: SuiteEntry
    seed: int
    spec: dict[str, Any]
    digest: str

    @property
    def reset_seed(self) -> int:
        """The seed the episode is reset with: [`noise_seed`][] of the scenario's ``seed`` and the realization."""
        return noise_seed(self.entry.scenario.seed, self.seed)


@dataclasses.dataclass(frozen=True)
class Job:
    """One batch of cells of one policy member: what a worker runs (picklable: names, keys and scenarios)."""

    suite: Suite
    policy: str
    member: str
    fingerprint: str
    keys: list[dict[str, Any]]
    cells: list[_Cell]
    allow_unverified: bool = False
    """Load model files whose sha256 is missing or differs (``--allow-unverified-models``)."""


def run_job(job: Job, progress: Callable[[int, int], None] | None = None) -> list[tuple[dict[str, Any], list[Any]]]:
    """Run one job: a fresh controller, one batched rollout, the records of every cell; a pure function of ``job``."""
    controller = policies.make(job.member, ControlContext.from_scenario(job.cells[0].entry.scenario),
                               allow_unverified=job.allow_unverified)
    traj = rollout(controller, [c.entry.scenario for c in job.cells], [c.reset_seed for c in job.cells], progress)
    return [(key, _records_for(traj, b, job.policy, job.member, job.fingerprint, job.suite, c.entry, c.seed, c.spec,
                               c.digest)) for b, (key, c) in enumerate(zip(job.keys, job.cells, strict=True))]
