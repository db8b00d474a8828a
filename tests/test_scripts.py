"""Smoke tests of scripts/ and benchmarks/: each runs for real on something small, outside the shipped files."""

import runpy
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from agents.loading import load_policy
from agents.runs import read_meta
from agents.training import TrainConfig, train

ROOT = Path(__file__).resolve().parents[1]


def _script(*args, timeout=300):
    return subprocess.run([sys.executable, *map(str, args)], cwd=ROOT, capture_output=True, text=True,
                          timeout=timeout)


@pytest.mark.slow
def test_tune_gains_reproduces_the_committed_gains(tmp_path):
    """The protocol's full budget (8 trials x 16 episodes, half a minute): the committed gains come back."""
    out = tmp_path / "gains.yaml"
    proc = _script(ROOT / "scripts" / "tune_gains.py", "--only", "nominal-fl", "dob", "--out", out)
    assert proc.returncode == 0, proc.stderr
    committed = yaml.safe_load((ROOT / "controllers" / "gains.yaml").read_text())
    fresh = yaml.safe_load(out.read_text())
    for name in ("nominal-fl", "dob"):
        assert fresh["gains"][name] == committed["gains"][name]
        assert fresh["scores"][name] == committed["scores"][name]
        assert fresh["tuning"][name] == committed["tuning"][name]
    assert fresh["procedure"] == committed["procedure"]


@pytest.mark.slow  # end to end, seconds long: the slow tier (.ci/run runs it)
def test_tune_gains_updates_one_controller_and_keeps_the_others(tmp_path):
    out = tmp_path / "gains.yaml"
    shutil.copy(ROOT / "controllers" / "gains.yaml", out)
    proc = _script(ROOT / "scripts" / "tune_gains.py", "--only", "pid", "--trials", "2", "--episodes", "2",
                   "--out", out)
    assert proc.returncode == 0, proc.stderr
    committed = yaml.safe_load((ROOT / "controllers" / "gains.yaml").read_text())
    fresh = yaml.safe_load(out.read_text())
    assert fresh["tuning"]["pid"].startswith("training family, 2 validation episodes x 2 trials")
    assert {k: v for k, v in fresh["gains"].items() if k != "pid"} == \
        {k: v for k, v in committed["gains"].items() if k != "pid"}
    assert set(fresh["scores"]["pid"]) == {"validation_iqm", "validation_failure_rate", "torque_variation",
                                           "paper_score"}


@pytest.mark.slow  # end to end, seconds long: the slow tier (.ci/run runs it)
def test_tune_gains_refuses_an_untunable_controller_in_one_line(tmp_path):
    out = tmp_path / "gains.yaml"
    proc = _script(ROOT / "scripts" / "tune_gains.py", "--only", "oracle", "--out", out)
    assert proc.returncode == 2 and "declares no search space" in proc.stderr.strip().splitlines()[-1]
    assert "Traceback" not in proc.stderr and not out.exists()


@pytest.mark.slow  # end to end, seconds long: the slow tier (.ci/run runs it)
def test_ship_model_copies_only_the_verified_files_meta_names(tmp_path, short_validation):
    run = train(TrainConfig(algo="ppo", timesteps=128, n_envs=2, out=tmp_path, name="r", eval_freq=64,
                            eval_episodes=1, checkpoint_freq=0, progress_bar=False, tensorboard=False,
                            hyperparams={"n_steps": 64, "batch_size": 64, "n_epochs": 1}))
    (run / "notes.pkl").write_bytes(b"planted")
    dest = tmp_path / "pretrained"
    proc = _script(ROOT / "scripts" / "ship_model.py", run, "tiny", "--dest", dest)
    assert proc.returncode == 0, proc.stderr
    folder = dest / "tiny"
    assert sorted(p.name for p in folder.iterdir()) == ["meta.json", "model.zip", "vecnormalize.json"]
    meta = read_meta(folder)
    assert meta["checkpoint"] == "best validation score" and set(meta["sha256"]) == {"model.zip", "vecnormalize.json"}
    assert (folder / "model.zip").read_bytes() == (run / "best_model.zip").read_bytes()
    load_policy("tiny", folder)  # verified
    # the refusals in this process (a process costs seconds of imports): a message is exit status 1, one line
    sys.path.insert(0, str(ROOT / "scripts"))
    try:
        import ship_model
    finally:
        sys.path.remove(str(ROOT / "scripts"))
    with pytest.raises(SystemExit, match="already exists") as again:
        ship_model.main([str(run), "tiny", "--dest", str(dest)])
    assert isinstance(again.value.code, str) and "\n" not in again.value.code
    unfinished = tmp_path / "unfinished"
    shutil.copytree(run, unfinished)
    meta = read_meta(unfinished)
    meta["status"] = "training"
    (unfinished / "meta.json").write_text(__import__("json").dumps(meta))
    with pytest.raises(SystemExit, match="has not finished training") as proc:
        ship_model.main([str(unfinished), "x", "--dest", str(dest)])
    assert isinstance(proc.value.code, str)


def test_the_readme_tables_are_the_committed_leaderboards():
    proc = _script(ROOT / "scripts" / "update_readme.py", "--check")
    assert proc.returncode == 0, proc.stdout


@pytest.mark.parametrize("script", ["benchmarks/bench_env.py", "benchmarks/bench_training.py"])
def test_benchmarks_parse_their_options(script, monkeypatch, capsys):
    """``--help`` in this process (a process would spend seconds importing what this one has imported)."""
    path = ROOT / script
    monkeypatch.syspath_prepend(str(path.parent))  # as ``python benchmarks/x.py`` has it
    monkeypatch.setattr(sys, "argv", [str(path), "--help"])
    with pytest.raises(SystemExit) as exit_:
        runpy.run_path(str(path), run_name="__main__")
    assert exit_.value.code == 0 and "usage" in capsys.readouterr().out


def test_train_shipped_trains_resumes_and_refuses_unknown_keys(tmp_path, monkeypatch, short_validation):
    sys.path.insert(0, str(ROOT / "scripts"))
    try:
        import train_shipped
    finally:
        sys.path.remove(str(ROOT / "scripts"))
    configs = train_shipped.load_configs()
    assert {"ppo", "pid+ppo", "neurorobust-lp+ppo"} <= set(configs)  # the shipped set is data
    assert all(c["interface"]["observation"] == "tracking" for c in configs.values())
    monkeypatch.setattr(train_shipped, "RUNS", tmp_path)
    tiny = {"algo": "ppo", "timesteps": 128, "n_envs": 2, "eval_freq": 64, "eval_episodes": 1,
            "hyperparams": {"n_steps": 64, "batch_size": 64, "n_epochs": 1}, "interface": {"observation": "tracking"}}
    run = train_shipped.train_one("tiny", tiny, 5)
    meta = read_meta(run)
    assert meta["status"] == "done" and meta["seed"] == 5 and meta["interface"]["observation"] == "tracking"
    assert train_shipped.train_one("tiny", tiny, 5) == run and read_meta(run)["wall_time_s"] == meta["wall_time_s"]
    bad = tmp_path / "shipped.yml"
    bad.write_text("ppo: {algo: ppo, timestep: 5}\n")
    monkeypatch.setattr(train_shipped, "CONFIGS", bad)
    with pytest.raises(ValueError, match=r"unknown key\(s\) \['timestep'\]"):
        train_shipped.load_configs()


def test_learning_curve_figures_are_written(tmp_path):
    from evaluation.figures import learning_curves

    runs = [[{"timesteps": k * 100, "score": 1.0 / (k + 1) + s, "wall_time_s": 2.0 * k} for k in range(5)]
            for s in (0.0, 0.1)]
    path = learning_curves({"ppo": runs, "sac": runs[:1]}, tmp_path / "lc.png", {"pid": 0.3})
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
