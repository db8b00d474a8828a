"""Issue 18, the training / model-file / sweep / Ray side: hostile inputs give one line, never a traceback.

Numbered as the issue: 5 (Tune's pickles verified before a sweep resumes), 7 (sweep names and ``--study``
stay inside ``--out``), 9 (slots, buffers and networks counted before they are allocated), 10 (files
and zips size-capped before they are read or inflated), 11 (an unreachable Ray fails in seconds), and
the one-line list (meta.json, policy_kwargs, sweep files, Optuna journals, ``--resume`` conflicts).
"""

from __future__ import annotations

import hashlib
import json
import re
import shutil
import subprocess
import sys
import time
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
import yaml

from common.io import PATH_COMPONENT_MAX, path_component
from policies.catalog import PRETRAINED

ROOT = Path(__file__).resolve().parents[1]


def _copy_run(tmp_path: Path, name: str = "run", status: str = "done", **edits: Any) -> Path:
    """A copy of a shipped seed folder as a run folder, its meta.json edited (``None`` removes a key)."""
    folder = tmp_path / name
    shutil.copytree(PRETRAINED / "ppo" / "seed0", folder)
    meta = json.loads((folder / "meta.json").read_text())
    meta["status"] = status
    for key, value in edits.items():
        if value is None:
            meta.pop(key, None)
        else:
            meta[key] = value
    (folder / "meta.json").write_text(json.dumps(meta))
    return folder


def _scenario(tmp_path: Path) -> Path:
    from envs.scenarios import paper_scenario

    path = tmp_path / "short.yaml"
    path.write_text(yaml.safe_dump(paper_scenario().truncate(0.2, name="short").as_dict()))
    return path


def _cli(main: Callable[[list[str]], int], argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str]:
    """(exit status, stderr) of an in-process CLI ``main``: a user mistake is SystemExit, never an exception."""
    try:
        code = main(argv)
    except SystemExit as stop:
        if isinstance(stop.code, str):  # SystemExit("lf-train: …") prints the line and exits 1
            print(stop.code, file=sys.stderr)
            code = 1
        else:
            code = int(stop.code or 0)
    return code, capsys.readouterr().err


def _assert_one_line(code: int, err: str, pattern: str) -> None:
    assert code in (1, 2), (code, err)
    assert "Traceback" not in err, err
    lines = [line for line in err.strip().splitlines() if not line.startswith("usage:")]
    assert len(lines) == 1 and re.search(pattern, lines[0]), err


# -- common.io.path_component (item 7's one helper) -----------------------------------------------------------

@pytest.mark.parametrize("bad", ["", ".", "..", "a/b", "../../escaped", "a\\b", "a\x00b",
                                 "x" * (PATH_COMPONENT_MAX + 1)])
def test_path_component_refuses(bad: str) -> None:
    with pytest.raises(ValueError, match="sweep name"):
        path_component(bad, "sweep name")


@pytest.mark.parametrize("good", ["ppo", "pid+ppo", "my sweep.v2", "x" * PATH_COMPONENT_MAX])
def test_path_component_accepts(good: str) -> None:
    assert path_component(good, "study") == good


# -- the one-line list: lf-train --------------------------------------------------------------------------------

def _sweep(tmp_path: Path, text: str) -> list[str]:
    path = tmp_path / "s.yml"
    path.write_text("timesteps: 64\nchunk: 64\n" + text)
    return ["--sweep", str(path), "--out", str(tmp_path / "runs")]


def _journal(tmp_path: Path) -> list[str]:
    study = tmp_path / "runs" / "study"
    study.mkdir(parents=True)
    (study / "journal.log").write_text('{"op_code": 0, "worker_id": "w", "study_name": "study", "directions": [1]}\n'
                                       '{"op_code": 99, "worker_id": "w"}\n')
    return ["--algo", "ppo", "--tune", "1", "--study", "study", "--out", str(tmp_path / "runs")]


def _file(tmp_path: Path) -> Path:
    (tmp_path / "afile").write_text("x")
    return tmp_path / "afile"


_TRAIN_CASES: dict[str, tuple[Callable[[Path], list[str]], str]] = {
    "n-envs 1e8": (lambda t: ["--algo", "ppo", "--n-envs", "100000000"], r"--n-envs 100,000,000 is more than"),
    "net_arch [100000, 100000]": (lambda t: ["--hyperparams", "policy_kwargs={net_arch: [100000, 100000]}"],
                                  r"policy_kwargs: net_arch .* holds 10,00\d,\d+,\d+ weights"),
    "net_arch [1e5, 1e5]": (lambda t: ["--hyperparams", "policy_kwargs={net_arch: [1e5, 1e5]}"],
                            r"policy_kwargs: net_arch must be a list of positive integer"),
    "net_arch [-1]": (lambda t: ["--hyperparams", "policy_kwargs={net_arch: [-1]}"], r"net_arch must be"),
    "activation_fn": (lambda t: ["--hyperparams", "policy_kwargs={activation_fn: nn.Tanh}"],
                      r"policy_kwargs: activation_fn must be one of tanh"),
    "policy_kwargs unknown key": (lambda t: ["--hyperparams", "policy_kwargs={colour: 1}"],
                                  r"policy_kwargs: unknown .*\['colour'\]"),
    "--out FILE": (lambda t: ["--algo", "ppo", "--out", str(_file(t))], r"--out .*afile is a file"),
    "--resume RUN --name other": (lambda t: ["--resume", str(_copy_run(t, status="training")), "--name", "other"],
                                  r"--name other conflicts with --resume"),
    "run meta.json unknown key": (lambda t: ["--resume", str(_copy_run(t, status="training", colour=1))],
                                  r"run/meta\.json: unknown key\(s\) \['colour'\]"),
    "run meta.json sha256 string": (lambda t: ["--resume", str(_copy_run(t, status="training", sha256="abc"))],
                                    r"run/meta\.json: sha256 must be an object"),
    "run meta.json swapped algo": (lambda t: ["--resume", str(_copy_run(t, status="training", algo="sac"))],
                                   r"run/meta\.json: algo 'sac' disagrees with its config's 'ppo'"),
    "run meta.json hyperparams list": (lambda t: ["--resume", str(_copy_run(t, status="training", hyperparams=[1]))],
                                       r"run/meta\.json: hyperparams must be an object"),
    "sweep algorithms: 5": (lambda t: _sweep(t, "algorithms: 5\n"), r"s\.yml: algorithms must be a list"),
    "sweep seeds: 3": (lambda t: _sweep(t, "algorithms: [ppo]\nseeds: 3\n"), r"s\.yml: seeds must be a non-empty"),
    "sweep config: [1]": (lambda t: _sweep(t, "algorithms: [ppo]\nconfig: [1]\n"), r"s\.yml: config must be a mapping"),
    "sweep name ../..": (lambda t: _sweep(t, "algorithms: [ppo]\nname: ../../escaped_sweep\n"),
                         r"s\.yml: name '\.\./\.\./escaped_sweep' must be a plain folder name"),
    "--study ../x": (lambda t: ["--algo", "ppo", "--tune", "1", "--study", "../x"],
                     r"--study '\.\./x' must be a plain folder name"),
    "optuna journal bad ops": (_journal, r"journal\.log is not a readable Optuna journal"),
}


@pytest.mark.parametrize("case", list(_TRAIN_CASES))
def test_training_mistakes_are_one_line(case: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from agents.train_cli import main

    build, pattern = _TRAIN_CASES[case]
    argv = build(tmp_path)
    if "--out" not in argv and "--resume" not in argv:
        argv += ["--out", str(tmp_path / "runs")]
    before = sorted(p for p in tmp_path.rglob("*"))
    code, err = _cli(main, [*argv, "--no-progress", "--no-tensorboard"], capsys)
    _assert_one_line(code, err, pattern)
    assert sorted(p for p in tmp_path.rglob("*")) == before  # refused before anything was written
    assert not (tmp_path.parent / "escaped_sweep").exists() and not (tmp_path.parent / "x").exists()


# -- the one-line list: lf-evaluate over edited run folders -----------------------------------------------------

def _bare_zip(tmp_path: Path) -> str:
    (tmp_path / "bare").mkdir()
    shutil.copy(PRETRAINED / "ppo" / "seed0" / "model.zip", tmp_path / "bare" / "ppo.zip")
    return f"sac:{tmp_path / 'bare' / 'ppo.zip'}"


_EVAL_CASES: dict[str, tuple[Callable[[Path], str], str]] = {
    "sha256 a list": (lambda t: f"ppo:{_copy_run(t, sha256=[1])}", r"run/meta\.json: sha256 must be an object"),
    "sha256 an int": (lambda t: f"ppo:{_copy_run(t, sha256=5)}", r"run/meta\.json: sha256 must be an object"),
    "sha256 entry not hex": (lambda t: f"ppo:{_copy_run(t, sha256={'model.zip': 5})}",
                             r"run/meta\.json: sha256\['model\.zip'\] must be 64 lowercase hex"),
    "hyperparams a list": (lambda t: f"ppo:{_copy_run(t, hyperparams=[1])}",
                           r"run/meta\.json: hyperparams must be an object"),
    "unknown key": (lambda t: f"ppo:{_copy_run(t, colour=1)}", r"run/meta\.json: unknown key\(s\) \['colour'\]"),
    "policy_file outside": (lambda t: f"ppo:{_copy_run(t, policy_file='../outside/model.zip')}",
                            r"run/meta\.json: policy_file '\.\./outside/model\.zip' must be a path inside"),
    "policy_file absolute": (lambda t: f"ppo:{_copy_run(t, policy_file='/etc/passwd')}",
                             r"policy_file '/etc/passwd' must be a path inside"),
    "swapped algo": (lambda t: f"sac:{_copy_run(t)}", r"trained with 'ppo' \(meta\.json\), not 'sac'"),
    "sac:ppo.zip unverified": (_bare_zip, r"ppo\.zip: cannot load it as a sac model"),
}


@pytest.mark.parametrize("case", list(_EVAL_CASES))
def test_edited_run_folders_are_one_line(case: str, tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                         monkeypatch: pytest.MonkeyPatch) -> None:
    from harness.cli import main

    build, pattern = _EVAL_CASES[case]
    (tmp_path / "outside").mkdir()
    shutil.copy(PRETRAINED / "ppo" / "seed0" / "model.zip", tmp_path / "outside" / "model.zip")
    argv = ["--policy", build(tmp_path), "--scenario", str(_scenario(tmp_path)), "--out", str(tmp_path / "o"),
            "--quiet", "--figures", "none"]  # no flag: loading runs no code, whatever the folder
    code, err = _cli(main, argv, capsys)
    _assert_one_line(code, err, pattern)


_SHIPPED = """
import json, sys
from pathlib import Path
import policies.catalog as catalog
catalog.PRETRAINED = Path(sys.argv[1])
from harness.cli import main
out = {}
for policy in ("pid", "ppo", "pid+ppo"):
    try:
        out[policy] = main(["--policy", policy, "--scenario", sys.argv[2], "--out", sys.argv[3] + policy, "--quiet",
                            "--figures", "none"])
    except SystemExit as stop:
        out[policy] = str(stop.code)
print(json.dumps(out))
"""


@pytest.mark.slow  # end to end, seconds long: the slow tier (.ci/run runs it)
def test_a_broken_shipped_meta_json_breaks_only_its_own_policy(tmp_path: Path) -> None:
    """A shipped meta.json of ``[]`` once broke even ``--policy pid``; a broken one must name its file."""
    shipped = tmp_path / "pretrained"
    shutil.copytree(PRETRAINED, shipped)
    (shipped / "ppo" / "seed1" / "meta.json").write_text("[]")
    (shipped / "pid+ppo" / "seed0" / "meta.json").write_text("{")
    proc = subprocess.run([sys.executable, "-c", _SHIPPED, str(shipped), str(_scenario(tmp_path)),
                           str(tmp_path / "o_")], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert "Traceback" not in proc.stderr and proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert out["pid"] == 0
    assert re.fullmatch(r"lf-evaluate: .*ppo/seed1/meta\.json must hold a JSON object, got list", out["ppo"]), out
    assert re.fullmatch(r"lf-evaluate: .*pid\+ppo/seed0/meta\.json is not valid JSON .*", out["pid+ppo"]), out


# -- 9: sizes counted before anything is allocated ---------------------------------------------------------------

def test_slots_buffers_and_networks_are_counted_before_allocation() -> None:
    from agents.hyperparameters import MAX_PARAMETERS, check_policy_kwargs, network_parameters
    from agents.training import check_sizes

    check_sizes("ppo", 4, 3, {"n_steps": 256})  # the usual sizes pass
    with pytest.raises(ValueError, match=r"50,000 episodes × 3 learning robots = 150,000 learning slots"):
        check_sizes("ppo", 50_000, 3, {})
    with pytest.raises(ValueError, match=r"replay buffer \(buffer_size = 1,000,000,000 rows\) would take about"):
        check_sizes("sac", 4, 3, {"buffer_size": 10**9})
    with pytest.raises(ValueError, match=r"rollout buffer \(n_steps × slots = 800,000,000 rows\)"):
        check_sizes("ppo", 10_000, 10, {"n_steps": 8000})
    assert network_parameters([64, 64]) == 65 * 64 + 65 * 64 + 65 * 2
    check_policy_kwargs("ppo", {"net_arch": [2048, 2048], "activation_fn": "tanh"})
    with pytest.raises(ValueError, match=f"more than the {MAX_PARAMETERS:,} allowed"):
        check_policy_kwargs("sac", {"net_arch": {"pi": [64], "qf": [5000, 5000]}})
    with pytest.raises(ValueError, match="lstm_hidden_size must be a positive integer"):
        check_policy_kwargs("recurrentppo", {"lstm_hidden_size": 0.5})


def test_a_huge_n_envs_is_refused_at_once(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from agents.train_cli import main

    start = time.perf_counter()
    code, err = _cli(main, ["--algo", "ppo", "--n-envs", "100000000", "--out", str(tmp_path), "--no-progress"], capsys)
    _assert_one_line(code, err, "100,000,000")
    assert time.perf_counter() - start < 10  # it hung before


def test_a_named_activation_trains(tmp_path: Path) -> None:
    """``activation_fn: relu`` reaches SB3 as torch.nn.ReLU (a string used to crash inside SB3)."""
    import torch

    from agents.training import TrainConfig, train

    run = train(TrainConfig(algo="ppo", timesteps=64, n_envs=1, out=tmp_path, name="relu", eval_freq=0,
                            checkpoint_freq=0, progress_bar=False, tensorboard=False,
                            hyperparams={"n_steps": 64, "batch_size": 64, "n_epochs": 1,
                                         "policy_kwargs": {"net_arch": [8], "activation_fn": "relu"}}))
    meta = json.loads((run / "meta.json").read_text())
    assert meta["hyperparams"]["policy_kwargs"]["activation_fn"] == "relu"  # recorded by name
    from agents.loading import load_policy

    policy = load_policy("relu", run)
    assert any(isinstance(m, torch.nn.ReLU) for m in policy.model.policy.modules())


# -- 10: files capped before they are read whole, zips before they are inflated -------------------------------------

def test_a_huge_sparse_model_is_refused_before_it_is_read(tmp_path: Path) -> None:
    from agents.loading import load_policy
    from agents.runs import MAX_FILE_BYTES

    folder = _copy_run(tmp_path)
    with open(folder / "model.zip", "r+b") as f:
        f.truncate(MAX_FILE_BYTES + 1)  # sparse: no disk, 4 GiB of zeros to anyone who reads it
    start = time.perf_counter()
    with pytest.raises(ValueError, match=r"model\.zip is 4,294,967,297 bytes, more than the 4,294,967,296 allowed"):
        load_policy("big", folder)
    assert time.perf_counter() - start < 2


def test_a_zip_bomb_with_a_matching_hash_is_refused_before_it_is_inflated(tmp_path: Path,
                                                                           monkeypatch: pytest.MonkeyPatch) -> None:
    import agents.runs
    from agents.loading import load_policy

    folder = _copy_run(tmp_path)
    with zipfile.ZipFile(folder / "model.zip", "a", compression=zipfile.ZIP_DEFLATED) as archive:
        archive.writestr("padding", b"\0" * 2**20)  # 1 MiB that deflates to 1 kB: a bomb in miniature
    meta = json.loads((folder / "meta.json").read_text())
    meta["sha256"]["model.zip"] = hashlib.sha256((folder / "model.zip").read_bytes()).hexdigest()
    (folder / "meta.json").write_text(json.dumps(meta))
    assert (folder / "model.zip").stat().st_size < 2**20 // 2
    monkeypatch.setattr(agents.runs, "MAX_UNZIPPED_BYTES", 2**20)
    with pytest.raises(ValueError, match=r"model\.zip inflates to 1,2\d\d,\d\d\d bytes, more than the 1,048,576"):
        load_policy("bomb", folder)
    monkeypatch.setattr(agents.runs, "MAX_UNZIPPED_BYTES", 2**21)
    assert load_policy("bomb", folder) is not None  # under the cap the same file loads


def test_hashes_are_streamed_and_meta_json_is_capped(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import agents.runs
    from agents.runs import read_meta, sha256

    path = tmp_path / "f"
    path.write_bytes(b"abc" * 10**6)
    assert sha256(path) == hashlib.sha256(b"abc" * 10**6).hexdigest()
    folder = _copy_run(tmp_path)
    monkeypatch.setattr(agents.runs, "MAX_META_BYTES", 100)
    with pytest.raises(ValueError, match=r"meta\.json is [\d,]+ bytes, more than the 100 allowed for a meta\.json"):
        read_meta(folder)
    monkeypatch.undo()
    (folder / "meta.json").write_text('{"algo": "ppo", "algo": "sac"}')
    with pytest.raises(ValueError, match=r"meta\.json is not valid JSON .*duplicate key 'algo'"):
        read_meta(folder)
    (folder / "meta.json").write_text("[" * 100_000 + "]" * 100_000)
    with pytest.raises(ValueError, match=r"meta\.json is not valid JSON \(RecursionError"):
        read_meta(folder)


# -- 11: an unreachable Ray fails in seconds ---------------------------------------------------------------------

def test_an_unreachable_ray_address_fails_fast(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("ray")
    from agents.train_cli import main
    from common.ray_session import ray_session

    start = time.perf_counter()
    with pytest.raises(ValueError, match=r"--ray 127\.0\.0\.1:1: no Ray cluster answers there within 5 s"):
        with ray_session("127.0.0.1:1"):
            pass
    with pytest.raises(ValueError, match=r"--ray nonsense: expected local, auto, HOST:PORT"):
        with ray_session("nonsense"):
            pass
    sweep = _sweep(tmp_path, "algorithms: [ppo]\n")
    code, err = _cli(main, [*sweep, "--ray", "ray://127.0.0.1:1"], capsys)
    _assert_one_line(code, err, r"--sweep ray://127\.0\.0\.1:1: no Ray cluster answers there")
    assert time.perf_counter() - start < 30  # Ray itself retried for more than 500 s
    assert not (tmp_path / "runs").exists()


# -- 7: sweep folders stay inside --out ---------------------------------------------------------------------------

@pytest.mark.parametrize(("text", "pattern"), [
    ("name: ../../escaped_sweep\n", r"name '\.\./\.\./escaped_sweep' must be a plain folder name"),
    ("name: ..\n", r"name '\.\.' must be a plain folder name"),
    ("grid: {scenario: [../../../escaped]}\n", r"grid combination .* must be a plain folder name"),
    ("grid: {scenario: [a, b], seed_x: [1]}\n", r"grid: unknown"),
    (f"grid: {{eval_episodes: {list(range(40))}, n_envs: {list(range(1, 40))}}}\n", r"grid has 1,560 combinations"),
])
def test_sweep_names_never_leave_out(tmp_path: Path, text: str, pattern: str) -> None:
    from agents.sweep import run_sweep

    file = tmp_path / "deep" / "er" / "s.yml"
    file.parent.mkdir(parents=True)
    file.write_text("algorithms: [ppo]\ntimesteps: 64\nchunk: 64\n" + text)
    with pytest.raises(ValueError, match=pattern):
        run_sweep(file, tmp_path / "deep" / "er" / "runs")
    assert sorted(p.name for p in tmp_path.rglob("*")) == ["deep", "er", "s.yml"]


# -- 5: Ray Tune's pickles are verified before a sweep resumes ---------------------------------------------------

class _Payload:
    """A pickle that, when loaded, creates a marker file (what a planted pickle could do with any code)."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self) -> tuple[Any, ...]:
        return (Path.touch, (Path(self.marker),))


def _fake_sweep(tmp_path: Path) -> tuple[Path, Path]:
    """A sweep file and a sweep folder holding (stand-in) Tune state, hashed as the driver records it."""
    import pickle

    from agents import tune_state

    file = tmp_path / "small.yml"
    file.write_text("name: small\nalgorithms: [ppo]\ntimesteps: 64\nchunk: 64\n")
    root = tmp_path / "runs" / "small"
    experiment = root / "tune" / "ppo"
    (experiment / "trial_1" / "checkpoint_000000" / "run").mkdir(parents=True)
    (experiment / "tuner.pkl").write_bytes(pickle.dumps({"tuner": 1}))
    (experiment / "experiment_state-2026.json").write_text("{}")
    (experiment / "trial_1" / "checkpoint_000000" / "run" / "meta.json").write_text("{}")
    (experiment / "trial_1" / "result.json").write_text("{}")
    tune_state.record(root)
    (experiment / "trial_1" / "result.json").write_text('{"appended": 1}')  # a log Tune never unpickles
    return file, root


@pytest.mark.parametrize("tamper", ["tuner.pkl replaced", "searcher state planted", "checkpoint meta edited",
                                    "manifest removed"])
def test_a_sweep_whose_tune_state_changed_is_not_resumed(tmp_path: Path, tamper: str,
                                                         capsys: pytest.CaptureFixture[str]) -> None:
    import pickle

    from agents.sweep import run_sweep
    from agents.train_cli import main
    from agents.tune_state import verify

    file, root = _fake_sweep(tmp_path)
    verify(root)  # as recorded: accepted
    marker = tmp_path / "pwned"
    experiment = root / "tune" / "ppo"
    pattern = {"tuner.pkl replaced": r"tuner\.pkl: sha256 does not match",
               "searcher state planted": r"searcher-state-x\.pkl: no sha256 is recorded",
               "checkpoint meta edited": r"run/meta\.json: sha256 does not match",
               "manifest removed": r"holds Ray Tune state but .*tune_sha256\.json is missing"}[tamper]
    if tamper == "tuner.pkl replaced":
        (experiment / "tuner.pkl").write_bytes(pickle.dumps(_Payload(marker)))
    elif tamper == "searcher state planted":
        (experiment / "searcher-state-x.pkl").write_bytes(pickle.dumps(_Payload(marker)))
    elif tamper == "checkpoint meta edited":
        (experiment / "trial_1" / "checkpoint_000000" / "run" / "meta.json").write_text('{"sha256": {}}')
    else:
        (root / "tune_sha256.json").unlink()
    with pytest.raises(ValueError, match=pattern):
        run_sweep(file, resume=root)
    code, err = _cli(main, ["--sweep", str(file), "--resume", str(root)], capsys)
    _assert_one_line(code, err, pattern)
    assert not marker.exists()


@pytest.mark.parametrize("link", ["tuner.pkl", "the experiment folder", "a checkpoint folder", "tune itself"])
def test_a_symlink_in_the_tune_state_refuses_the_resume(tmp_path: Path, link: str,
                                                         capsys: pytest.CaptureFixture[str]) -> None:
    """A link to a payload elsewhere (file or folder) is refused before Tune could read it (issue 34, item 1)."""
    import pickle

    from agents.sweep import run_sweep
    from agents.train_cli import main

    file, root = _fake_sweep(tmp_path)
    marker = tmp_path / "pwned"
    elsewhere = tmp_path / "elsewhere"
    experiment = root / "tune" / "ppo"
    target = {"tuner.pkl": experiment / "tuner.pkl", "the experiment folder": experiment,
              "a checkpoint folder": experiment / "trial_1" / "checkpoint_000000", "tune itself": root / "tune"}[link]
    shutil.move(target, elsewhere)
    if elsewhere.is_dir():
        (elsewhere / "searcher-state-x.pkl").write_bytes(pickle.dumps(_Payload(marker)))
    else:
        elsewhere.write_bytes(pickle.dumps(_Payload(marker)))
    target.symlink_to(elsewhere, target_is_directory=elsewhere.is_dir())
    pattern = rf"{target.name} is a symbolic link; Ray Tune would read what it points to"
    with pytest.raises(ValueError, match=pattern):
        run_sweep(file, resume=root)
    code, err = _cli(main, ["--sweep", str(file), "--resume", str(root)], capsys)
    _assert_one_line(code, err, pattern)
    assert not marker.exists()


@pytest.mark.slow
def test_a_real_sweep_resumes_verified_and_refuses_a_planted_tuner_pkl(tmp_path: Path) -> None:
    """End to end on Ray Tune: the recorded state lets a finished sweep resume; a payload in tuner.pkl does not run."""
    import pickle

    ray = pytest.importorskip("ray")
    pytest.importorskip("ray.tune")
    from agents.sweep import run_sweep
    from agents.tune_state import MANIFEST, verify

    file = tmp_path / "small.yml"
    file.write_text("name: small\nalgorithms: [ppo]\nseeds: [0]\ntimesteps: 64\nchunk: 64\n"
                    "config: {n_envs: 1, eval_episodes: 1, hyperparams: {n_steps: 64, batch_size: 64, n_epochs: 1}}\n")
    ray.init(num_cpus=1, include_dashboard=False, log_to_driver=False)
    try:
        root = run_sweep(file, tmp_path / "runs")
        recorded = json.loads((root / MANIFEST).read_text())["sha256"]
        assert "tune/ppo/tuner.pkl" in recorded and any("experiment_state" in k for k in recorded)
        assert any("/checkpoint_" in k for k in recorded)
        verify(root)
        assert run_sweep(file, resume=root) == root  # a finished sweep, verified, restores and has nothing to do
        marker = tmp_path / "pwned"
        (root / "tune" / "ppo" / "tuner.pkl").write_bytes(pickle.dumps(_Payload(marker)))
        with pytest.raises(ValueError, match=r"tuner\.pkl: sha256 does not match"):
            run_sweep(file, resume=root)
        assert not marker.exists()
    finally:
        ray.shutdown()
