"""Training sweeps on Ray Tune: a small sweep runs, a killed trial resumes from its last chunk, its models score."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

ray = pytest.importorskip("ray")
pytest.importorskip("ray.tune")

from agents.sweep import KILL_ONCE_ENV, Sweep  # noqa: E402

SWEEP = """name: small
algorithms: [ppo, sac]
seeds: [0, 1]
timesteps: 2048
chunk: 1024
config: {agent: shared, n_envs: 2, eval_episodes: 1, hyperparams: {n_steps: 256, batch_size: 256}}
"""


def test_a_sweep_runs_a_killed_trial_resumes_and_its_models_score(tmp_path: Path,
                                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    """``train.py --sweep``: a trial killed after its first chunk, its run folder deleted (another node), resumed."""
    import shutil

    from agents.train_cli import main as train_main
    from evaluation.cli import main

    file = tmp_path / "small.yml"
    file.write_text(SWEEP)
    marker = tmp_path / "killed"
    monkeypatch.setenv(KILL_ONCE_ENV, str(marker))  # the trial actors inherit the driver's environment
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        assert train_main(["--sweep", str(file), "--out", str(tmp_path / "runs")]) == 0
        root = tmp_path / "runs" / "small"
        killed = Path(marker.read_text())  # the run whose trial died after its first chunk
        meta = json.loads((killed / "meta.json").read_text())
        assert meta["status"] != "done" and meta["steps_done"] < 2048
        shutil.rmtree(killed)  # restored elsewhere: the run folder comes back from the Tune checkpoint
        assert train_main(["--sweep", str(file), "--resume", str(root)]) == 0
    finally:
        ray.shutdown()
    runs = sorted(root.glob("*/default/seed*/meta.json"))
    assert len(runs) == 4
    for path in runs:
        meta = json.loads(path.read_text())
        assert meta["status"] == "done" and meta["steps_done"] >= 2048
    resumed = json.loads((killed / "meta.json").read_text())
    assert resumed["resumed_from"] and resumed["resumed_from"][0] >= 1024  # it continued from its last chunk
    # one configuration's seeds are one row of the leaderboard
    out = tmp_path / "board"
    assert main(["--policy", f"ppo:{root / 'ppo' / 'default'}", "--scenario", "nominal", "--out", str(out), "--quiet",
                 "--figures", "none", "--allow-unverified-models"]) == 0
    records = json.loads((out / "results.json").read_text())["records"]
    assert {r["member"].rsplit("@", 1)[1] for r in records} == {"seed0", "seed1"}


@pytest.mark.parametrize(("text", "message"), [
    ("algorithms: [ppo]\ntimesteps: 10\nchunk: 5\ncolour: 1\n", r"unknown key\(s\) \['colour'\]"),
    ("algorithms: [dqn]\ntimesteps: 10\nchunk: 5\n", "algorithms must be a list of"),
    ("algorithms: [ppo]\ntimesteps: 0\nchunk: 5\n", "timesteps must be an integer >= 1"),
    ("algorithms: [ppo]\ntimesteps: 10\nchunk: 5\nconfig: {seed: 3}\n", r"sweep-owned key\(s\) \['seed'\]"),
])
def test_bad_sweep_files_are_refused_by_name(tmp_path: Path, text: str, message: str) -> None:
    file = tmp_path / "s.yml"
    file.write_text(text)
    with pytest.raises(ValueError, match=message):
        Sweep.load(file)
