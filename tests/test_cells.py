"""Evaluation cells: one file per episode, shards that merge to the serial run, stale and broken cell files."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from envs.scenarios import load_scenario
from harness import cells
from harness.cli import main


def _scenarios(tmp: Path, n: int = 4) -> list[str]:
    out = []
    for k in range(n):
        spec = load_scenario("paper").truncate(1.0 + 0.5 * k, name=f"short-{k}").as_dict()
        path = tmp / f"s{k}.json"
        path.write_text(json.dumps(spec))
        out.append(str(path))
    return out


def _run(out: Path, files: list[str], *extra: str) -> None:
    args = ["--policy", "pid,nominal-fl", "--out", str(out), "--quiet", "--figures", "none"]
    for f in files:
        args += ["--scenario", f]
    assert main(args + list(extra)) == 0


def _records(out: Path) -> list[dict[str, object]]:
    data = json.loads((out / "results.json").read_text())
    return [{k: v for k, v in r.items()} for r in data["records"]]


def test_every_episode_is_a_cell_file_named_by_its_key(tmp_path: Path) -> None:
    files = _scenarios(tmp_path)
    _run(tmp_path / "serial", files)
    found = cells.read_cells(tmp_path / "serial")
    assert len(found) == 2 * len(files)  # policies × scenarios (noise-free: one seed)
    for d, cell in found.items():
        assert cells.digest(cell["key"]) == d and {r["agent"] for r in cell["records"]} == {"leader", "follower_1"}
    # results.json is the merge of the cell files alone
    assert _records(tmp_path / "serial") == cells.merged_records(found.values())


@pytest.mark.slow  # end to end, seconds long: the slow tier (.ci/run runs it)
def test_shards_merge_to_the_serial_run(tmp_path: Path) -> None:
    # 20 cells: both shards hold some whatever the digests (with 8, CODE_VERSION 3 put them all in one by chance)
    files = _scenarios(tmp_path, 10)
    _run(tmp_path / "serial", files)
    sharded = tmp_path / "sharded"
    _run(sharded, files, "--shard", "0/2", "--resume")
    first = set(cells.read_cells(sharded))
    assert 0 < len(first) < 2 * len(files)
    assert all(cells.shard_of(d, 2) == 0 for d in first)
    _run(sharded, files, "--shard", "1/2", "--resume")
    _run(sharded, files, "--resume")  # every cell present: merges only
    assert _records(sharded) == _records(tmp_path / "serial")
    assert (sharded / "leaderboard.md").read_text().split("\n", 1)[1] == \
        (tmp_path / "serial" / "leaderboard.md").read_text().split("\n", 1)[1]


def test_resume_keeps_valid_cells_it_does_not_plan_and_refuses_broken_ones(tmp_path: Path) -> None:
    files = _scenarios(tmp_path, 2)
    out = tmp_path / "out"
    _run(out, files)
    before = set(cells.read_cells(out))
    _run(out, files[:1], "--resume")  # the second scenario is not in this plan: its valid cells stay
    after = set(cells.read_cells(out))
    assert after == before and len(after) == 4
    assert {r["scenario"] for r in _records(out)} == {"short-0", "short-1"}
    victim = sorted(after)[0]
    cells.cell_path(out, victim).write_text("{not json")
    with pytest.raises(SystemExit, match="is not valid JSON"):
        _run(out, files[:1], "--resume")
    other = cells.cell_path(out, victim)
    other.write_text(json.dumps({"key": {"policy": "x"}, "records": []}))
    with pytest.raises(SystemExit, match="not a cell file of this project .its key must have exactly the fields"):
        _run(out, files[:1], "--resume")


def test_bad_shard_is_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        main(["--policy", "pid", "--scenario", "paper", "--shard", "2/2"])
    assert "must be i/N with 0 <= i < N" in capsys.readouterr().err
