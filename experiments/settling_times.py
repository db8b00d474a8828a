"""The measurement behind the success rule's settling allowance: windowed settling times after every change.

Usage: ``python experiments/settling_times.py [--suite heldout] [--policy dob,neurorobust-lp]``.

For each policy and every change of every episode of the suite (the start, each event's onset and end),
the seconds after it from which every 1 s window up to the next change has its RMS tracking error within
the success band ([`evaluation.metrics.window_settling_time`][], band 2 % of the reference's RMS wheel
speed, the worst robot and wheel); printed as how many settled at once, within 1 s, later, never, and the
settling times between 0 and 5 s.  One noise seed (the scenario's own).  [`evaluation.success`][] cites
its output for ``heldout`` and ``dob``, ``neurorobust-lp``.
"""

from __future__ import annotations

import argparse
import math

import numpy as np

import policies
from controllers.base import ControlContext
from evaluation import metrics as m
from evaluation.rollout import rollout
from evaluation.suites import load_suite
from evaluation.tasks.wheel_speed import WHEEL_TOLERANCE


def settling_times(policy: str, suite: str) -> list[float]:
    """Every change's windowed settling time [s] of ``policy`` on ``suite`` (failed episodes left out)."""
    scenarios = load_suite(suite).scenarios
    groups: dict[tuple[float, float, int, str], list[int]] = {}
    for i, s in enumerate(scenarios):
        groups.setdefault((s.control_dt, s.torque_limit, s.followers, s.task), []).append(i)
    out = []
    for members in groups.values():
        batch = [scenarios[i] for i in members]
        traj = rollout(policies.make(policy, ControlContext.from_scenario(batch[0])), batch)
        for b, s in enumerate(batch):
            if traj.failed[b]:
                continue
            end = s.duration + 0.5 * s.control_dt
            e = (traj.omega[:, b] - traj.target[:, b]).astype(float)
            band = WHEEL_TOLERANCE * float(np.sqrt(np.nanmean(traj.curve[:, b, 0][m.window_mask(traj.time, 0, end)]
                                                              .astype(float) ** 2)))
            changes = sorted({0.0, *(t for ev in s.events for t in (ev.start, ev.end) if t < s.duration)})
            for c0, c1 in zip(changes, [*changes[1:], end], strict=True):
                value = m.window_settling_time(e, traj.time, c0, c1, band, int(round(m.SUCCESS_WINDOW / s.control_dt)))
                if not math.isnan(value):
                    out.append(value)
    return out


def main(argv: list[str] | None = None) -> int:
    """Print the settling times of each policy (module docstring)."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--suite", default="heldout")
    parser.add_argument("--policy", default="dob,neurorobust-lp", help="comma-separated policy names")
    args = parser.parse_args(argv)
    for policy in args.policy.split(","):
        times = np.array(settling_times(policy, args.suite))
        late = times[np.isfinite(times) & (times > 0)]
        print(f"{policy} on {args.suite}: {times.size} changes; settled at once {np.sum(times == 0)}, within "
              f"{m.SETTLING_ALLOWANCE:g} s {np.sum((times > 0) & (times <= m.SETTLING_ALLOWANCE))}, later "
              f"{late.size - np.sum(late <= m.SETTLING_ALLOWANCE)}, never {np.sum(np.isinf(times))}")
        print("  settling times in (0, 5] s:", " ".join(f"{v:.2f}" for v in np.sort(late[late <= 5.0])))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
