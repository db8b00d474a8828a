"""A sweep's mistakes are refused before Ray starts, and its trials always report (issue 34, item 9 and minor).

Ray is never started here: the checks run before it, the trainable is driven through a stand-in ``ray.tune``.
"""

import json
import sys
import types
from pathlib import Path

import pytest

from agents import sweep as sweep_module
from agents.sweep import Sweep, check_results, check_trials


def _file(tmp_path: Path, text: str) -> Path:
    file = tmp_path / "s.yml"
    file.write_text("algorithms: [ppo]\ntimesteps: 64\nchunk: 64\n" + text)
    return file


@pytest.mark.parametrize("text, message", [
    ("config: {scenario: /etc/passwd}\n", r"s\.yml: ppo: .*passwd"),
    ("config: {n_envs: 100000000}\n", r"s\.yml: ppo: --n-envs 100,000,000 is more than"),
    ("config: {n_envs: 1e8}\n", r"s\.yml: ppo: --n-envs must be a positive integer"),
    ("grid: {agent: [shared, sideways]}\n", r"s\.yml: ppo agent=sideways: --agent must be one of"),
    ("config: {hyperparams: {n_steps: -4}}\n", r"s\.yml: ppo: .*n_steps"),
])
def test_a_trial_configuration_training_would_refuse_is_refused_before_ray(tmp_path, text, message, monkeypatch):
    started = []
    monkeypatch.setattr(sweep_module, "_run", lambda *a: started.append(a))
    file = _file(tmp_path, text)
    with pytest.raises(ValueError, match=message):
        sweep_module.run_sweep(file, tmp_path / "runs")
    assert not started


def test_a_valid_sweep_passes_the_checks(tmp_path):
    file = _file(tmp_path, "config: {n_envs: 2, eval_episodes: 1, hyperparams: {n_steps: 64, batch_size: 64}}\n")
    check_trials(Sweep.load(file), file, tmp_path)


def test_duplicate_seeds_are_refused(tmp_path):
    with pytest.raises(ValueError, match=r"seeds \[0\] are listed more than once"):
        Sweep.load(_file(tmp_path, "seeds: [0, 0]\n"))


class _Results(list):
    def __init__(self, n, errors):
        super().__init__(range(n))
        self.errors = errors


def test_a_sweep_whose_every_trial_failed_fails():
    assert check_results(_Results(2, []), "ppo") is None
    assert "1 of 2 trials of experiment ppo failed" in check_results(_Results(2, [RuntimeError("x\nboom")]), "ppo")
    with pytest.raises(ValueError, match="every trial of experiment ppo failed .2 of 2.; the first: boom"):
        check_results(_Results(2, [RuntimeError("x\nboom"), RuntimeError("y")]), "ppo")


def test_a_finished_run_reports_its_last_validation_instead_of_returning_silently(tmp_path, monkeypatch):
    """After ``<sweep>/tune`` is removed (as a refusal advises), a restored trial finds its run done: it reports."""
    reported = []
    fake_tune = types.SimpleNamespace(
        get_checkpoint=lambda: None,
        report=lambda metrics, checkpoint=None: reported.append(metrics),
        Checkpoint=types.SimpleNamespace(from_directory=lambda folder: folder))
    monkeypatch.setitem(sys.modules, "ray", types.SimpleNamespace(tune=fake_tune))
    monkeypatch.setitem(sys.modules, "ray.tune", fake_tune)
    root = tmp_path / "sweep"
    run = root / "ppo" / "all" / "default" / "seed0"
    run.mkdir(parents=True)
    from agents.runs import write_meta

    write_meta(run, {"algo": "ppo", "status": "done", "steps_done": 128})
    (run / "validation.json").write_text(json.dumps([{"timesteps": 64, "score": 0.5, "failure_rate": 0.0},
                                                     {"timesteps": 128, "score": 0.25, "failure_rate": 0.0}]))
    config = {"algo": "ppo", "seed": 0, "sweep": {"seeds": [0], "config": {}, "root": str(root), "timesteps": 128,
                                                  "chunk": 64, "file": "s.yml", "combination": {}}}
    sweep_module._trainable(config)
    assert reported == [{"score": 0.25, "failure_rate": 0.0, "steps": 128}]
