"""The leaderboard's success rule, worst cases, paired comparisons, per-axis robustness and readable tables."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from envs.dynamics import input_matrix, wheel_accel
from envs.scenarios import load_scenario
from evaluation import paired, robustness_scores
from evaluation.aggregate import cvar, summarize
from evaluation.leaderboard import MAIN_COLUMNS, markdown, table
from evaluation.success import FORMATION_CAP, capped_score, succeeded, threshold
from evaluation.suites import ROBUSTNESS_GRID, _perturb, load_suite
from harness.cli import main

SPEC = {"omega_max": 100.0, "params": {"L": 0.0975}}


def _rec(policy: str, score: float, *, failed: bool = False, h: str = "s0", seed: int = 0, member: str | None = None,
         ref: float = 7.0, suite: str = "t", task: str = "wheel_speed", collisions: int = 0,
         dimension: str | None = None, value: float | None = None) -> dict:
    return {"policy": policy, "member": member or policy, "kind": "classical", "suite": suite, "task": task,
            "scenario": h, "scenario_hash": h, "seed": seed, "agent": "leader", "failed": failed,
            "score": float("nan") if failed else score, "window_error": float("nan") if failed else score,
            "reference_rms": ref, "episode_collisions": collisions,
            "scenario_spec": SPEC, "dimension": dimension, "value": value,
            "metrics": {"rmse_mean": score, "peak_error": [0.0, 0.0], "control_energy": 0.0,
                        "torque_variation": [0.0, 0.0]}}


# Success -------------------------------------------------------------------------------------------------

def test_an_episode_succeeds_only_when_it_tracks_within_the_tolerance() -> None:
    limit = threshold(_rec("a", 0.0))
    assert limit == pytest.approx(0.02 * 7.0)
    assert succeeded(_rec("a", 0.99 * limit)) and not succeeded(_rec("a", 1.01 * limit))
    bounded = _rec("a", 5.6)  # stays bounded (no divergence) but does not track: several rad/s of RMSE
    assert not bounded["failed"] and not succeeded(bounded)
    assert not succeeded(_rec("a", 0.0, failed=True))
    assert succeeded(_rec("a", 0.5), tolerance=0.1) and not succeeded(_rec("a", 0.5))  # the suite's setting


def test_a_formation_episode_needs_its_slot_and_no_collision() -> None:
    limit = threshold(_rec("f", 0.0, task="formation"))
    assert limit == pytest.approx(0.25 * 2 * 0.0975)
    assert succeeded(_rec("f", 0.9 * limit, task="formation"))
    assert not succeeded(_rec("f", 0.9 * limit, task="formation", collisions=1))
    assert not succeeded(_rec("f", 1.1 * limit, task="formation"))
    assert capped_score(_rec("f", 0.0, task="formation", failed=True)) == FORMATION_CAP


def test_a_bounded_policy_that_does_not_track_ranks_below_one_that_tracks() -> None:
    records = [_rec("tracks", 0.1, h=f"s{k}") for k in range(8)]  # inside 0.14 rad/s on every episode
    records += [_rec("bounded", 0.01 if k < 4 else 5.0, h=f"s{k}") for k in range(8)]  # lower IQM, half off track
    rows = table(records, "t")
    assert [r["policy"] for r in rows] == ["tracks", "bounded"]
    assert rows[0]["success_rate"] == 1.0 and rows[1]["success_rate"] == 0.5
    assert rows[1]["divergence_rate"] == 0.0  # it never diverged: success, not divergence, separates them


def test_failures_count_at_the_cap_in_every_statistic() -> None:
    scores = [0.1] * 9 + [100.0]
    s = summarize(scores, [False] * 9 + [True])
    assert s["cvar"] == pytest.approx(100.0)  # the worst 10 %: the diverged episode at its cap
    assert s["mean"] == pytest.approx((0.9 + 100) / 10)
    assert cvar(np.arange(1.0, 21.0)) == pytest.approx(19.5)  # worst 2 of 20
    rows = table([_rec("a", 0.1, h=f"s{k}") for k in range(9)] + [_rec("a", 0.0, h="s9", failed=True)], "t")
    assert rows[0]["cvar"] == pytest.approx(100.0) and rows[0]["mean"] > 10


# Paired comparisons ---------------------------------------------------------------------------------------

def test_paired_comparison_separates_what_overlapping_intervals_would_call_a_tie() -> None:
    rng = np.random.default_rng(0)
    base = rng.lognormal(-3, 1.0, 60)  # a wide spread of episode difficulty: the two rows' CIs overlap
    records = [_rec("x", v * 0.97, h=f"s{k}") for k, v in enumerate(base)]
    records += [_rec("y", v, h=f"s{k}") for k, v in enumerate(base)]
    rows = {r["policy"]: r for r in table(records, "t", tolerance=10.0)}
    assert rows["x"]["iqm_ci"][1] > rows["y"]["iqm_ci"][0]  # unpaired: overlapping CIs
    c = paired.compare(records, "t", "x", "y")
    assert c["p_better"] == 1.0 and c["p_better_ci"][0] > 0.5 and c["delta_iqm_ci"][1] < 0
    assert paired.verdict(c) == "x better"
    back = paired.compare(records, "t", "y", "x")
    assert back["p_better"] == 0.0 and back["delta_iqm"] == pytest.approx(-c["delta_iqm"])


def test_paired_comparison_counts_ties_half_and_compares_every_seed_pair() -> None:
    records = [_rec("x", 1.0, h=f"s{k}") for k in range(4)]
    records += [_rec("y", 1.0 if m == "y0" else 2.0, h=f"s{k}", member=m) for k in range(4) for m in ("y0", "y1")]
    c = paired.compare(records, "t", "x", "y")
    assert c["p_better"] == pytest.approx(0.75)  # tie against y0 (½), better than y1 (1)
    with pytest.raises(ValueError, match="share no episode"):
        paired.compare(records + [_rec("z", 1.0, h="other")], "t", "x", "z")


def test_round_off_differences_are_ties_not_wins() -> None:
    records = [_rec("x", 0.01 * (1 + 1e-8), h=f"s{k}") for k in range(20)]
    records += [_rec("y", 0.01, h=f"s{k}") for k in range(20)]
    c = paired.compare(records, "t", "x", "y")
    assert c["p_better"] == 0.5 and paired.verdict(c) == "equivalent"  # a ΔIQM of 1e-10 is inside the 2 % margin


def test_a_consistent_difference_below_the_margin_is_equivalent_not_better() -> None:
    base = np.random.default_rng(1).lognormal(-3, 1.0, 40)
    records = [_rec("x", v * 0.99, h=f"s{k}") for k, v in enumerate(base)]  # 1 % lower on every episode
    records += [_rec("y", v, h=f"s{k}") for k, v in enumerate(base)]
    c = paired.compare(records, "t", "x", "y")
    assert c["p_better_ci"][0] > 0.5  # P alone would declare x better
    assert c["margin"] == pytest.approx(paired.EQUIVALENCE * c["iqm_x"]) and paired.verdict(c) == "equivalent"
    far = [_rec("x", v * 0.9, h=f"s{k}") for k, v in enumerate(base)] + records[len(base):]
    assert paired.verdict(paired.compare(far, "t", "x", "y")) == "x better"  # 10 %: past the margin


def test_no_verdict_from_too_few_episodes() -> None:
    records = [_rec(p, v, h=f"s{k}") for k in range(3) for p, v in (("x", 0.1), ("y", 0.2))]
    c = paired.compare(records, "t", "x", "y")
    assert c["p_better_ci"] == (1.0, 1.0) and paired.verdict(c).startswith("too few episodes (3 < 10)")


def test_the_top_five_skip_the_oracle() -> None:
    rows = [{"policy": p} for p in ("oracle", "a", "b", "formation:oracle", "c", "d", "e", "f")]
    assert paired.top_policies(rows) == ["a", "b", "c", "d", "e"]


# Per-axis robustness --------------------------------------------------------------------------------------

def test_input_gain_axis_is_a_pure_input_gain_mismatch() -> None:
    base = load_scenario("nominal")
    for r in ROBUSTNESS_GRID["input_gain"][0]:
        s = _perturb(base, "input_gain", r)
        np.testing.assert_allclose(input_matrix(s.params), r * input_matrix(base.params), rtol=1e-12)
        omega = np.array([5.0, 3.0])
        zero = np.zeros(2)
        np.testing.assert_allclose(wheel_accel(omega, zero, s.params, zero),
                                   wheel_accel(omega, zero, base.params, zero),
                                   rtol=1e-12)  # b(ω) unchanged


def test_robustness_suite_sweeps_every_axis_the_table_reports() -> None:
    suite = load_suite("robustness")
    axes = {e.dimension for e in suite.entries}
    assert axes == set(ROBUSTNESS_GRID) >= {"input_gain", "reference_speed", "followers", "mass_scale",
                                            "measurement_delay", "sensor_noise", "torque_limit"}
    assert suite.version == 2
    fast = next(e.scenario for e in suite.entries if e.dimension == "reference_speed" and e.value == 2.0)
    assert fast.reference.frequency == pytest.approx(tuple(2 * f for f in load_scenario("nominal").reference.frequency))


def test_axis_scores_and_overall_score() -> None:
    records = []
    first, second = "mass_scale", "torque_limit"
    for axis in (first, second):
        values = ROBUSTNESS_GRID[axis][0]
        for v in values:
            records.append(_rec("a", 0.01, h=f"{axis}{v}", suite="robustness", dimension=axis, value=v))
            bad = v == values[-1]
            records.append(_rec("b", 5.0 if bad else 0.01, h=f"{axis}{v}", suite="robustness", dimension=axis,
                                value=v))
    kinds = {"a": "classical", "b": "RL + nominal model"}
    rows = robustness_scores.table(records, kinds, ROBUSTNESS_GRID)
    assert [r["policy"] for r in rows] == ["a", "b"]
    assert rows[0]["overall"] == 1.0
    b = rows[1]
    assert b["axes"][first] == pytest.approx(1 - 1 / len(ROBUSTNESS_GRID[first][0]))
    assert b["overall"] == pytest.approx(np.mean([b["axes"][first], b["axes"][second]]))
    assert b["outside"] == [second] and not rows[0]["outside"]  # training saw one torque limit; masses inside
    text = robustness_scores.markdown(rows, ROBUSTNESS_GRID)
    assert " †" in text and "training family" in text


def test_training_ranges_come_from_the_training_family() -> None:
    lo, hi = robustness_scores.training_range("mass_scale")
    assert lo == pytest.approx(0.8 * 0.5) and hi == pytest.approx(1.25 * 3.0)
    assert robustness_scores.training_range("measurement_delay") == (0.0, 2.0)
    assert robustness_scores.training_range("followers") == (1.0, 1.0)


# Tables people can read, end to end ----------------------------------------------------------------------

def test_main_table_is_compact_and_full_table_and_csv_keep_everything(tmp_path: Path) -> None:
    spec = load_scenario("paper").truncate(1.0, name="short").as_dict()
    spec["sensor_noise"] = 0.01
    path = tmp_path / "short.json"
    path.write_text(json.dumps(spec))
    out = tmp_path / "out"
    assert main(["--policy", "pid,nominal-fl,dob", "--scenario", str(path), "--seeds", "10", "--out", str(out),
                 "--quiet", "--figures", "none", "--compare", "pid,dob"]) == 0
    data = json.loads((out / "results.json").read_text())
    assert len(data["paired"]["scenarios"]) == 3  # the top three of three: every pair
    row = data["leaderboards"]["scenarios"][0]
    assert {"success_rate", "success_ci", "cvar", "cvar_ci", "divergence_rate"} <= set(row)
    md = (out / "leaderboard.md").read_text()
    main_header = md.split("\n")[2]
    assert main_header.count("|") <= len(MAIN_COLUMNS) + 1 and "success" in main_header and "CVaR" in main_header
    assert "episodes" not in main_header and "peak" not in main_header  # the compact table
    assert "All metrics of **scenarios**" in md and "peak" in md
    header = (out / "leaderboard.csv").read_text().split("\n")[0].split(",")
    expected = {"success_rate", "success_ci_low", "cvar", "cvar_ci_high", "divergence_rate", "control_energy"}
    assert expected <= set(header)
    for name in ("paired_scenarios.md", "paired_scenarios.png", "profile_scenarios.png", "leaderboard_scenarios.png"):
        assert (out / name).is_file(), name


def test_success_tolerance_flag_changes_success_without_a_new_simulation(tmp_path: Path, capsys) -> None:
    spec = load_scenario("paper").truncate(1.0, name="short").as_dict()
    path = tmp_path / "short.json"
    path.write_text(json.dumps(spec))
    out = tmp_path / "out"
    assert main(["--policy", "nominal-fl", "--scenario", str(path), "--out", str(out), "--quiet", "--figures",
                 "none"]) == 0
    assert json.loads((out / "results.json").read_text())["leaderboards"]["scenarios"][0]["success_rate"] == 1.0
    assert main(["--policy", "nominal-fl", "--scenario", str(path), "--out", str(out), "--quiet", "--figures",
                 "none", "--resume", "--success-tolerance", "1e-6"]) == 0
    assert json.loads((out / "results.json").read_text())["leaderboards"]["scenarios"][0]["success_rate"] == 0.0
    with pytest.raises(SystemExit):
        main(["--policy", "pid", "--scenario", "paper", "--success-tolerance", "-1"])
    assert "--success-tolerance" in capsys.readouterr().err


def test_markdown_states_the_rule_and_how_to_read_ties() -> None:
    rows = table([_rec("a", 0.01, h=f"s{k}") for k in range(3)], "t")
    text = markdown(rows, "t")
    assert "Success: the episode did not diverge" in text and "Overlapping CIs do not make a tie" in text


def test_dataclass_suite_tolerance_is_used(tmp_path: Path) -> None:
    from evaluation.suites import Suite, SuiteEntry
    from harness.runner import RunConfig, Runner

    scenario = load_scenario("paper").truncate(1.0, name="short")
    loose = Suite("t", 0, "a loose suite", (SuiteEntry(scenario),), success_tolerance=1e-6)
    runner = Runner(RunConfig(["pid"], [dataclasses.replace(loose)], figures_for=[]))
    runner.run()
    assert runner.leaderboards()["t"][0]["success_rate"] == 0.0
