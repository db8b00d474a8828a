"""The wheel speeds an ideal follower needs on each formation episode, against the law's 20 rad/s cap.

Usage: ``python experiments/formation_feasibility.py [--suite formation] [--suite formation-stress]``.

For every episode without a formation change, the peak wheel speed of each follower held exactly on
its slot ([`evaluation.formation_feasibility.ideal_follower_wheel_speeds`][]); episodes above the cap
are marked.  The 4-follower Lissajous episodes of ``formation-stress`` need 27–58 rad/s
([`evaluation.suites`][]).
"""

from __future__ import annotations

import argparse

from controllers.formation import DEFAULTS
from evaluation.formation_feasibility import ideal_follower_wheel_speeds
from evaluation.suites import load_suite


def main(argv: list[str] | None = None) -> int:
    """Print each episode's peak ideal-follower wheel speeds (module docstring)."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--suite", action="append", default=[])
    args = parser.parse_args(argv)
    cap = DEFAULTS["max_wheel_speed"]
    for suite in args.suite or ["formation", "formation-stress"]:
        for s in load_suite(suite).scenarios:
            if any(e.formation is not None for e in s.events):
                continue
            peaks = ideal_follower_wheel_speeds(s)
            mark = "  above the cap" if peaks.max() > cap else ""
            print(f"{suite:18s} {s.name:42s} " + " ".join(f"{p:5.1f}" for p in peaks) + f" rad/s{mark}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
