"""Nothing lost at the output folder: resume keeps valid work, tables rank like with like, two writers, --overwrite.

Each test reproduces one way results were deleted, mixed or a user's files removed (issue: "nothing lost,
round two", items 1-4 and the output-folder cases of its one-line list).
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest
from filelock import FileLock

from envs.scenarios import load_scenario
from evaluation.suites import Suite, SuiteEntry
from harness import cells, outfolder
from harness.cli import main
from harness.runner import RunConfig, Runner


def _scenario(tmp: Path, name: str, duration: float = 1.0, noise: float | None = None) -> str:
    scenario = load_scenario("paper").truncate(duration, name=name)
    spec = scenario.as_dict()
    if noise is not None:
        spec["sensor_noise"] = noise
    path = tmp / f"{name}.json"
    path.write_text(json.dumps(spec))
    return str(path)


def _evaluate(out: Path, policy: str, *scenarios: str, extra: tuple[str, ...] = ()) -> int:
    args = ["--policy", policy, "--out", str(out), "--quiet", "--figures", "none"]
    for s in scenarios:
        args += ["--scenario", s]
    return main(args + list(extra))


def _results(out: Path) -> dict:
    return json.loads((out / "results.json").read_text())


def _one_line(capsys: pytest.CaptureFixture[str], args: list[str], match: str) -> None:
    with pytest.raises(SystemExit) as err:
        main(args)
    message = str(err.value.code)
    assert "Traceback" not in message and "\n" not in message and match in message, message


# 1. Resume deletes finished work -------------------------------------------------------------------------

def test_resume_with_fewer_seeds_keeps_the_finished_seeds(tmp_path: Path) -> None:
    noisy = _scenario(tmp_path, "noisy", noise=0.01)
    out = tmp_path / "out"
    assert _evaluate(out, "pid", noisy, extra=("--seeds", "3")) == 0
    before = set(cells.read_cells(out))
    assert len(before) == 3
    assert _evaluate(out, "pid", noisy, extra=("--seeds", "1", "--resume")) == 0
    assert set(cells.read_cells(out)) == before
    assert sorted({r["seed"] for r in _results(out)["records"]}) == [0, 1, 2]


def test_resume_with_another_scenario_keeps_the_earlier_scenarios_cells(tmp_path: Path) -> None:
    first, second = _scenario(tmp_path, "first"), _scenario(tmp_path, "second", duration=1.5)
    out = tmp_path / "out"
    assert _evaluate(out, "pid", first) == 0
    before = set(cells.read_cells(out))
    assert _evaluate(out, "pid", second, extra=("--resume",)) == 0
    after = set(cells.read_cells(out))
    assert before < after and len(after) == 2
    assert {r["scenario"] for r in _results(out)["records"]} == {"first", "second"}


def test_invalid_cells_are_set_aside_with_their_reason_not_deleted(tmp_path: Path, capsys) -> None:
    first = _scenario(tmp_path, "first")
    out = tmp_path / "out"
    assert _evaluate(out, "pid", first) == 0
    (d,) = cells.read_cells(out)
    old = cells.read_cell(cells.cell_path(out, d))
    old["key"]["policy_fingerprint"] = "an-older-version-of-pid"
    stale = cells.digest(old["key"])
    cells.cell_path(out, stale).write_text(json.dumps(old))
    capsys.readouterr()
    assert _evaluate(out, "pid", first, extra=("--resume",)) == 0
    printed = capsys.readouterr().out
    assert "set aside 1 invalid cell(s) in cells/stale/: first seed 0 (made by another version of the policy " \
           "(an-older-ver" in printed
    assert (out / "cells" / "stale" / f"{stale}.json").is_file()  # kept, out of the merge
    assert set(cells.read_cells(out)) == {d}


def test_cells_of_another_code_version_are_set_aside_on_resume(tmp_path: Path, capsys) -> None:
    first = _scenario(tmp_path, "first")
    out = tmp_path / "out"
    assert _evaluate(out, "pid,nominal-fl", first) == 0
    for d, cell in cells.read_cells(out).items():
        if cell["key"]["policy"] == "nominal-fl":
            cell["key"]["code_version"] = "0"
            cells.cell_path(out, d).unlink()
            cells.write_cell(out, cell["key"], cell["records"])
    capsys.readouterr()
    assert _evaluate(out, "pid", first, extra=("--resume",)) == 0
    assert "set aside 1 cell(s) recorded by code version 0 (this is" in capsys.readouterr().out
    assert {r["policy"] for r in _results(out)["records"]} == {"pid"}


# 2. Unlike rows ranked together --------------------------------------------------------------------------

def test_a_table_ranks_only_policies_that_ran_the_same_episodes(tmp_path: Path) -> None:
    short, short2 = _scenario(tmp_path, "short"), _scenario(tmp_path, "short2", duration=1.5)
    out = tmp_path / "out"
    assert _evaluate(out, "pid,nominal-fl", short) == 0
    assert _evaluate(out, "pid", short2, extra=("--resume",)) == 0
    boards = _results(out)["leaderboards"]
    assert [[r["policy"] for r in rows] for rows in boards.values()] == [["pid"], ["nominal-fl"]]
    assert list(boards) == ["scenarios", "scenarios (episode set 2)"]
    assert boards["scenarios (episode set 2)"][0]["kind"] == "classical"  # read from its records
    text = (out / "leaderboard.md").read_text()
    assert "**scenarios (episode set 2)**" in text and "ranked only against each other" in text


def test_a_policy_whose_models_ran_other_episodes_is_not_ranked_with_the_rest() -> None:
    from evaluation.leaderboard import episode_sets

    def rec(policy: str, member: str, h: str) -> dict:
        return {"policy": policy, "member": member, "suite": "s", "scenario_hash": h, "seed": 0}

    records = [rec("a", "a", "x"), rec("a", "a", "y"), rec("b", "b", "x"), rec("b", "b", "y"),
               rec("c", "c0", "x"), rec("c", "c0", "y"), rec("c", "c1", "x")]
    assert episode_sets(records, "s", ["c"]) == [["a", "b"], ["c"]]


# 3. Two writers, one folder ------------------------------------------------------------------------------

def _runner(out: Path, policy: str, scenario: str, resume: bool = True) -> Runner:
    suite = Suite("scenarios", 0, "two writers", (SuiteEntry(load_scenario(scenario)),))
    return Runner(RunConfig([policy], [suite], out=out, resume=resume, figures_for=[]))


def test_two_writers_of_one_folder_lose_neither_records(tmp_path: Path) -> None:
    first = _scenario(tmp_path, "first")
    out = tmp_path / "out"
    out.mkdir()
    a, b = _runner(out, "pid", first), _runner(out, "nominal-fl", first)  # both opened the folder before either ran
    a.run()
    b.run()
    assert {r["policy"] for r in _results(out)["records"]} == {"pid", "nominal-fl"}
    a.write(final=True)  # a writes again after b: b's cells are read from disk, not forgotten
    assert {r["policy"] for r in _results(out)["records"]} == {"pid", "nominal-fl"}
    assert {r["policy"] for rows in _results(out)["leaderboards"].values() for r in rows} == {"pid", "nominal-fl"}


def test_a_writer_waits_for_the_lock_and_gives_up_with_one_line(tmp_path: Path, monkeypatch) -> None:
    first = _scenario(tmp_path, "first")
    out = tmp_path / "out"
    out.mkdir()
    monkeypatch.setattr(outfolder, "LOCK_TIMEOUT_S", 0.2)
    with FileLock(os.fspath(out / outfolder.LOCK)):
        with pytest.raises(ValueError, match="being written by another evaluation"):
            _runner(out, "pid", first).run()
    assert len(cells.read_cells(out)) == 1  # the finished cell is on disk: --resume only merges


@pytest.mark.slow  # two fresh processes (about 10 s); the in-process test above checks the same merge
def test_two_processes_at_once_leave_every_record(tmp_path: Path) -> None:
    import subprocess
    import sys

    files = [_scenario(tmp_path, f"s{k}", duration=1.0 + 0.5 * k) for k in range(3)]
    out = tmp_path / "out"
    out.mkdir()
    root = Path(__file__).resolve().parents[1]
    procs = [subprocess.Popen([sys.executable, str(root / "evaluate.py"), "--policy", policy, "--out", str(out),
                               "--resume", "--quiet", "--figures", "none", "--chunk", "1",
                               *[a for f in files for a in ("--scenario", f)]],
                              stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
             for policy in ("pid", "nominal-fl")]
    for p in procs:
        assert p.wait(timeout=300) == 0, p.stderr.read() if p.stderr else ""
    records = _results(out)["records"]
    assert len(cells.read_cells(out)) == 6
    assert {(r["policy"], r["scenario"]) for r in records} == {(p, f"s{k}") for p in ("pid", "nominal-fl")
                                                                for k in range(3)}


# 4. --overwrite deletes a user's files -------------------------------------------------------------------

def test_overwrite_removes_what_evaluations_wrote_and_nothing_else(tmp_path: Path) -> None:
    first = _scenario(tmp_path, "first")
    out = tmp_path / "out"
    assert main(["--policy", "pid", "--scenario", first, "--out", str(out), "--quiet", "--figures", "all"]) == 0
    ours = sorted(p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file())
    assert any(p.startswith("figures/scenarios/pid/") for p in ours) and "leaderboard_scenarios.png" in ours
    mine = {"figures/my_plot.png": b"mine", "cells/notes.json": b"{}", "leaderboard_final_draft.png": b"draft",
            "figures/scenarios/pid/annotated.png": b"mine too"}
    for rel, data in mine.items():
        (out / rel).write_bytes(data)
    assert _evaluate(out, "nominal-fl", first, extra=("--overwrite",)) == 0
    for rel, data in mine.items():
        assert (out / rel).read_bytes() == data, rel
    assert not (out / "figures" / "scenarios" / "pid" / "fig3_tracking.png").exists()
    assert {r["policy"] for r in _results(out)["records"]} == {"nominal-fl"}
    assert "figures/scenarios/pid/annotated.png" not in outfolder.listed(out)


def test_a_folder_without_manifest_loses_only_its_result_files(tmp_path: Path) -> None:
    first = _scenario(tmp_path, "first")
    out = tmp_path / "out"
    assert _evaluate(out, "pid", first) == 0
    (out / outfolder.MANIFEST).unlink()  # as an older version left it
    (out / "figures").mkdir()
    (out / "figures" / "kept.png").write_bytes(b"x")
    assert outfolder.remove_previous(out)  # a notice says what was removed and what was left
    left = sorted(p.relative_to(out).as_posix() for p in out.rglob("*") if p.name != outfolder.LOCK)
    assert left == ["figures", "figures/kept.png", "leaderboard_scenarios.png", "profile_scenarios.png",
                    "records.jsonl.gz"]  # figures (and a records file, which older versions never wrote) of a folder
    # without manifest are not known to be ours


def test_a_crafted_manifest_cannot_remove_files_outside_the_folder(tmp_path: Path) -> None:
    out = tmp_path / "out"
    out.mkdir()
    victim = tmp_path / "victim.txt"
    victim.write_text("keep")
    (out / outfolder.MANIFEST).write_text(json.dumps({"files": ["../victim.txt", str(victim)]}))
    outfolder.remove_previous(out)
    assert victim.read_text() == "keep"


@pytest.mark.parametrize("folder", ["/", "/usr", "/etc/lf", "~"])
def test_system_folders_are_refused(folder: str, capsys) -> None:
    _one_line(capsys, ["--policy", "pid", "--scenario", "paper", "--out", os.path.expanduser(folder), "--overwrite"],
              "folder")


# The output-folder cases of the one-line list -------------------------------------------------------------

def _setup_cell_folder(tmp_path: Path) -> tuple[Path, str]:
    first = _scenario(tmp_path, "first")
    out = tmp_path / "out"
    assert _evaluate(out, "pid", first) == 0
    return out, first


def _as_folder(out: Path) -> None:
    (out / "cells" / ("0" * 64 + ".json")).mkdir()


def _crafted(out: Path) -> None:
    (d, cell), = cells.read_cells(out).items()
    cell["records"][0]["seed"] = 7  # a record of another cell under this key
    cells.cell_path(out, d).write_text(json.dumps(cell))


def _cells_a_file(out: Path) -> None:
    import shutil

    shutil.rmtree(out / "cells")
    (out / "cells").write_text("x")


def _results_a_folder(out: Path) -> None:
    (out / "results.json").unlink()
    (out / "results.json").mkdir()


def _old_record_seed_null(out: Path) -> None:
    import shutil

    data = _results(out)
    data["records"][0]["seed"] = None
    shutil.rmtree(out / "cells")  # a folder of the format before cells: its results.json is imported
    (out / "results.json").write_text(json.dumps(data))


@pytest.mark.parametrize("damage, match", [
    (_as_folder, "cannot be read"),
    (_crafted, "is not of the cell its key names"),
    (_cells_a_file, "cells is not a folder"),
    (_results_a_folder, "results.json is not a plain file"),
    (_old_record_seed_null, "record 0 has a seed of the wrong type (seed=None)"),
])
def test_a_damaged_folder_is_one_line_before_simulating(tmp_path: Path, capsys, damage, match: str) -> None:
    out, first = _setup_cell_folder(tmp_path)
    damage(out)
    _one_line(capsys, ["--policy", "pid", "--scenario", first, "--out", str(out), "--resume", "--quiet"], match)


def test_a_figures_symlink_is_refused_with_overwrite(tmp_path: Path, capsys) -> None:
    out, first = _setup_cell_folder(tmp_path)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    (elsewhere / "precious.png").write_bytes(b"x")
    os.symlink(elsewhere, out / "figures")
    _one_line(capsys, ["--policy", "pid", "--scenario", first, "--out", str(out), "--overwrite"],
              "figures is a symbolic link")
    assert (elsewhere / "precious.png").read_bytes() == b"x"


def test_a_300_character_out_is_one_line(tmp_path: Path, capsys) -> None:
    _one_line(capsys, ["--policy", "pid", "--scenario", "paper", "--out", str(tmp_path / ("x" * 300))], "--out")
