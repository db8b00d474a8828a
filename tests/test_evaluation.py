"""Metrics against hand-computed cases, aggregation, atomic files, resume and failures (evaluate.py)."""

import json
import math
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from kill_hook import KILLED

import controllers
import evaluate
import policies
from common.io import atomic_write_text
from envs.scenarios import paper_scenario
from evaluation import metrics as m
from evaluation.aggregate import bootstrap_ci, iqm, rank, summarize
from evaluation.suites import ROBUSTNESS_GRID, Suite, SuiteEntry, load_suite
from harness.runner import RunConfig, Runner
from policies import registry

ROOT = Path(__file__).resolve().parents[1]


def test_metrics_hand_computed():
    t = np.array([0.0, 0.5, 1.0, 1.5])
    e = np.array([0.0, 1.0, -1.0, 2.0])
    mask = np.ones(4, bool)
    assert m.rmse(e, mask) == pytest.approx(math.sqrt(1.5))
    assert m.iae(e, mask, 0.5) == pytest.approx(2.0)
    assert m.ise(e, mask, 0.5) == pytest.approx(3.0)
    assert m.itae(e, t, mask, 0.5) == pytest.approx((0.5 * 1 + 1.0 * 1 + 1.5 * 2) * 0.5)
    assert m.peak_error(e, mask) == 2.0
    tau = np.array([[1.0, 2.0], [3.0, 4.0], [3.0, 1.0]])
    assert m.control_energy(tau, np.ones(3, bool), 0.5) == pytest.approx((1 + 4 + 9 + 16 + 9 + 1) * 0.5)
    np.testing.assert_allclose(m.torque_variation(tau, np.ones(3, bool)), [2.0, 5.0])
    np.testing.assert_allclose(m.string_stability(np.array([2.0, 1.0, 0.5])), [0.5, 0.5])
    window = m.window_mask(t, 0.5, 1.5)
    assert window.tolist() == [False, True, True, False]
    assert m.rmse(e, window) == pytest.approx(1.0)


def test_recovery_time_cases():
    t = np.arange(5) * 0.1
    assert m.recovery_time(np.array([1.0, 0.5, 0.01, 0.02, 0.0]), t, 0.0, 1.0) == pytest.approx(0.2)
    assert m.recovery_time(np.array([0.01, 0.0, 0.01, 0.02, 0.0]), t, 0.0, 1.0) == 0.0
    assert m.recovery_time(np.array([0.01, 0.0, 0.01, 0.02, 0.3]), t, 0.0, 1.0) == math.inf
    assert m.recovery_time(np.array([1.0, 1.0, 0.01, 0.02, 0.0]), t, 0.1, 1.0) == pytest.approx(0.1)


def test_bootstrap_and_iqm_known_answers():
    assert iqm(np.arange(1, 101)) == pytest.approx(50.5)
    x = np.random.default_rng(0).normal(5.0, 1.0, 400)
    lo, hi = bootstrap_ci(x, "mean")
    assert lo < 5.0 < hi
    assert hi - lo == pytest.approx(2 * 1.96 / 20, rel=0.15)  # ±1.96 σ/√n
    assert bootstrap_ci([3.0], "iqm") == (3.0, 3.0)
    s = summarize([1.0, 2.0, 100.0], [False, False, True])  # the diverged episode at its cap
    assert s["divergence_rate"] == pytest.approx(1 / 3) and s["mean"] == pytest.approx(103 / 3)
    assert s["success_rate"] == pytest.approx(2 / 3) and s["cvar"] == 100.0
    summaries = {"a": {"success_rate": 1.0, "iqm": 2.0}, "b": {"success_rate": 1.0, "iqm": 1.0},
                 "c": {"success_rate": 0.5, "iqm": 0.1}, "d": {"success_rate": 0.9, "iqm": 1.0}}
    assert rank(summaries) == ["c", "b", "d", "a"]  # the score IQM ranks; success breaks exact ties only


def test_atomic_write_keeps_the_old_file_when_writing_fails(tmp_path, monkeypatch):
    path = tmp_path / "results.json"
    atomic_write_text(path, "old")

    def broken_fsync(fd):
        raise OSError("disk full")  # the write dies after the temp file holds half the data

    monkeypatch.setattr("common.io.os.fsync", broken_fsync)
    with pytest.raises(OSError, match="disk full"):
        atomic_write_text(path, "new" * 1000)
    assert path.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["results.json"]  # no temp file left behind


def _short_scenarios(tmp_path, n=4):
    files = []
    for i in range(n):
        spec = paper_scenario().truncate(2.0 + i, name=f"short-{i}", sensor_noise=0.01 * i).as_dict()
        path = tmp_path / f"short_{i}.yaml"
        path.write_text(yaml.safe_dump(spec))
        files.append(path)
    return files


@pytest.mark.slow  # a killed suite run and its resume, end to end (7.7 s); the default suite keeps its 4 minutes
def test_kill_halfway_leaves_valid_files_and_resume_completes(tmp_path):
    files = _short_scenarios(tmp_path)
    out = tmp_path / "run"
    cmd = [sys.executable, str(ROOT / "evaluate.py"), "--policy", "nominal-fl,pid,dob", "--out", str(out), "--chunk",
           "1", "--quiet", "--figures", "none", "--seeds", "2"]
    for f in files:
        cmd += ["--scenario", str(f)]
    # killed when its 3rd episode's cell file is written, before results.json is rewritten (batches of 1
    # episode): at that point on any machine
    proc = subprocess.run([sys.executable, str(ROOT / "tests" / "kill_hook.py"), "harness.runner:Runner.store",
                           "3", *cmd[1:]], cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                          timeout=300)
    assert proc.returncode == KILLED, proc.stderr
    partial = json.loads((out / "results.json").read_text())  # complete JSON, whatever the moment of the kill
    assert partial["complete"] is False
    done = {(r["policy"], r["scenario"], r["seed"]) for r in partial["records"]}
    assert 0 < len(done) < 3 * 7  # 3 policies × (1 noise-free + 3 noisy × 2 seeds) episodes
    assert len(done) == 2 and len(list((out / "cells").glob("*.json"))) == 3  # the 3rd cell is on disk only
    assert not [p for p in out.iterdir() if p.name.endswith(".tmp")]
    assert evaluate.main(cmd[2:] + ["--resume"]) == 0  # in this process: only the kill needs one
    full = json.loads((out / "results.json").read_text())
    keys = [(r["policy"], r["scenario"], r["seed"], r["agent"]) for r in full["records"]]
    assert len(keys) == len(set(keys)) == 3 * 7 * 2  # every episode once, both agents
    assert full["complete"] is True
    # Resumed results equal an uninterrupted run's.
    fresh = tmp_path / "fresh"
    assert evaluate.main([c if c != str(out) else str(fresh) for c in cmd[2:]]) == 0
    ref = {(r["policy"], r["scenario"], r["seed"], r["agent"]): r["score"]
           for r in json.loads((fresh / "results.json").read_text())["records"]}
    got = {(r["policy"], r["scenario"], r["seed"], r["agent"]): r["score"] for r in full["records"]}
    assert got == ref


class _Wild:
    name = "wild"
    uses_ground_truth = False
    estimate = None

    def __init__(self, context=None):
        pass

    def reset(self, seed=None):
        pass

    def act(self, obs, truth=None):
        out = np.ones(obs.shape[:2] + (2,))
        out[..., 1] = -1.0
        return out


def test_a_diverging_policy_is_reported_failed_and_the_run_goes_on(tmp_path):
    registry.register("test-wild", _Wild, kind="test")
    try:
        suite = Suite("t", 0, "test", (SuiteEntry(paper_scenario().truncate(5.0, omega_max=30.0)),))
        runner = Runner(RunConfig(["test-wild", "nominal-fl"], [suite], out=tmp_path))
        records = runner.run()
        wild = [r for r in records if r["policy"] == "test-wild"]
        assert wild and all(r["failed"] and "diverged" in r["reason"] and math.isnan(r["score"]) for r in wild)
        assert [r for r in records if r["policy"] == "nominal-fl" and not r["failed"]]
        rows = runner.leaderboards()["t"]
        assert [r["policy"] for r in rows] == ["nominal-fl", "test-wild"]
        assert rows[1]["divergence_rate"] == 1.0 and rows[1]["success_rate"] == 0.0
        assert "100 %" in (tmp_path / "leaderboard.md").read_text()
    finally:
        registry._FACTORIES.pop("test-wild", None)
        registry._INFO.pop("test-wild", None)


HAND = """
name: by-hand
duration: 3.0
control_dt: 0.01
physics_dt: 0.001
torque_limit: 0.05
followers: 2
reference: {kind: circle, radius: 0.8, angular_rate: 0.3}
params: {M: 2.5}
events:
  - {start: 1.0, end: 2.0, agents: [follower_2], disturbance: {right: 0.0, left: -4.0}}
sensor_noise: 0.01
measurement_delay: 1
seed: 3
"""


def test_scenario_file_by_hand_is_accepted_and_unknown_key_refused(tmp_path, capsys):
    good = tmp_path / "hand.yaml"
    good.write_text(HAND)
    assert evaluate.main(["--policy", "dob", "--scenario", str(good), "--out", str(tmp_path / "o"), "--quiet",
                          "--figures", "none"]) == 0
    text = capsys.readouterr().out
    assert "by-hand" in text and "follower_2" in text
    bad = tmp_path / "bad.yaml"
    bad.write_text(HAND + "wind: 3.0\n")
    with pytest.raises(SystemExit, match="wind"):
        evaluate.main(["--policy", "dob", "--scenario", str(bad), "--quiet"])


@pytest.mark.slow  # every policy on the paper suite through the CLI, end to end (7.3 s): default suite ≤ 4 min
def test_evaluate_paper_suite_end_to_end(tmp_path, capsys):
    out = tmp_path / "paper"
    evaluate.main(["--policy", "neurorobust,nominal-fl,oracle", "--suite", "paper", "--out", str(out), "--quiet"])
    text = capsys.readouterr().out
    assert "primary score" in text and "neurorobust" in text
    data = json.loads((out / "results.json").read_text())
    assert data["provenance"]["git_commit"] and data["provenance"]["packages"]["numpy"]
    assert {r["agent"] for r in data["records"]} == {"leader", "follower_1"}
    rec = data["records"][0]
    assert rec["scenario_spec"]["name"] == "paper" and "events" in rec and rec["metrics"]["rmse"]
    assert (out / "leaderboard.md").read_text().count("|") > 20
    assert (out / "leaderboard.csv").read_text().startswith("suite,")
    for fig in ("fig3_wheel_speeds", "fig4_estimate", "fig5_torques", "fig6_identifier", "fig7_paths"):
        assert (out / "figures" / "paper" / "neurorobust" / f"{fig}.png").stat().st_size > 10_000
    assert (out / "leaderboard_paper.png").exists()
    names = [r["policy"] for r in data["leaderboards"]["paper"]]
    assert names[0] == "oracle" and names.index("neurorobust") < names.index("nominal-fl")


def test_suites_are_well_formed():
    rob = load_suite("robustness")
    assert {e.dimension for e in rob.entries} == set(ROBUSTNESS_GRID)
    assert all(e.value is not None for e in rob.entries)
    held = load_suite("heldout")
    from envs.randomize import HELDOUT_SEEDS

    assert all(e.scenario.seed in HELDOUT_SEEDS for e in held.entries)
    assert all(len(e.scenario.events) >= 2 for e in held.entries)  # several perturbations at once
    assert {e.scenario.reference.kind for e in held.entries} == {"lissajous", "circle"}
    assert load_suite("paper", followers=3).entries[0].scenario.followers == 3
    with pytest.raises(ValueError, match="nope"):
        load_suite("nope")


def test_unknown_policy_is_refused_by_name():
    with pytest.raises(SystemExit, match="no-such"):
        evaluate.main(["--policy", "no-such", "--scenario", "paper"])
    with pytest.raises(ValueError, match="no-such"):
        Runner(RunConfig(["no-such"], []))
    assert "neurorobust" in controllers.available()


@pytest.mark.slow
@pytest.mark.parametrize("suite", ["robustness", "heldout"])
def test_big_suites_end_to_end(tmp_path, suite):
    start = time.time()
    evaluate.main(["--policy", "all", "--suite", suite, "--out", str(tmp_path), "--quiet", "--figures", "none"])
    assert (tmp_path / "leaderboard.md").exists()
    if suite == "robustness":
        # every policy (25 names: 21 model-based, the paper-tuned ablations and lqi/hinf/mpc/l1-adaptive
        # included, and 11 learned models) on the 62 episodes of robustness v2, numba's compile included: 518 s
        # measured on this 2-core machine (2026-12-22, idle; 465 s on 2026-12-16 with 17 names); the bound keeps
        # that run's margin of about 30 %
        assert time.time() - start < 700
        assert all((tmp_path / f"robustness_{dim}.png").is_file() for dim in ROBUSTNESS_GRID)
        assert (tmp_path / "robustness_success.png").is_file() and (tmp_path / "robustness_scores.md").is_file()




def test_batches_fit_the_memory_budget_and_an_episode_that_cannot_is_refused(monkeypatch):
    from evaluation.suites import Suite, SuiteEntry
    from harness import runner

    short = paper_scenario().truncate(1.0)
    suite = Suite("t", 0, "test", tuple(SuiteEntry(short.replace(name=f"s{i}")) for i in range(10)))
    cells = runner._cells(suite, 1)
    from evaluation import memory

    one = runner.trajectory_bytes(short)
    assert memory.log_bytes(short) == 101 * 2 * 19 * 4  # (steps + 1) × robots × logged floats × float32
    assert one == memory.episode_bytes(short) > memory.log_bytes(short)  # + the core's arrays and scoring's scratch
    monkeypatch.setattr(runner, "MEMORY_BUDGET", 3 * one)
    assert [len(b) for b in runner._batches(cells, chunk=256)] == [3, 3, 3, 1]
    assert [len(b) for b in runner._batches(cells, chunk=2)] == [2, 2, 2, 2, 2]
    monkeypatch.setattr(runner, "MEMORY_BUDGET", one - 1)
    with pytest.raises(ValueError, match=r"one episode logs 0\.0 GiB \(100 steps\)"):
        runner._batches(cells, chunk=256)
    big = paper_scenario().truncate(1e5, followers=9)  # 10 million steps of 10 robots: 7.1 GiB of logs alone
    monkeypatch.setattr(runner, "MEMORY_BUDGET", 2 * 1024**3)
    with pytest.raises(ValueError, match=r"one episode takes 22\.0 GiB \(10,000,000 steps × 10 robots"):
        runner._batches(runner._cells(Suite("big", 0, "big", (SuiteEntry(big),)), 1), chunk=256)


def test_the_crossed_bootstrap_carries_the_seed_spread():
    from evaluation.aggregate import crossed_bootstrap

    rng = np.random.default_rng(0)
    tight = np.stack([rng.normal(1.0, 0.01, 50) for _ in range(3)], axis=1)  # (episodes, seeds)
    spread = np.stack([rng.normal(mu, 0.01, 50) for mu in (0.8, 1.0, 1.2)], axis=1)
    lo_t, hi_t = crossed_bootstrap(tight)["iqm"]
    lo_s, hi_s = crossed_bootstrap(spread)["iqm"]
    assert lo_t < 1.0 < hi_t and hi_t - lo_t < 0.02
    assert hi_s - lo_s > 0.2  # three seeds far apart: the interval spans them, not just the episode noise
    pooled = bootstrap_ci(spread.T.ravel())
    assert pooled[1] - pooled[0] < (hi_s - lo_s) / 3  # the one-level bootstrap would claim far more precision
    s = summarize(spread.T.ravel(), np.zeros(150, bool), ["a"] * 50 + ["b"] * 50 + ["c"] * 50)
    assert s["iqm_ci"] == (lo_s, hi_s) and len(s["group_iqm"]) == 3


def test_a_policy_trained_with_several_seeds_runs_every_seed_on_every_episode(tmp_path):
    """A group policy: each member (training seed) is run on each cell; the table shows the per-seed IQMs."""
    registry.register("test-seed0", lambda c, **o: controllers.make("nominal-fl", c), member_of="test-group")
    registry.register("test-seed1", lambda c, **o: controllers.make("pid", c), member_of="test-group")
    registry.register("test-group", lambda c, **o: controllers.make("nominal-fl", c),
                      members=["test-seed0", "test-seed1"])
    try:
        assert "test-seed0" not in policies.available(aliases=False)  # `--policy all` lists the group only
        suite = Suite("t", 0, "test", (SuiteEntry(paper_scenario().truncate(2.0)),
                                       SuiteEntry(paper_scenario().truncate(3.0))))
        runner = Runner(RunConfig(["test-group", "nominal-fl", "pid"], [suite], out=tmp_path))
        records = runner.run()
        group = [r for r in records if r["policy"] == "test-group"]
        assert sorted({r["member"] for r in group}) == ["test-seed0", "test-seed1"] and len(group) == 2 * 2 * 2
        rows = {r["policy"]: r for r in runner.leaderboards()["t"]}
        assert rows["test-group"]["episodes"] == 4
        a, b = rows["nominal-fl"]["iqm"], rows["pid"]["iqm"]
        assert rows["test-group"]["seed_iqm"] == f"{a:.3g} / {b:.3g}"
        assert "IQM per training seed" in (tmp_path / "leaderboard.md").read_text()
    finally:
        for name in ("test-seed0", "test-seed1", "test-group"):
            registry.unregister(name)
