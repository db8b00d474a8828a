"""The research scripts of experiments/ (each one's results stay under docs/results/), run for real on something small.

They are the project's experiments, not its product: slow tier (``pytest -m slow``, which .ci/run runs).
"""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from agents.loading import load_policy
from agents.runs import read_meta

ROOT = Path(__file__).resolve().parents[1]
EXPERIMENTS = ROOT / "experiments"
pytestmark = pytest.mark.slow


def _script(*args, timeout=300):
    return subprocess.run([sys.executable, *map(str, args)], cwd=ROOT, capture_output=True, text=True,
                          timeout=timeout)


def test_margins_measures_what_the_analysis_predicts(tmp_path):
    out = tmp_path / "margins.md"
    proc = _script(EXPERIMENTS / "margins.py", "--policies", "neurorobust-lp",
                   "neurorobust-lp-fixedgain", "--out", out)
    assert proc.returncode == 0, proc.stderr
    lines = out.read_text().splitlines()

    def cells(label):
        row = next(line for line in lines if line.startswith(f"| {label} |"))
        return [c.strip() for c in row.strip("|").split("|")][1:]

    fixed = []
    for cell in cells("neurorobust-lp-fixedgain"):  # "measured (analysis)"
        measured, analysis = (float(x) for x in cell.replace("(", "").replace(")", "").split())
        assert 0.8 * analysis <= measured <= 1.02 * analysis, cell  # learning erodes the bound by at most 20 %
        fixed.append(measured)
    ours = [float(c.lstrip("≥ ")) for c in cells("neurorobust-lp")]
    assert all(o >= f for o, f in zip(ours, fixed, strict=True)) and ours[2] >= 1.5 * fixed[2], (ours, fixed)
    assert "| 2 | 39 |" in out.read_text()  # 39 heldout scenarios with two steps of delay


def test_the_distillation_label_makes_the_residual_act_as_the_oracle(monkeypatch):
    """experiments/distill_oracle.py: the policy output u* it labels a state with, passed through the residual's action
    map, gives the oracle's action (where no clip binds); the student it fits scores as an SB3Policy."""
    import numpy as np

    from agents.residual import residual_action
    from envs.fields import TRUTH

    monkeypatch.syspath_prepend(str(EXPERIMENTS))
    import distill_oracle

    env, oracle = distill_oracle.environment("random", 4, 0, False)
    obs = env.reset()
    oracle.reset()
    for _ in range(50):
        wanted = distill_oracle.oracle_action(env, oracle)
        u = distill_oracle.label(env, wanted).reshape(4, 2, 2)
        free = np.abs(u).max(axis=-1) < 0.99  # no clip on the label
        applied = residual_action(env._base, env.io.to_torque(u), distill_oracle.BETA)
        np.testing.assert_allclose(applied[free], wanted[free], atol=1e-9)
        assert free.mean() > 0.5
        # the RHONN's target: the correction that puts the true lumped uncertainty ξ in place of the base's b_n
        v = distill_oracle.lumped_label(env).reshape(4, 2, 2)
        change = (residual_action(env._base, env.io.to_torque(v), distill_oracle.BETA) - env._base) \
            * env.io.limit[:, None, None] @ env.io.An.T  # the applied acceleration's change [rad/s²]
        free = (np.abs(v).max(axis=-1) < 0.99) & (np.abs(env._base).max(axis=-1) < 0.5)
        np.testing.assert_allclose(change[free], -(env.core.truth[..., TRUTH.lumped] - env.base.estimate)[free],
                                   atol=1e-6)
        obs, _, _, _ = env.step(u.reshape(-1, 2).astype(np.float32))
    x = np.random.default_rng(0).normal(size=(256, obs.shape[1]))
    student, r2 = distill_oracle.fit(x, np.tanh(x[:, :2]), seed=0, epochs=2)
    assert r2 > 0.0
    scores = distill_oracle.score(distill_oracle.as_policy(student, False))
    assert set(scores) == {"paper", "nominal"} and all(np.isfinite(v) for v in scores.values())


def test_a_distilled_student_ships_and_scores_as_it_was_validated(tmp_path, monkeypatch):
    """``distill_oracle.py --ship``: the kept iteration is the best validation one; the shipped folder loads through
    the verified path, is labelled as imitation (learned), and scores the paper scenario as recorded."""
    import json

    import numpy as np

    from common.kinds import is_learned
    from envs.scenarios import paper_scenario
    from evaluation.rollout import rollout
    from evaluation.scoring import episode_metrics
    from policies.catalog import kind_of

    monkeypatch.syspath_prepend(str(EXPERIMENTS))
    import distill_oracle

    monkeypatch.setattr(sys, "argv", ["distill_oracle.py", "--ship", "--iterations", "1", "--steps", "10",
                                      "--dest", str(tmp_path)])
    distill_oracle.main()
    folder = tmp_path / "seed0"
    meta = read_meta(folder)
    history = meta["validation"]
    best = min(history, key=lambda r: (r["failure_rate"], r["score"]))
    assert meta["kept"]["iteration"] == best["iteration"] and meta["learner"] == "dagger"
    assert kind_of(meta) == "imitation (residual) + nominal model" and is_learned(kind_of(meta))
    assert not is_learned("classical") and is_learned("RL (residual) + nominal model")
    policy = load_policy("distilled", folder)
    score = episode_metrics(rollout(policy, [paper_scenario()], [0]), 0)["score"]
    np.testing.assert_allclose(score, best["paper"], rtol=1e-6)
    with pytest.raises(SystemExit, match="already exists"):
        distill_oracle.main()
    assert json.loads((folder / "meta.json").read_text())["sha256"].keys() == {"model.zip", "vecnormalize.json"}


@pytest.mark.parametrize("argv, message", [
    (["--iterations", "-1"], "argument --iterations: must be an integer >= 0"),
    (["--steps", "0"], "argument --steps: must be an integer >= 1"),
    (["--width", "-3"], "argument --width: must be an integer >= 1"),
    (["--width", "0"], "argument --width: must be an integer >= 1"),
    (["--seed", "-1"], "argument --seed: must be an integer >= 0"),
])
def test_distill_oracle_refuses_bad_flags_in_one_line(argv, message, capsys, monkeypatch):
    monkeypatch.syspath_prepend(str(EXPERIMENTS))
    import distill_oracle

    with pytest.raises(SystemExit) as stop:
        distill_oracle.main(argv)
    err = capsys.readouterr().err.strip()
    assert stop.value.code == 2 and "\n" not in err and message in err, err


def test_distill_oracle_writes_its_rows_to_its_run_folder_not_the_committed_results(tmp_path, monkeypatch):
    monkeypatch.syspath_prepend(str(EXPERIMENTS))
    import distill_oracle

    committed = (ROOT / "docs" / "results" / "distill_oracle.json").read_bytes()
    monkeypatch.setattr(distill_oracle, "collect", lambda *a, **k: (np.ones((8, 3)), np.zeros((8, 2))))
    monkeypatch.setattr(distill_oracle, "fit", lambda x, y, seed, width: (None, 1.0))
    monkeypatch.setattr(distill_oracle, "as_policy", lambda student, lumped: None)
    monkeypatch.setattr(distill_oracle, "score", lambda policy: {"paper": 0.1, "nominal": 0.2})
    distill_oracle.main(["--iterations", "0", "--steps", "10", "--out", str(tmp_path / "run")])
    rows = __import__("json").loads((tmp_path / "run" / "distill_oracle.json").read_text())
    assert [r["iteration"] for r in next(iter(rows.values()))["rows"]] == [0]
    assert (ROOT / "docs" / "results" / "distill_oracle.json").read_bytes() == committed


@pytest.mark.parametrize("script, argv, message", [
    ("ppo_floor", ["--windows", "nope"], "argument --windows: unknown policy 'nope'"),
    ("ppo_floor", ["--episodes", "pid,nope"], "argument --episodes: unknown policy 'nope'"),
    ("ppo_floor", ["--episodes", ""], "argument --episodes: expected policy names"),
    ("ppo_floor", ["--rows", "nope"], r"argument --rows: \['nope'\] of design ppo; its rows are"),
    ("ppo_floor", ["--timesteps", "0"], "argument --timesteps: must be an integer >= 1"),
    ("residual_need", ["--episodes", "0"], "argument --episodes: must be an integer >= 1"),
    ("residual_need", ["--episodes", "-1"], "argument --episodes: must be an integer >= 1"),
    ("residual_need", ["--scale", "nan"], "argument --scale: must be a positive finite number"),
    ("residual_need", ["--scale", "-1"], "argument --scale: must be a positive finite number"),
])
def test_experiment_scripts_refuse_bad_flags_in_one_line(script, argv, message, capsys, monkeypatch):
    import importlib
    import re

    monkeypatch.syspath_prepend(str(EXPERIMENTS))
    module = importlib.import_module(script)
    with pytest.raises(SystemExit) as stop:
        module.main(argv)
    err = capsys.readouterr().err.strip()
    assert stop.value.code == 2 and "\n" not in err and re.search(message, err), err
