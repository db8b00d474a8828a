"""How long an evaluation will take, said before it starts: the cells left to run × calibrated costs.

The costs are CPU seconds measured on the 2-core machine of ``benchmarks/results/eval.json`` and
``eval_heldout.json`` (``python benchmarks/bench_eval.py``, 2026-12-16, load ≈ 1), fitted to
``time = robot-steps × ROBOT_STEP_S[kind] + batch-steps × BATCH_STEP_S``: ``pid`` on robustness (62
episodes in 9 batches, 762 000 robot-steps, 6.4 s) and on heldout (100 episodes in one batch, 1.2 M
robot-steps, 3.9 s) give 2.9 µs a robot-step and 78 µs a step of a batch (the Python loop, logging and
the controller's call, whatever the batch's size); the neuro-robust laws (``neurorobust-lp`` 11.6 s on
heldout) and learned models (3 seeds of ``ppo`` 12.3 s, ``neurorobust-lp+ppo`` 30.9 s) cost more a
robot-step.  Writing the folder after every batch re-ranks every table of it (bootstraps), which grows
with the episodes already recorded: `WRITE_S` + `WRITE_EPISODE_S` a recorded episode, and
the final tables and figures `FINAL_S` + `FINAL_EPISODE_S` an episode (measured 2026-12-22
on a robustness folder of 70, 350 and 1 190 episodes: 0.12, 0.55 and 1.7 s a write, 9.1 s the final
one).  A machine shared with other work stretches every figure: the line says it is an estimate.
"""

from __future__ import annotations

import dataclasses
from typing import Any

from harness.runner import _batches
from policies.registry import kind

#: CPU seconds one robot costs one control step, by the start of the policy's kind ([`policies.registry.kind`][]).
ROBOT_STEP_S = {"classical": 2.9e-6, "oracle": 3.0e-6, "neuro-robust": 8.5e-6}
#: The same for any other kind (learned models, plug-ins): per model of a seed group.
OTHER_ROBOT_STEP_S = 6.0e-6
#: CPU seconds one control step of a batch costs, whatever its size.
BATCH_STEP_S = 7.8e-5
#: CPU seconds of one rewrite of the output folder's results, and more per episode already recorded.
WRITE_S, WRITE_EPISODE_S = 0.05, 1.4e-3
#: CPU seconds of a suite's final tables and figures, and more per episode recorded.
FINAL_S, FINAL_EPISODE_S = 1.0, 7e-3
#: CPU seconds of one policy's episode figures (``--figures``).
FIGURES_S = 5.0


@dataclasses.dataclass(frozen=True)
class Estimate:
    """What a run has left to do and about how long it takes [s]."""

    episodes: int
    """Episodes to run (a seed group's models counted apiece)."""
    kept: int
    """Episodes of the plan already recorded in the output folder (``--resume``)."""
    batches: int
    """Batched rollouts to run."""
    seconds: float
    """Estimated wall time on an idle machine like the reference one [s]."""

    def line(self, cpus: int | None) -> str:
        """The one line printed before the run starts."""
        kept = f" ({self.kept:,} kept from before)" if self.kept else ""
        where = f"{cpus} cores" if cpus else "this machine"
        return (f"{self.episodes:,} episodes to run{kept} in {self.batches:,} batches: about {clock(self.seconds)} "
                f"on {where} (estimated from calibrated costs; a busy machine takes longer)")


def clock(seconds: float) -> str:
    """``40 s``, ``12 min``, ``1 h 35 min``: a duration as a person reads it."""
    if seconds < 59.5:
        return f"{max(seconds, 1):.0f} s"
    minutes = round(seconds / 60)
    return f"{minutes} min" if minutes < 60 else f"{minutes // 60} h {minutes % 60} min"


def robot_step_s(kind: str) -> float:
    """The calibrated cost of one robot-step of a policy of ``kind`` [s]."""
    return next((v for k, v in ROBOT_STEP_S.items() if kind.startswith(k)), OTHER_ROBOT_STEP_S)


def estimate(runner: Any) -> Estimate:
    """The [`Estimate`][] of ``runner`` (a planned [`harness.runner.Runner`][]): its cells not yet recorded."""
    config = runner.config
    seconds, episodes, batches = 0.0, 0, 0.0
    recorded = kept = len(runner.plan() & set(runner.cells))
    for suite in config.suites:
        for policy in config.policies:
            left = runner.left(suite, policy)
            members = max(len({m for m, _ in left}), 1)
            cells = [c for m, c in left]
            cost = robot_step_s(kind(policy))
            for batch in _batches(cells, config.chunk):
                steps = max(c.entry.scenario.num_steps for c in batch)
                robot_steps = sum(c.entry.scenario.num_steps * (c.entry.scenario.followers + 1) for c in batch)
                seconds += robot_steps * cost + steps * BATCH_STEP_S / members  # a seed group steps together
                recorded += len(batch)
                if config.out is not None:
                    seconds += (WRITE_S + WRITE_EPISODE_S * recorded) / members
                batches += 1 / members  # a seed group's models run as one batch
            episodes += len(cells)
            if cells and policy in config.figures_for and config.out is not None:
                seconds += FIGURES_S
    if config.out is not None:
        seconds += FINAL_S * len(config.suites) + FINAL_EPISODE_S * recorded
    return Estimate(episodes, kept, round(batches), seconds)
