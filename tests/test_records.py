"""Records committed, recomputed, reproduced: the records file, ``--recompute`` and the re-simulation check."""

import gzip
import shutil
import subprocess
from pathlib import Path

import pytest
import yaml

import evaluate
from envs.scenarios import paper_scenario
from harness import records as records_file
from harness.outfolder import listed
from harness.recompute import recompute, tables
from harness.reproduce import RELATIVE, differences, sample

ROOT = Path(__file__).resolve().parents[1]
COMMITTED = sorted(p.parent for p in (ROOT / "docs" / "results").glob("*/leaderboard.csv"))
RECORDS = records_file.RECORDS_FILE


@pytest.fixture(scope="module")
def tiny(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A leaderboard folder of 2 policies × 11 short episodes (a noise-free one, a noisy one × 10 seeds)."""
    root = tmp_path_factory.mktemp("tiny")
    files = []
    for i, noise in enumerate((0.0, 0.01)):
        path = root / f"short_{i}.yaml"
        path.write_text(yaml.safe_dump(paper_scenario().truncate(2.0, name=f"short-{i}", sensor_noise=noise).as_dict()))
        files.append(str(path))
    out = root / "board"
    assert evaluate.main(["--policy", "pid,nominal-fl", "--scenario", files[0], "--scenario", files[1], "--seeds",
                          "10", "--out", str(out), "--quiet", "--figures", "none"]) == 0
    return out


def test_recompute_gives_back_a_tiny_leaderboard_byte_for_byte(tiny, tmp_path):
    new = tmp_path / "new"
    assert evaluate.main(["--recompute", str(tiny), "--out", str(new)]) == 0
    # every file an evaluation derives from records: tables, comparisons, the records themselves, the figures
    names = ["leaderboard.csv", "leaderboard.md", RECORDS, "paired_scenarios.md", "paired_scenarios.png",
             "profile_scenarios.png", "leaderboard_scenarios.png"]
    for name in names:
        assert (new / name).read_bytes() == (tiny / name).read_bytes(), name
    assert "cells" not in {p.name for p in new.iterdir()}  # nothing was simulated
    assert RECORDS in listed(tiny) and RECORDS in listed(new)  # --overwrite removes it like the tables
    md, csv = tables(tiny)
    assert md.encode() == (tiny / "leaderboard.md").read_bytes()
    assert csv.encode() == (tiny / "leaderboard.csv").read_bytes()


def test_a_formation_leaderboard_recomputes_byte_for_byte(tmp_path):
    """The formation task's tables read other fields (collisions, the robot's width from the spec, slot errors).

    7 s: its score counts the slot error after the first 5 s (a shorter episode has none, NaN).
    """
    from envs.scenarios import load_scenario

    path = tmp_path / "wedge.yaml"
    path.write_text(yaml.safe_dump(load_scenario("formation").truncate(7.0, name="wedge").as_dict()))
    out = tmp_path / "board"
    assert evaluate.main(["--policy", "formation:pid,formation:nominal-fl", "--scenario", str(path), "--out",
                          str(out), "--quiet", "--figures", "none"]) == 0
    md, csv = tables(out)
    assert md.encode() == (out / "leaderboard.md").read_bytes()
    assert csv.encode() == (out / "leaderboard.csv").read_bytes()
    assert "formation:pid" in csv and ",formation," in csv


def test_recompute_applies_another_success_tolerance(tiny):
    boards, _ = recompute(tiny, tolerance=1e-6)  # no episode tracks within a millionth of the reference
    assert {r["success_rate"] for r in boards["scenarios"]} == {0.0}
    assert {r["tolerance"] for r in boards["scenarios"]} == {1e-6}


def test_the_records_file_is_typed_and_deterministic(tiny, tmp_path):
    header, records = records_file.read(tiny / RECORDS)
    data = (tiny / RECORDS).read_bytes()
    assert data[4:8] == b"\0\0\0\0"  # gzip mtime 0: the same records give the same bytes
    assert records_file.encode({k: v for k, v in header.items() if k != "scenarios"}, records) == data
    assert len(records) == 2 * 11 * 2  # policies × episodes × robots (leader, one follower)
    assert all(r["task"] == "wheel_speed" and "events" not in r and "iae" not in r["metrics"] for r in records)
    assert {r["scenario_spec"]["name"] for r in records} == {"short-0", "short-1"}  # the spec, put back

    def broken(change, line=5) -> str:
        lines = gzip.decompress(data).decode().splitlines()
        lines[line - 1] = change(lines[line - 1])
        path = tmp_path / "broken.jsonl.gz"
        path.write_bytes(gzip.compress(("\n".join(lines) + "\n").encode()))
        with pytest.raises(ValueError) as err:
            records_file.read(path)
        assert "\n" not in str(err.value)
        return str(err.value)

    assert "line 5: the record lacks task" in broken(lambda s: s.replace('"task":"wheel_speed",', ""))
    assert "its seed is '0'" in broken(lambda s: s.replace('"seed":0', '"seed":"0"'))
    assert "reference_rms is nan" in broken(lambda s: s.replace('"reference_rms":', '"reference_rms":NaN,"x":'))
    assert "format" in broken(lambda s: s.replace(records_file.FORMAT, "other"), line=1)
    assert "line 3 is not JSON" in broken(lambda s: s[:-3], line=3)


def test_recompute_mistakes_are_one_line(tiny, tmp_path):
    def error(*argv: str) -> str:
        with pytest.raises(SystemExit) as err:
            evaluate.main(list(argv))
        assert "\n" not in str(err.value)
        return str(err.value)

    (tmp_path / "old").mkdir()
    (tmp_path / "old" / "leaderboard.csv").write_text("a,b\n")
    assert f"has no {RECORDS}" in error("--recompute", str(tmp_path / "old"))
    assert "no such folder" in error("--recompute", str(tmp_path / "missing"))
    assert "--policy, --seeds do not apply" in error("--recompute", str(tiny), "--policy", "pid", "--seeds", "2")
    assert "is the folder being recomputed" in error("--recompute", str(tiny), "--out", str(tiny))
    # a folder lf-evaluate did not make (no manifest) is refused, naming a file it holds
    assert "holds leaderboard.csv" in error("--recompute", str(tiny), "--out", str(tmp_path / "old"))
    assert "required: --policy" in error("--scenario", "paper")


def test_reproduce_finds_a_moved_number_and_nothing_else(tiny, tmp_path):
    header, records = records_file.read(tiny / RECORDS)
    every = len({(r["policy"], r["scenario_hash"], r["seed"]) for r in records})
    assert sample(records, 5, seed=0) == sample(records, 5, seed=0) and len(sample(records, 5)) == 5
    assert differences(tiny, k=every) == []  # every episode re-run in its own batch: the same numbers
    moved = tmp_path / "moved"
    shutil.copytree(tiny, moved)
    target = next(r for r in records if r["policy"] == "pid" and r["seed"] == 3 and r["agent"] == "leader")
    target["metrics"]["rmse_mean"] *= 1 + 100 * RELATIVE
    records_file.write(moved / RECORDS, {k: v for k, v in header.items() if k != "scenarios"}, records)
    problems = differences(moved, k=every)
    assert len(problems) == 1 and "pid on scenarios/short-1 seed 3: leader.metrics.rmse_mean" in problems[0]


def test_a_committed_folder_resumes_from_its_records_file(tiny, tmp_path, monkeypatch):
    """A clone has a folder's tables and records, not its cells: --resume runs only what is missing."""
    import harness.runner

    folder = tmp_path / "clone"
    shutil.copytree(tiny, folder, ignore=shutil.ignore_patterns("cells", "results.json"))
    ran: list[str] = []
    real = harness.runner.run_group
    monkeypatch.setattr(harness.runner, "run_group", lambda jobs, progress=None: ran.extend(j.member for j in jobs)
                        or real(jobs, progress))
    files = [str(tiny.parent / f"short_{i}.yaml") for i in range(2)]
    assert evaluate.main(["--policy", "pid,nominal-fl,dob", "--scenario", files[0], "--scenario", files[1],
                          "--seeds", "10", "--out", str(folder), "--resume", "--quiet", "--figures", "none"]) == 0
    assert set(ran) == {"dob"}
    _, before = records_file.read(tiny / RECORDS)
    _, after = records_file.read(folder / RECORDS)
    assert [r for r in after if r["policy"] != "dob"] == before and len(after) == len(before) * 3 // 2


def _with_records() -> list[Path]:
    return [p for p in COMMITTED if (p / RECORDS).is_file()]


@pytest.mark.parametrize("folder", COMMITTED, ids=lambda p: p.name)
def test_committed_leaderboards_recompute_byte_for_byte(folder):
    if not (folder / RECORDS).is_file():
        pytest.skip(f"docs/results/{folder.name} has no {RECORDS} yet (regenerate it with evaluate.py --out)")
    md, csv = tables(folder)
    assert csv.encode() == (folder / "leaderboard.csv").read_bytes(), f"docs/results/{folder.name}/leaderboard.csv"
    assert md.encode() == (folder / "leaderboard.md").read_bytes(), f"docs/results/{folder.name}/leaderboard.md"


@pytest.mark.slow  # re-simulates whole batches (a learned model's is the suite's 200 episodes): minutes
@pytest.mark.parametrize("folder", COMMITTED, ids=lambda p: p.name)
def test_committed_episodes_reproduce_at_head(folder):
    """A change that moves a committed number (physics, a controller, a metric, a suite) forces its regeneration."""
    if not (folder / RECORDS).is_file():
        pytest.skip(f"docs/results/{folder.name} has no {RECORDS} yet (regenerate it with evaluate.py --out)")
    problems = differences(folder, k=3, seed=0)
    assert not problems, f"docs/results/{folder.name} no longer reproduces at this code; regenerate it: " + \
        " | ".join(problems[:5])


def test_committed_records_are_small_and_not_ignored():
    """A records file is committed (git does not ignore it) and stays a few MB."""
    for folder in _with_records():
        assert (folder / RECORDS).stat().st_size < 8 * 2**20, folder.name
    probe = ROOT / "docs" / "results" / "paper" / RECORDS
    ignored = subprocess.run(["git", "check-ignore", "-q", str(probe)], cwd=ROOT).returncode == 0
    assert not ignored, f"{probe.relative_to(ROOT)} is ignored by .gitignore: the records could not be committed"
