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
