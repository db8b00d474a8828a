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


@pytest.mark.slow
def test_a_sweep_runs_a_killed_trial_resumes_and_its_models_score(tmp_path: Path,
                                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    """``train.py --sweep``: a trial killed after its first chunk, its run folder deleted (another node), resumed."""
    import shutil

    from agents.train_cli import main as train_main
    from harness.cli import main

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
    runs = sorted(root.glob("*/all/default/seed*/meta.json"))
    assert len(runs) == 4
    for path in runs:
        meta = json.loads(path.read_text())
        assert meta["status"] == "done" and meta["steps_done"] >= 2048
    resumed = json.loads((killed / "meta.json").read_text())
    assert resumed["resumed_from"] and resumed["resumed_from"][0] >= 1024  # it continued from its last chunk
    # one configuration's seeds are one row of the leaderboard
    out = tmp_path / "board"
    group = root / "ppo" / "all" / "default"
    assert main(["--policy", f"ppo:{group}", "--scenario", "nominal", "--out", str(out), "--quiet",
                 "--figures", "none"]) == 0  # no flag needed: loading a model unpickles nothing
    records = json.loads((out / "results.json").read_text())["records"]
    assert {r["member"].rsplit("@", 1)[1] for r in records} == {"seed0", "seed1"}


@pytest.mark.slow
def test_an_optuna_search_over_a_grid_repeats_each_configuration_over_the_seeds(tmp_path: Path) -> None:
    from agents.sweep import run_sweep

    file = tmp_path / "search.yml"
    file.write_text("name: search\nalgorithms: [ppo]\nseeds: [0, 1]\nsamples: 1\ntimesteps: 512\nchunk: 512\n"
                    "grid: {agent: [shared, leader]}\n"
                    "config: {n_envs: 2, eval_episodes: 1, hyperparams: {n_steps: 64, batch_size: 64}}\n")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        root = run_sweep(file, tmp_path / "runs")
    finally:
        ray.shutdown()
    for agent in ("shared", "leader"):
        configs = list((root / "ppo" / f"agent={agent}").iterdir())
        assert len(configs) == 1 and configs[0].name.startswith("c")  # one sampled configuration …
        seeds = sorted(p.name for p in configs[0].iterdir())
        assert seeds == ["seed0", "seed1"]  # … trained with both seeds
        meta = json.loads((configs[0] / "seed0" / "meta.json").read_text())
        assert meta["agent"] == agent and meta["status"] == "done"
        assert "gamma" in meta["config"]["hyperparams"]  # drawn from the search space


@pytest.mark.parametrize(("text", "message"), [
    ("algorithms: [ppo]\ntimesteps: 10\nchunk: 5\ncolour: 1\n", r"unknown key\(s\) \['colour'\]"),
    ("algorithms: [dqn]\ntimesteps: 10\nchunk: 5\n", "algorithms must be a list of"),
    ("algorithms: [ppo]\ntimesteps: 0\nchunk: 5\n", "timesteps must be an integer >= 1"),
    ("algorithms: [ppo]\ntimesteps: 10\nchunk: 5\nconfig: {seed: 3}\n", r"sweep-owned key\(s\) \['seed'\]"),
    ("algorithms: [ppo]\ntimesteps: 10\nchunk: 5\ngrid: {agent: []}\n", "grid must map TrainConfig fields"),
    ("algorithms: [ppo]\ntimesteps: 10\nchunk: 5\ngrid: {colour: [1]}\n", r"grid: unknown"),
])
def test_bad_sweep_files_are_refused_by_name(tmp_path: Path, text: str, message: str) -> None:
    file = tmp_path / "s.yml"
    file.write_text(text)
    with pytest.raises(ValueError, match=message):
        Sweep.load(file)
