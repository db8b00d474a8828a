"""A seed group's models stepped in one rollout: one loop for the members of a policy trained with several seeds.

A policy trained with several seeds (``ppo`` = ``ppo@seed0``, ``@seed1``, ``@seed2``) is scored on every episode
by each of its models.  Run one member after the other, each pays the rollout's per-step overhead (logging, the
kernel call, the Python loop: about as much as a small network's step on a one-episode batch) on its own.
[`stack_jobs`][] puts the members' batches of the same cells together and [`run_group`][] runs them as one
batch of M × B episodes, member m driving episodes m·B … (m + 1)·B − 1 through [`Stacked`][]: every
episode is the one it is alone (the kernel's episodes are independent, and each member sees only its own
block), so the records are those of one member at a time.

What differs: a member that *raises* fails the live episodes of the whole group (a member's non-finite actions
still fail only its own episodes).  Only seed groups ([`policies.registry.members`][]) are stacked, and
only up to ``--chunk`` episodes and the batch memory budget together.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

import policies
from controllers.base import ControlContext, Controller, observation_for
from evaluation.rollout import rollout
from harness.jobs import _records_for, run_job, trajectory_bytes


class Stacked:
    """The controllers ``members`` as one over ``len(members) × size`` episodes, member m on block m.

    ``act`` gives each member its block of the observation (and of the truth, if it reads it) and stacks
    their actions; ``estimate`` and ``identifier_state`` are the members' stacked (NaN where a member has
    none; None when none has one).
    """

    observes_formation = True  # each member takes what it observes with observation_for

    def __init__(self, members: Sequence[Controller], size: int) -> None:
        self.members = list(members)
        self.size = int(size)
        self.name = "+".join(getattr(m, "name", "?") for m in self.members)
        self.uses_ground_truth = any(getattr(m, "uses_ground_truth", False) for m in self.members)
        self.estimate: np.ndarray | None = None
        self.identifier_state: np.ndarray | None = None

    def _block(self, m: int) -> slice:
        return slice(m * self.size, (m + 1) * self.size)

    def reset(self, indices: Any = None) -> None:
        """Reset every member (``indices``: the stacked episodes, each member told its own)."""
        rows = None if indices is None else np.asarray(indices, dtype=np.int64).reshape(-1)
        for m, member in enumerate(self.members):
            if rows is None:
                member.reset()
            else:
                mine = rows[(rows >= m * self.size) & (rows < (m + 1) * self.size)] - m * self.size
                if len(mine):
                    member.reset(mine)
        self.estimate = self.identifier_state = None

    def act(self, obs: np.ndarray, truth: np.ndarray | None = None) -> np.ndarray:
        """Actions ``(M·size, n, 2)``: member m's for its block of ``obs`` ``(M·size, n, F)``."""
        actions, estimates, idents = [], [], []
        for m, member in enumerate(self.members):
            block = self._block(m)
            mine = truth[block] if truth is not None and member.uses_ground_truth else None
            actions.append(np.asarray(member.act(observation_for(member, obs[block]), mine), dtype=float))
            estimates.append(getattr(member, "estimate", None))
            idents.append(getattr(member, "identifier_state", None))
        shape = actions[0].shape
        self.estimate = _stack(estimates, shape)
        self.identifier_state = _stack(idents, shape)
        return np.concatenate(actions, axis=0)


def _stack(parts: list[Any], shape: tuple[int, ...]) -> np.ndarray | None:
    """The members' arrays stacked (NaN for a member's None or misshapen one); None when every one is None."""
    if all(p is None for p in parts):
        return None
    return np.concatenate([np.asarray(p, dtype=float) if isinstance(p, np.ndarray) and p.shape == shape
                           else np.full(shape, np.nan) for p in parts], axis=0)


def stack_jobs(jobs: Sequence[Any], chunk: int, budget: int) -> list[list[Any]]:
    """``jobs`` ([`harness.jobs.Job`][]) in groups run as one rollout, in their order of first appearance.

    Jobs of different members of one policy over the same cells (scenario hashes and seeds, in order) are
    grouped, at most ``chunk`` episodes and ``budget`` bytes of logs a group; any other job runs alone.
    """
    same: dict[tuple[Any, ...], list[Any]] = {}
    for job in jobs:
        key = (job.policy, tuple((c.digest, c.seed) for c in job.cells))
        same.setdefault(key, []).append(job)
    groups: list[list[Any]] = []
    for peers in same.values():
        size = sum(trajectory_bytes(c.entry.scenario) for c in peers[0].cells)
        per = max(1, min(chunk // max(len(peers[0].cells), 1), budget // max(size, 1)))
        groups += [peers[i:i + per] for i in range(0, len(peers), per)]
    order = {id(job): i for i, job in enumerate(jobs)}
    return sorted(groups, key=lambda g: order[id(g[0])])


def run_group(jobs: Sequence[Any], progress: Callable[[int, int], None] | None = None) -> list[tuple[dict, list]]:
    """Run jobs of the same cells as one rollout ([`Stacked`][]); their (key, records) as [`run_job`][] gives."""
    if len(jobs) == 1:
        return run_job(jobs[0], progress)
    cells = jobs[0].cells
    context = ControlContext.from_scenario(cells[0].entry.scenario)
    group = Stacked([policies.make(j.member, context, allow_unverified=j.allow_unverified) for j in jobs], len(cells))
    traj = rollout(group, [c.entry.scenario for c in cells] * len(jobs), [c.reset_seed for c in cells] * len(jobs),
                   progress)
    return [(key, _records_for(traj, m * len(cells) + b, job.policy, job.member, job.fingerprint, job.suite, c.entry,
                               c.seed, c.spec, c.digest))
            for m, job in enumerate(jobs) for b, (key, c) in enumerate(zip(job.keys, job.cells, strict=True))]
