"""Nothing of a user's changes through ``--out``: links, a user's files at result names, crafted cells and manifests.

Each test reproduces one case of the issue "Nothing lost, round three" (items 2, 3, 4, 8, 12, 15) or of the
CLI's ``--resume`` on a folder the project never wrote (issue 33, item 7); each failed on the code before.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import pytest

from common.io import LinkRefused, confined_unlink, confined_write_bytes
from envs.scenarios import load_scenario
from evaluation.suites import Suite, SuiteEntry
from harness import cells, outfolder
from harness.cli import main
from harness.runner import RunConfig, Runner


def _scenario(tmp: Path, name: str = "first", duration: float = 1.0) -> str:
    path = tmp / f"{name}.json"
    path.write_text(json.dumps(load_scenario("paper").truncate(duration, name=name).as_dict()))
    return str(path)


def _args(out: Path, scenario: str, *extra: str, policy: str = "pid") -> list[str]:
    return ["--policy", policy, "--scenario", scenario, "--out", str(out), "--quiet", *extra]


def _refused(args: list[str], match: str) -> str:
    with pytest.raises(SystemExit) as err:
        main(args)
    message = str(err.value.code)
    assert "Traceback" not in message and "\n" not in message and match in message, message
    return message


def _tree(folder: Path) -> dict[str, bytes]:
    return {p.relative_to(folder).as_posix(): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.fixture()
def users(tmp_path: Path) -> Path:
    """A user's folder outside ``--out``, with a PNG and a note."""
    folder = tmp_path / "users"
    folder.mkdir()
    (folder / "precious.png").write_bytes(b"the user's figure")
    (folder / "secret.txt").write_text("keep")
    return folder


# 2. Links inside --out ------------------------------------------------------------------------------------

def test_a_link_inside_out_to_a_users_folder_is_untouched_by_overwrite(tmp_path: Path, users: Path) -> None:
    first = _scenario(tmp_path)
    out = tmp_path / "out"
    assert main(_args(out, first, "--figures", "all")) == 0
    pid = out / "figures" / "scenarios" / "pid"
    assert (pid / "fig3_wheel_speeds.png").is_file()
    for p in pid.iterdir():
        p.unlink()
    pid.rmdir()
    os.symlink(users, pid)
    before = _tree(users)
    _refused(_args(out, first, "--figures", "all", "--overwrite"), "figures/scenarios/pid is a symbolic link")
    _refused(_args(out, first, "--figures", "all", "--resume"), "figures/scenarios/pid is a symbolic link")
    assert _tree(users) == before  # nothing removed there, no PNG written there


def test_a_manifest_entry_under_a_linked_folder_removes_nothing_outside(tmp_path: Path, users: Path) -> None:
    out = tmp_path / "out"
    out.mkdir()
    (out / outfolder.MANIFEST).write_text(json.dumps({"files": ["sub/secret.txt"]}))
    os.symlink(users, out / "sub")
    _refused(_args(out, _scenario(tmp_path), "--overwrite"), "sub is a symbolic link")
    with pytest.raises(ValueError, match="symbolic link"):
        outfolder.remove_previous(out)  # the removal itself follows no link either
    assert (users / "secret.txt").read_text() == "keep"


def test_a_manifest_that_is_a_link_is_refused(tmp_path: Path, users: Path) -> None:
    out = tmp_path / "out"
    out.mkdir()
    (users / "manifest.json").write_text(json.dumps({"files": ["secret.txt"]}))
    os.symlink(users / "manifest.json", out / outfolder.MANIFEST)
    _refused(_args(out, _scenario(tmp_path), "--overwrite"), "is a symbolic link")
    assert (users / "secret.txt").read_text() == "keep"


def test_confined_writes_and_removals_follow_no_link_below_the_root(tmp_path: Path, users: Path) -> None:
    root = tmp_path / "root"
    root.mkdir()
    os.symlink(users, root / "away")
    with pytest.raises(LinkRefused):
        confined_write_bytes(root, "away/precious.png", b"overwritten")
    with pytest.raises(LinkRefused):
        confined_unlink(root, "away/secret.txt")
    os.symlink(users / "secret.txt", root / "file.txt")
    with pytest.raises(LinkRefused):
        confined_write_bytes(root, "file.txt", b"through the link")
    with pytest.raises(ValueError, match="plain folder name"):
        confined_write_bytes(root, "../escaped.txt", b"x")
    assert (users / "precious.png").read_bytes() == b"the user's figure" and (users / "secret.txt").read_text() == \
        "keep" and not (tmp_path / "escaped.txt").exists()


# 3. Names read from a cell ---------------------------------------------------------------------------------

def _crafted_cell(out: Path, **changes: object) -> None:
    (d, cell), = cells.read_cells(out).items()
    cell["key"].update({k: v for k, v in changes.items() if k == "suite"})
    for r in cell["records"]:
        r.update(changes)
    cells.cell_path(out, d).unlink()
    path = cells.cell_path(out, cells.digest(cell["key"]))
    path.write_text(json.dumps(cell))  # saved under its own digest, as a crafted file would be


@pytest.mark.parametrize("changes, match", [
    ({"suite": "../../../../x"}, "its suite '../../../../x' must be a plain folder name"),
    ({"dimension": "../../x", "value": 1.0}, "dimension '../../x' must be a plain folder name"),
    ({"dimension": "mass_scale", "value": "abc"}, "value 'abc' is not a finite number"),
    ({"dimension": "mass_scale", "value": None}, "value None is not a finite number"),
])
def test_a_crafted_cell_cannot_name_a_file_outside_out(tmp_path: Path, changes: dict, match: str) -> None:
    first = _scenario(tmp_path)
    out = tmp_path / "deep" / "er" / "out"
    assert main(_args(out, first, "--figures", "none")) == 0
    _crafted_cell(out, **changes)
    _refused(_args(out, first, "--figures", "none", "--resume"), match)
    assert not list(tmp_path.rglob("x.png")) and not list(tmp_path.rglob("leaderboard_*x*.png"))


# 4. A user's files at result names ------------------------------------------------------------------------

def test_a_users_results_and_leaderboard_in_out_are_kept(tmp_path: Path) -> None:
    out = tmp_path / "out"
    out.mkdir()
    mine = {"results.json": b'{"records": []}', "leaderboard.md": b"# my table", "profile_scenarios.png": b"png",
            "notes.txt": b"notes"}
    for name, data in mine.items():
        (out / name).write_bytes(data)
    first = _scenario(tmp_path)
    for flag in ("--overwrite", "--resume"):
        _refused(_args(out, first, flag), "holds results.json, which is not a results file of this project")
    assert _tree(out) == mine


def test_resume_on_a_users_folder_leaves_its_leaderboard(tmp_path: Path) -> None:
    out = tmp_path / "out"
    out.mkdir()
    (out / "leaderboard.md").write_text("my leaderboard")
    (out / "notes.txt").write_text("my notes")
    _refused(_args(out, _scenario(tmp_path), "--resume"), "holds leaderboard.md")
    assert (out / "leaderboard.md").read_text() == "my leaderboard" and sorted(p.name for p in out.iterdir()) == \
        ["leaderboard.md", "notes.txt"]


def test_a_users_file_at_a_result_name_in_a_project_folder_is_refused(tmp_path: Path) -> None:
    first = _scenario(tmp_path)
    out = tmp_path / "out"
    out.mkdir()
    Runner(RunConfig(["pid"], [], out=out))  # made the folder this project's (its empty manifest), ran nothing
    assert outfolder.listed(out) == []
    (out / "leaderboard.md").write_text("the user's")
    (out / "profile_scenarios.png").write_bytes(b"the user's")
    _refused(_args(out, first, "--resume"), "leaderboard.md is not listed in its")
    (out / "leaderboard.md").unlink()
    _refused(_args(out, first, "--resume"), "profile_scenarios.png is not listed in its")
    assert (out / "profile_scenarios.png").read_bytes() == b"the user's"
    with pytest.raises(ValueError, match="is not this project's file"):
        outfolder.record(out, ["profile_scenarios.png"])  # and again at the write, for a name not planned


def test_the_writability_probe_never_removes_a_users_file(tmp_path: Path) -> None:
    first = _scenario(tmp_path)
    out = tmp_path / "out"
    assert main(_args(out, first, "--figures", "none")) == 0
    (out / ".write_test").write_text("mine")
    assert main(_args(out, first, "--figures", "none", "--resume")) == 0
    assert (out / ".write_test").read_text() == "mine"


@pytest.mark.parametrize("flag", ["--overwrite", "--resume"])
def test_a_folder_the_project_did_not_make_is_refused_unless_empty(tmp_path: Path, flag: str) -> None:
    out = tmp_path / "someones"
    (out / "deep").mkdir(parents=True)
    (out / "deep" / "work.txt").write_text("work")
    _refused(_args(out, _scenario(tmp_path), flag), "holds deep")
    assert (out / "deep" / "work.txt").read_text() == "work"
    empty = tmp_path / "empty"
    empty.mkdir()
    assert main(_args(empty, _scenario(tmp_path), flag, "--figures", "none")) == 0  # an empty one becomes ours


@pytest.mark.parametrize("folder", ["/tmp", "/var", "/opt", "/srv", "/run", "/mnt", "/home"])
def test_shared_folders_with_overwrite_are_refused(folder: str) -> None:
    if not Path(folder).is_dir() or not any(Path(folder).iterdir()) or (Path(folder) / outfolder.MANIFEST).exists():
        pytest.skip(f"{folder} is not a non-empty folder here")
    with pytest.raises(ValueError, match="lf-evaluate did not make it"):
        outfolder.check(Path(folder), resume=False, overwrite=True)  # the check alone: a regression writes nothing


# 8. --overwrite and a running writer ----------------------------------------------------------------------

def test_overwrite_refuses_while_another_run_writes_the_folder(tmp_path: Path) -> None:
    first = _scenario(tmp_path)
    out = tmp_path / "out"
    assert main(_args(out, first, "--figures", "none")) == 0
    suite = Suite("scenarios", 0, "a writer", (SuiteEntry(load_scenario(first)),))
    writer = Runner(RunConfig(["nominal-fl"], [suite], out=out, resume=True, figures_for=[]))  # holds the folder
    before = set(cells.read_cells(out))
    _refused(_args(out, first, "--overwrite", "--figures", "none"), "another evaluation still running")
    assert set(cells.read_cells(out)) == before  # its cells are not removed under it
    writer.run()
    assert {r["policy"] for r in json.loads((out / "results.json").read_text())["records"]} == {"pid", "nominal-fl"}
    assert main(_args(out, first, "--overwrite", "--figures", "none")) == 0  # once it ended


# 12. Size caps --------------------------------------------------------------------------------------------

def test_an_oversized_manifest_or_cell_is_one_line(tmp_path: Path) -> None:
    first = _scenario(tmp_path)
    out = tmp_path / "out"
    assert main(_args(out, first, "--figures", "none")) == 0
    (d,) = cells.read_cells(out)
    with open(cells.cell_path(out, d), "r+b") as f:
        f.truncate(cells.MAX_CELL_BYTES + 1)  # sparse: no disk used
    _refused(_args(out, first, "--resume", "--figures", "none"), "more than the")
    with open(out / outfolder.MANIFEST, "r+b") as f:
        f.truncate(outfolder.MAX_MANIFEST_BYTES + 1)
    _refused(_args(out, first, "--resume", "--figures", "none"), "is not this project's manifest")


def test_a_full_disk_names_the_file_it_was_writing(tmp_path: Path, monkeypatch) -> None:
    import errno

    real = os.fdopen

    def full(fd: int, *args: Any, **kwargs: Any) -> Any:
        handle = real(fd, *args, **kwargs)

        def write(data: bytes) -> int:
            raise OSError(errno.ENOSPC, "No space left on device")

        handle.write = write  # type: ignore[method-assign]
        return handle

    monkeypatch.setattr(os, "fdopen", full)
    with pytest.raises(OSError) as err:
        confined_write_bytes(tmp_path, "sub/leaderboard.md", b"table")
    assert err.value.filename == str(tmp_path / "sub" / "leaderboard.md") and err.value.errno == errno.ENOSPC
    assert not [p for p in (tmp_path / "sub").iterdir()]  # no half-written file, no temporary left
