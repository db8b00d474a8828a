"""A reference score for scale beside a small run: what a newcomer's single number is to be read against."""

from __future__ import annotations

from typing import Any

from harness.runner import RunConfig, Runner

#: The row a newcomer reads a score against ([`for_scale`][]): the paper's controller without its estimator.
REFERENCE = "nominal-fl"
#: Most episodes of a run that [`for_scale`][] runs the reference on (it is a one-line aside, not a run).
SCALE_EPISODES = 4


def for_scale(config: Any) -> str | None:
    """One line with [`REFERENCE`][]'s score on a small run's episodes, or None where it would not help.

    For a run of one suite of wheel-speed scenarios, at most [`SCALE_EPISODES`][] episodes (each at most
    10 followers and 120 s), that does not evaluate the reference itself: a newcomer's ``--scenario paper``
    prints a score of 0.0050 with nothing beside it to say whether that is good.  The reference runs on
    the same episodes (scenarios and seeds; the paper's 60 s episode took 1.9 s on a shared 2-core
    machine) and is written nowhere: the line says it is for scale.  ``config`` is the run's
    [`harness.runner.RunConfig`][].
    """
    if REFERENCE in config.policies or len(config.suites) != 1:
        return None
    suite = config.suites[0]
    scenarios = [e.scenario for e in suite.entries]
    episodes = sum(config.seeds if s.sensor_noise > 0 else 1 for s in scenarios)
    if (not scenarios or episodes > SCALE_EPISODES
            or any(s.task != "wheel_speed" or s.followers > 10 or s.duration > 120.0 for s in scenarios)):
        return None
    runner = Runner(RunConfig([REFERENCE], [suite], config.seeds, success_tolerance=config.success_tolerance))
    runner.run()
    rows = [r for rs in runner.leaderboards().values() for r in rs if r["policy"] == REFERENCE]
    if not rows:
        return None
    row = rows[0]
    where = "this scenario" if len(scenarios) == 1 else "these scenarios"
    return (f"for scale: {REFERENCE} (Table 1's nominal model, no estimator) scores {row['iqm']:.4f} on {where} "
            f"(success {100 * row['success_rate']:.0f} %; lower is better); run beside yours, not recorded")
