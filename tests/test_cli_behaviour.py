"""``lf-evaluate`` under a user's hands: Ctrl-C, names checked up front, words, suggestions, estimates, progress.

Each test reproduces one case of the issue "A site that renders and a CLI that behaves" (items 6, 8, 9) or of
"Nothing lost, round three" (items 14, 15); each failed on the code before.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from envs.scenarios import load_scenario
from harness.cli import main

ROOT = Path(__file__).resolve().parents[1]


def _scenarios(tmp: Path, n: int) -> list[str]:
    files = []
    for k in range(n):
        path = tmp / f"s{k}.json"
        path.write_text(json.dumps(load_scenario("paper").truncate(1.0 + 0.25 * k, name=f"s{k}").as_dict()))
        files.append(str(path))
    return files


def _one_line(capsys: pytest.CaptureFixture[str], args: list[str], match: str) -> str:
    with pytest.raises(SystemExit) as err:
        main(args)
    message = str(err.value.code)
    assert "Traceback" not in message and "\n" not in message and match in message, message
    return message


# Ctrl-C (issue 33, item 6) --------------------------------------------------------------------------------

def test_ctrl_c_is_one_line_exit_130_and_the_table_says_it_is_partial(tmp_path: Path) -> None:
    from kill_hook import __file__ as hook

    out = tmp_path / "out"
    cmd = ["evaluate.py", "--policy", "pid,nominal-fl", "--out", str(out), "--chunk", "1", "--figures", "none"]
    for f in _scenarios(tmp_path, 3):
        cmd += ["--scenario", f]
    # SIGINT when the 2nd cell is stored (batches of one episode): the same moment on any machine
    proc = subprocess.run([sys.executable, hook, "--sigint", "harness.runner:Runner.store", "2", *cmd], cwd=ROOT,
                          capture_output=True, text=True, timeout=300, env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert proc.returncode == 130, proc.stderr
    assert "Traceback" not in proc.stderr and "KeyboardInterrupt" not in proc.stderr, proc.stderr
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert lines[-1].startswith(f"lf-evaluate: interrupted: 2 of 6 cells kept in {out}/; resume with: lf-evaluate "
                                f"--policy pid,nominal-fl --out {out}"), lines
    assert lines[-1].endswith("--resume")
    assert not any(" episodes in " in line for line in lines), lines  # no progress line reads as finished
    table = (out / "leaderboard.md").read_text()
    assert table.startswith("**PARTIAL: 2 of 6 cells of this run are done")
    assert (out / "leaderboard.csv").read_text().startswith("# PARTIAL: 2 of 6")
    assert json.loads((out / "results.json").read_text())["complete"] is False
    assert main([*cmd[1:], "--resume", "--quiet"]) == 0  # the command it prints completes the run
    assert not (out / "leaderboard.md").read_text().startswith("**PARTIAL")
    assert len(json.loads((out / "results.json").read_text())["records"]) == 2 * 3 * 2


# Names checked up front (issue 34, item 14; issue 33, item 9) ---------------------------------------------

def _no_simulation(monkeypatch: pytest.MonkeyPatch) -> None:
    from harness import runner

    def refuse(*args: object, **kwargs: object) -> None:
        raise AssertionError("simulated before the names were checked")

    monkeypatch.setattr(runner.Runner, "run", refuse)


@pytest.mark.parametrize("pair, match", [
    ("pid,nope", "--compare pid,nope: unknown policy 'nope'"),
    ("pid,dob", "--compare pid,dob: dob is not among the evaluated policies (pid, nominal-fl)"),
    ("neurorobust-paper,neurorobust", "compares neurorobust with itself"),
])
def test_compare_names_are_checked_before_anything_runs(capsys, monkeypatch, pair: str, match: str) -> None:
    _no_simulation(monkeypatch)
    policy = "neurorobust,pid" if "neurorobust" in pair else "pid,nominal-fl"
    _one_line(capsys, ["--policy", policy, "--scenario", "paper", "--compare", pair], match)


def test_an_unknown_policy_suggests_the_closest_names(capsys, monkeypatch) -> None:
    _no_simulation(monkeypatch)
    message = _one_line(capsys, ["--policy", "nominal-lf", "--scenario", "paper"], "unknown policy 'nominal-lf'")
    assert "did you mean nominal-fl" in message and message.index("did you mean") < message.index("available")


def test_a_suite_given_as_a_scenario_hints_at_suite(capsys, monkeypatch) -> None:
    _no_simulation(monkeypatch)
    _one_line(capsys, ["--policy", "pid", "--scenario", "robustness"], "'robustness' is a suite: --suite robustness")


# Words (issue 33, item 9) ----------------------------------------------------------------------------------

def test_an_adhoc_run_is_titled_by_its_scenarios_and_divergence_is_one_word(tmp_path: Path, capsys) -> None:
    files = _scenarios(tmp_path, 1)
    assert main(["--policy", "pid", "--scenario", files[0], "--quiet"]) == 0
    printed = capsys.readouterr().out
    assert "s0: primary score" in printed and "s0: per agent" in printed
    assert "scenarios:" not in printed and "failed" not in printed and "diverged" in printed


def test_a_training_budget_under_a_minute_reads_in_seconds() -> None:
    from policies.catalog import budget, group_budget, wall_text

    assert [wall_text(s) for s in (20, 59, 61, 3000, 7200)] == ["20 s", "59 s", "1 min", "50 min", "2.0 h"]
    meta = {"timesteps": 1000, "wall_time_s": 12.0, "provenance": {"cpus": 2}}
    assert budget(meta) == "1,000 steps, 12 s on 2 cores"
    assert group_budget([meta, {**meta, "wall_time_s": None}]) == "2 seeds × 1,000 steps, 12 s each on 2 cores"


# Feedback on long work (issue 33, item 8) ------------------------------------------------------------------

class _Clock:
    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


def _progress_lines(batches: list[tuple[str, int, float]], T: int = 100) -> list[str]:
    """Lines of a non-interactive progress fed ``batches`` = [(label, k_stop, finish_s)]: 10 ms a step."""
    import io

    from harness.progress import EvaluationProgress

    clock, out = _Clock(), io.StringIO()
    with EvaluationProgress(["pid"], out, interactive=False, every_s=0.0, clock=clock) as progress:
        for label, stop, finish in batches:
            for k in range(1, stop + 1):
                clock.now += 0.01
                progress(label, k, T)
            clock.now += finish  # scoring, storing and writing the batch
    return out.getvalue().splitlines()


def test_the_time_left_counts_each_batchs_scoring_and_writing() -> None:
    lines = _progress_lines([("pid on robustness (2/6 episodes)", 100, 5.0), ("pid on robustness (4/6 episodes)",
                                                                               100, 5.0),
                             ("pid on robustness (6/6 episodes)", 100, 0.0)])
    last = [line for line in lines if "scoring" in line][-1]
    assert "6/6 episodes (100 %)" in last and last.endswith("scoring and writing the batch, 0:00:05 left"), lines
    # (the old ETA read "0:00:00 left" for as long as the writing took)
    halfway = next(line for line in lines if ": 5/6 episodes" in line)  # half the third batch's steps done
    assert halfway.endswith(("0:00:05 left", "0:00:06 left")), halfway  # 0.5 s of steps and 5 s of writing


def test_resumed_progress_counts_the_kept_episodes_and_reads_right() -> None:
    lines = _progress_lines([("pid on robustness (5/5 episodes, 4 kept)", 50, 0.0)])
    assert any(": 4/5 episodes (80 %), " in line for line in lines), lines  # was "4/5 episodes (86 %)"
    assert all("(9" not in line for line in lines)


def test_an_estimate_is_printed_before_a_long_run_starts(capsys, monkeypatch) -> None:
    from harness import runner

    monkeypatch.setattr(runner.Runner, "run", lambda self: [])
    monkeypatch.setattr(runner.Runner, "leaderboards", lambda self, records=None: {})
    assert main(["--policy", "pid,neurorobust", "--suite", "heldout", "--seeds", "2"]) == 0
    err = capsys.readouterr().err
    assert "lf-evaluate: 400 episodes to run in 2 batches: about " in err and "estimated from calibrated costs" in err
    from harness.estimate import Estimate, clock

    assert [clock(s) for s in (0.2, 40, 600, 5700)] == ["1 s", "40 s", "10 min", "1 h 35 min"]
    assert "4 kept from before" in Estimate(10, 4, 1, 30.0).line(2)


def test_a_shards_tables_say_they_are_partial_until_the_merge(tmp_path: Path) -> None:
    files = _scenarios(tmp_path, 3)
    out = tmp_path / "out"
    args = ["--policy", "pid", "--out", str(out), "--quiet", "--figures", "none", "--resume",
            *[a for f in files for a in ("--scenario", f)]]
    assert main([*args, "--shard", "0/2"]) == 0
    assert (out / "leaderboard.md").read_text().startswith("**PARTIAL: the cells of shard 0/2 only")
    assert main(args) == 0  # the merge
    assert not (out / "leaderboard.md").read_text().startswith("**PARTIAL")


def test_the_supersuit_example_reports_progress_without_sb3s_render_mode_warning(tmp_path: Path, capsys,
                                                                                 monkeypatch) -> None:
    import importlib
    import warnings

    pytest.importorskip("supersuit")
    monkeypatch.syspath_prepend(str(ROOT / "examples"))
    example = importlib.import_module("supersuit_ppo")
    monkeypatch.setattr(example, "EVERY_S", 0.0)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        example.train(example.parse(["--minutes", "0.01", "--n-envs", "2", "--n-steps", "16", "--out",
                                     str(tmp_path)]))
    assert not [w for w in caught if "render_mode" in str(w.message)]
    err = capsys.readouterr().err
    assert "supersuit_ppo: " in err and " robot-steps, 0:0" in err and " of 0:01 (" in err, err
