"""Every episode of every committed suite is one the ground-truth oracle succeeds on (slow).

A suite episode that no policy can do, the oracle included, measures the suite and not the policies: it
moves every row's success rate alike (the formation grid's 14 infeasible episodes held every row at
74 %).  So the oracle runs over each committed suite's episodes with the noise seeds its committed
leaderboard used (``docs/results/<suite>/``, :data:`SEEDS`), through the evaluation itself, and every
episode must succeed under the suite's success rule; the ones beyond the formation law are in
``formation-stress``, reported apart (:mod:`evaluation.suites`).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from controllers.formation import DEFAULTS
from envs.reference_kinds import Circle
from evaluation.formation_feasibility import ideal_follower_wheel_speeds
from evaluation.success import succeeded
from evaluation.suites import FORMATION_HELDOUT_STRESS, load_suite
from harness.cli import main

#: The suites with a committed leaderboard, their oracle, and the noise seeds per noisy scenario of that
#: leaderboard (the ``--seeds`` of its command in scripts/docs_hooks.py).
SEEDS = {"paper": ("oracle", 1), "robustness": ("oracle", 3), "heldout": ("oracle", 2),
         "formation": ("formation:oracle", 1), "formation-heldout": ("formation:oracle", 1)}


@pytest.mark.slow
@pytest.mark.parametrize("suite", list(SEEDS))
def test_the_oracle_succeeds_on_every_episode_of_each_committed_suite(tmp_path: Path, suite: str) -> None:
    oracle, seeds = SEEDS[suite]
    assert main(["--policy", oracle, "--suite", suite, "--seeds", str(seeds), "--out", str(tmp_path), "--quiet",
                 "--figures", "none"]) == 0
    records = [r for r in json.loads((tmp_path / "results.json").read_text())["records"] if r["agent"] == "leader"]
    episodes = {(r["scenario"], r["seed"]) for r in records}
    assert len(episodes) == len(records) >= len(load_suite(suite).entries)
    failed = sorted(f"{r['scenario']} (seed {r['seed']})" for r in records if not succeeded(r))
    assert not failed, f"{oracle} fails {len(failed)} episode(s) of {suite}: {', '.join(failed)}"


def test_the_stress_suite_holds_what_the_others_leave_out() -> None:
    stress = {e.scenario.name for e in load_suite("formation-stress").entries}
    grid = {e.scenario.name for e in load_suite("formation").entries}
    held = {e.scenario.name for e in load_suite("formation-heldout").entries}
    assert len(grid) == 40 and len(held) == 40 and len(stress) == 14 + len(FORMATION_HELDOUT_STRESS)
    assert not (stress & grid) and not (stress & held)
    assert sum(name.startswith("formation/") for name in stress) == 14  # the grid's 54 = 40 + 14
    assert {f"formation-heldout-{s}" for s in FORMATION_HELDOUT_STRESS} <= stress
    assert not [name for name in grid if "lissajous" in name and name.endswith("-4f")]  # the law's limit, in stress


def test_an_ideal_follower_on_a_circle_needs_the_wheel_speeds_of_its_own_circle() -> None:
    grid = {e.scenario.name: e.scenario for e in load_suite("formation").entries}
    s = grid["formation/column-circle-none-1f"]  # 1 m circle at 0.2 rad/s, a follower 0.6 m behind
    assert isinstance(s.reference, Circle) and s.formation is not None
    rate, offset = abs(s.reference.angular_rate), s.formation.offset
    # its reference point runs on the slot's circle, radius √(1 + 0.6²); the robot on the circle of
    # radius ρ with ρ² + d² = 1 + 0.6², turning at the leader's rate: outer wheel (ρ + L) |Ω| / R
    rho = math.sqrt(1.0 + 0.6 ** 2 - offset ** 2)
    (peak,) = ideal_follower_wheel_speeds(s)
    assert peak == pytest.approx((rho + s.params.L) * rate / s.params.R, rel=1e-3)
    stress = {e.scenario.name: e.scenario for e in load_suite("formation-stress").entries}
    beyond = ideal_follower_wheel_speeds(stress["formation/line-lissajous-none-4f"])
    assert beyond.max() > 2 * DEFAULTS["max_wheel_speed"]  # 58 rad/s: the slot outruns the capped wheels
