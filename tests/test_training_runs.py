"""Run folders are never overwritten or mixed, and the training CLI refuses bad input in one line."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from agents import train_cli
from agents.runs import read_meta
from agents.training import TrainConfig, resume_config, train

ROOT = Path(__file__).resolve().parents[1]
FAST = {"n_steps": 64, "batch_size": 64, "n_epochs": 1}


def _config(tmp_path, name, **kw):
    base = dict(algo="ppo", timesteps=128, n_envs=2, hyperparams=FAST, out=tmp_path, name=name, eval_freq=0,
                checkpoint_freq=64, progress_bar=False, tensorboard=False, seed=0)
    base.update(kw)
    return TrainConfig(**base)


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    return train(_config(tmp_path_factory.mktemp("runs"), "done"))


def test_a_finished_run_is_never_resumed_over(finished):
    before = (finished / "model.zip").read_bytes()
    with pytest.raises(ValueError, match="finished training .* nothing to resume"):
        resume_config(finished)
    with pytest.raises(SystemExit, match="finished training"):
        train_cli.main(["--resume", str(finished)])
    assert (finished / "model.zip").read_bytes() == before


def test_resume_refuses_a_flag_that_changes_the_run(finished, tmp_path):
    meta = read_meta(finished)
    meta["status"] = "training"  # as a killed run leaves it
    run = tmp_path / "killed"
    run.mkdir()
    for f in finished.iterdir():
        if f.is_file():
            (run / f.name).write_bytes(f.read_bytes())
    (run / "meta.json").write_text(json.dumps(meta))
    with pytest.raises(SystemExit, match=r"--timesteps 999 conflicts with the run's 128"):
        train_cli.main(["--resume", str(run), "--timesteps", "999"])
    with pytest.raises(SystemExit, match=r"--algo 'sac' conflicts with the run's 'ppo'"):
        train_cli.main(["--resume", str(run), "--algo", "sac"])
    config = resume_config(run, timesteps=128, progress_bar=False)  # an equal flag is fine
    assert config.algo == "ppo" and config.timesteps == 128 and config.hyperparams == FAST


def test_the_same_name_twice_is_refused_and_keeps_the_first_run(finished):
    before = read_meta(finished)
    with pytest.raises(ValueError, match="already exists"):
        train(_config(finished.parent, "done", seed=5))
    assert read_meta(finished) == before


def test_a_failed_start_leaves_no_run_folder(tmp_path):
    with pytest.raises(ValueError, match="nosuch"):
        train(_config(tmp_path, "broken", residual="nosuch"))
    assert not (tmp_path / "broken").exists()


@pytest.mark.parametrize("flags, message", [
    (["--hyperparams", "learning_rate=abc"], "learning_rate must be a finite number"),
    (["--hyperparams", "foo=1"], r"unknown key\(s\) \['foo'\]"),
    (["--hyperparams", "gamma=2.0"], r"gamma must be in \(0, 1\]"),
    (["--hyperparams", "gamma"], "must be key=value"),
    (["--hyperparams", "policy_kwargs={net_arch: &a [1], x: *a}"], "aliases"),
    (["--timesteps", "-5"], "--timesteps: must be an integer >= 1"),
    (["--timesteps", "0"], "--timesteps: must be an integer >= 1"),
    (["--n-envs", "0"], "--n-envs: must be an integer >= 1"),
    (["--residual-scale", "nan"], "--residual-scale: must be a positive finite number"),
    (["--name", "../up"], "plain folder name"),
    (["--interface", "obs=tracking"], "unknown interface option 'obs'"),
    (["--interface", "reward=cubic"], "reward must be one of quadratic, log"),
    (["--interface", "sigma=-1"], "sigma must be a positive number"),
    (["--hyperparams", "interface={action: force}"], "action must be one of torque, accel"),
    (["--tune", "0"], "--tune: must be an integer >= 1"),
    (["--hyperparams", "learning_rate=lin_x"], "learning_rate must be a positive number or lin_"),
    (["--tune", "2", "--eval-freq", "0"], "--eval-freq must be > 0"),
    (["--eval-episodes", "0"], r"--eval-episodes must be in \[1, 1,000\] .* got 0"),  # validated on nothing
    (["--eval-episodes", "1001"], r"--eval-episodes must be in \[1, 1,000\] .* got 1,001"),
])
def test_bad_training_flags_are_one_line_errors(tmp_path, capsys, flags, message):
    """In this process (a ``train.py`` process costs seconds of imports; the script itself is checked below)."""
    with pytest.raises(SystemExit) as exit_:
        train_cli.main(["--algo", "ppo", "--out", str(tmp_path), "--no-progress", *flags])
    code = exit_.value.code
    assert code != 0 and code is not None  # a message (exit status 1) or argparse's status 2
    stderr = code if isinstance(code, str) else capsys.readouterr().err  # what the interpreter prints on stderr
    err = stderr.strip().splitlines()
    assert "Traceback" not in stderr and any(__import__("re").search(message, line) for line in err), err
    assert list(tmp_path.iterdir()) == []  # refused before any folder exists


def test_train_py_refuses_a_bad_flag_in_one_line(tmp_path):
    """The script as a user runs it: argparse's exit status 2, one line on stderr, no traceback, no folder.

    (A flag refused after parsing, exit status 1, costs the process the training stack's imports: the
    in-process test above checks those messages.)
    """
    cmd = [sys.executable, str(ROOT / "train.py"), "--algo", "ppo", "--out", str(tmp_path), "--no-progress",
           "--timesteps", "-5"]
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    [line] = proc.stderr.strip().splitlines()
    assert line.startswith("lf-train: ") and "--timesteps: must be an integer >= 1" in line, line
    assert list(tmp_path.iterdir()) == []


@pytest.mark.slow
def test_tune_runs_trials_on_validation_and_resumes_from_its_journal(tmp_path):
    from agents.tuning import tune

    config = _config(tmp_path, None, timesteps=256, eval_freq=128, eval_episodes=1, checkpoint_freq=0)
    folder = tune(config, 2)
    assert (folder / "journal.log").is_file() and (folder / "best_hyperparams.yml").is_file()
    metas = [read_meta(folder / f"trial_{k}") for k in (0, 1)]
    assert all(m["best"] and m["hyperparams"]["learning_rate"] for m in metas)
    assert metas[0]["hyperparams"] != metas[1]["hyperparams"]  # sampled, not the file's
    tune(config, 1)  # a second call continues the same study
    import optuna
    from optuna.storages import JournalStorage
    from optuna.storages.journal import JournalFileBackend

    study = optuna.load_study(study_name=folder.name,
                              storage=JournalStorage(JournalFileBackend(str(folder / "journal.log"))))
    assert len(study.trials) == 3 and (folder / "trial_2").is_dir()
    assert "| 2 |" in (folder / "trials.md").read_text()
