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


def test_tune_gains_refuses_an_untunable_controller_in_one_line(tmp_path):
    out = tmp_path / "gains.yaml"
    proc = _script(ROOT / "scripts" / "tune_gains.py", "--only", "oracle", "--out", out)
    assert proc.returncode == 2 and "declares no search space" in proc.stderr.strip().splitlines()[-1]
    assert "Traceback" not in proc.stderr and not out.exists()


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


@pytest.mark.slow
def test_margins_measures_what_the_analysis_predicts(tmp_path):
    out = tmp_path / "margins.md"
    proc = _script(ROOT / "scripts" / "margins.py", "--policies", "neurorobust-lp",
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


def test_the_distillation_label_makes_the_residual_act_as_the_oracle(monkeypatch):
    """scripts/distill_oracle.py: the policy output u* it labels a state with, passed through the residual's action
    map, gives the oracle's action (where no clip binds); the student it fits scores as an SB3Policy."""
    import numpy as np

    from agents.residual import residual_action
    from envs.fields import TRUTH

    monkeypatch.syspath_prepend(str(ROOT / "scripts"))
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

    monkeypatch.syspath_prepend(str(ROOT / "scripts"))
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
