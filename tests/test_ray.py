"""Evaluation on a local Ray (2 CPUs): the same cells as the serial run, and a killed worker loses nothing."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

ray = pytest.importorskip("ray")

from test_cells import _records, _scenarios  # noqa: E402

from harness.cli import main  # noqa: E402
from harness.distributed import KILL_ONCE_ENV  # noqa: E402


def _run(out: Path, files: list[str], *extra: str) -> None:
    args = ["--policy", "pid,nominal-fl", "--out", str(out), "--quiet", "--figures", "none", "--chunk", "1"]
    for f in files:
        args += ["--scenario", f]
    assert main(args + list(extra)) == 0


@pytest.fixture
def local_ray(tmp_path: Path, monkeypatch: pytest.MonkeyPatch):  # type: ignore[no-untyped-def]
    """A local Ray with 2 CPUs for one test; ``KILL_ONCE_ENV`` set (to a marker not yet there) if the test asks."""
    def start(kill_marker: Path | None = None) -> None:
        if kill_marker is not None:
            monkeypatch.setenv(KILL_ONCE_ENV, str(kill_marker))  # the workers inherit the driver's environment
        assert not ray.is_initialized(), "an earlier test left Ray running"  # it would not see KILL_ONCE_ENV
        ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield start
    ray.shutdown()
    os.environ.pop(KILL_ONCE_ENV, None)


@pytest.mark.slow
def test_ray_run_equals_the_serial_run_record_for_record(tmp_path: Path, local_ray) -> None:  # type: ignore[no-untyped-def]
    files = _scenarios(tmp_path)
    _run(tmp_path / "serial", files)
    local_ray()
    _run(tmp_path / "ray", files, "--ray")
    assert _records(tmp_path / "ray") == _records(tmp_path / "serial")
    assert len(list((tmp_path / "ray" / "cells").glob("*.json"))) == 2 * len(files)


@pytest.mark.slow  # a local Ray's start and its workers' imports: 15-30 s on 2 cores
def test_a_killed_worker_loses_and_duplicates_nothing(tmp_path: Path, local_ray) -> None:  # type: ignore[no-untyped-def]
    files = _scenarios(tmp_path)
    _run(tmp_path / "serial", files)
    marker = tmp_path / "killed"
    local_ray(marker)
    _run(tmp_path / "ray", files, "--ray")
    assert marker.exists()  # one task's worker died and its task was retried
    records = _records(tmp_path / "ray")
    assert records == _records(tmp_path / "serial")
    keys = [(r["policy"], r["scenario_hash"], r["seed"], r["agent"]) for r in records]
    assert len(keys) == len(set(keys))
    assert json.loads((tmp_path / "ray" / "results.json").read_text())["complete"] is True
