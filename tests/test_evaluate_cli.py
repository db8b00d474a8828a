"""lf-evaluate at its seams: one-line errors before any simulation, output folders never silently mixed."""

import contextlib
import io
import json
import re
import shutil
import subprocess
import sys
import time
import traceback
import warnings
from pathlib import Path

import pytest
import yaml

from envs.scenarios import paper_scenario
from harness import cli
from policies.catalog import PRETRAINED

ROOT = Path(__file__).resolve().parents[1]


def _scenario(tmp_path, name="short", **changes):
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(paper_scenario().truncate(0.5, name=name, **changes).as_dict()))
    return path


def _evaluate(*args):
    """``evaluate.py ARGS --quiet`` in this process, as its process would end: exit status, stdout, stderr.

    A ``SystemExit`` message is printed on stderr with status 1, an uncaught exception as its traceback and
    warnings as Python prints them (a process per call would cost a second of imports each;
    :func:`test_evaluate_py_runs_as_a_script` runs the script itself).
    """
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err), \
            warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("default")
        try:
            code = cli.main([*args, "--quiet"])
        except SystemExit as exit_:
            code = exit_.code if isinstance(exit_.code, int) else 1 if exit_.code is not None else 0
            if isinstance(exit_.code, str):
                print(exit_.code, file=sys.stderr)
        except Exception:  # noqa: BLE001 - reported as the process would report it
            traceback.print_exc()
            code = 1
        for w in caught:
            print(warnings.formatwarning(w.message, w.category, w.filename, w.lineno, w.line), file=sys.stderr)
    return subprocess.CompletedProcess(list(args), code, out.getvalue(), err.getvalue())


@pytest.mark.slow  # end to end, seconds long: the slow tier (.ci/run runs it)
def test_evaluate_py_runs_as_a_script(tmp_path):
    """The script a user runs: a bad flag is one line on stderr and exit status 1, a good run exits 0."""
    def script(*args):
        return subprocess.run([sys.executable, str(ROOT / "evaluate.py"), *args, "--quiet"], cwd=ROOT,
                              capture_output=True, text=True, timeout=120)

    _one_line_error(script("--policy", "no-such", "--scenario", str(_scenario(tmp_path))), "unknown policy 'no-such'")
    proc = script("--policy", "pid", "--scenario", str(_scenario(tmp_path)), "--out", str(tmp_path / "out"),
                  "--figures", "none")
    assert proc.returncode == 0 and "Traceback" not in proc.stderr, proc.stderr
    assert json.loads((tmp_path / "out" / "results.json").read_text())["complete"] is True


def _one_line_error(proc, pattern):
    assert proc.returncode != 0, proc.stdout
    assert "Traceback" not in proc.stderr, proc.stderr
    lines = [line for line in proc.stderr.strip().splitlines() if not line.startswith("usage:")]
    assert len(lines) == 1 and re.search(pattern, lines[0]), proc.stderr


@pytest.mark.parametrize("flags, pattern", [
    (["--seeds", "0"], "--seeds: must be an integer >= 1"),
    (["--chunk", "0"], "--chunk: must be an integer >= 1"),
    (["--followers", "-1"], "--followers: must be an integer >= 0"),
    (["--figures", "bogus"], r"--figures 'bogus'.*not among the evaluated policies"),
    (["--policy", "no-such"], "unknown policy 'no-such'"),
    (["--policy", "sac:/no/such/run"], "does not exist"),
    (["--policy", "no_such_module:Thing"], "cannot import no_such_module"),
    (["--policy", "foo:/x/y"], "expected ALGO:PATH"),
    (["--resume", "--overwrite"], "not allowed with argument"),
])
def test_bad_flags_are_one_line_errors(tmp_path, flags, pattern):
    args = ["--policy", "pid", "--scenario", str(_scenario(tmp_path))]
    if "--policy" in flags:
        args = args[2:]
    _one_line_error(_evaluate(*args, *flags), pattern)


@pytest.mark.parametrize("text, pattern", [
    ("name: x\nfollowers: [1]\n", "followers must be an integer"),
    ("name: x\nevents: [5]\n", r"events\[0\] must be a mapping"),
    ("name: x\nreference: 5\n", "reference must be a mapping"),
    ("name: x\nduration: 1.0e7\n", "10,000,000 are supported"),
    ("name: x\nmeasurement_delay: 7000\n", "not shorter than the episode"),
    ("name: x\nevents: [{start: 70, end: 80}]\n", "after the episode ends"),
])
def test_bad_scenario_files_are_one_line_errors(tmp_path, text, pattern):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    _one_line_error(_evaluate("--policy", "pid", "--scenario", str(path)), r"bad\.yaml: .*" + pattern)


def test_an_unwritable_out_fails_before_simulating(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    started = time.perf_counter()
    proc = _evaluate("--policy", "pid", "--suite", "robustness", "--out", str(blocker / "sub"))
    _one_line_error(proc, "is not writable")
    assert time.perf_counter() - started < 60  # the robustness suite would take minutes


def test_a_non_empty_out_is_refused_without_resume_or_overwrite(tmp_path):
    scen = _scenario(tmp_path)
    out = tmp_path / "out"
    assert _evaluate("--policy", "pid", "--scenario", str(scen), "--out", str(out)).returncode == 0
    (out / "figures" / "stale.png").write_bytes(b"old")
    _one_line_error(_evaluate("--policy", "dob", "--scenario", str(scen), "--out", str(out)), "is not empty")
    mine = out / "notes.txt"
    mine.write_text("keep me")
    assert _evaluate("--policy", "dob", "--scenario", str(scen), "--out", str(out), "--overwrite",
                     "--figures", "none").returncode == 0
    records = json.loads((out / "results.json").read_text())["records"]
    assert {r["policy"] for r in records} == {"dob"}  # the earlier run's records are replaced, not mixed
    assert mine.read_text() == "keep me" and (out / "figures" / "stale.png").read_bytes() == b"old"  # the user's
    assert not (out / "figures" / "scenarios").exists()  # the figures of the earlier run are removed


@pytest.mark.slow  # end to end, seconds long: the slow tier (.ci/run runs it)
def test_resume_reruns_cells_whose_scenario_changed(tmp_path):
    scen = _scenario(tmp_path, "edited")
    out = tmp_path / "out"
    assert _evaluate("--policy", "pid", "--scenario", str(scen), "--out", str(out)).returncode == 0
    first = json.loads((out / "results.json").read_text())["records"]
    _scenario(tmp_path, "edited", sensor_noise=0.0, measurement_delay=1)  # same name, other scenario
    proc = _evaluate("--policy", "pid", "--scenario", str(scen), "--out", str(out), "--resume")
    assert proc.returncode == 0 and "set aside 1 invalid cell(s) in cells/stale/: edited seed 0 (its scenario " \
        "file changed since; its new spec is run)" in proc.stdout
    records = json.loads((out / "results.json").read_text())["records"]
    assert len(records) == len(first) == 2  # leader and follower of the new scenario only
    assert {r["scenario_hash"] for r in records} != {r["scenario_hash"] for r in first}
    assert all(r["scenario_spec"]["measurement_delay"] == 1 for r in records)


def test_resume_refuses_a_results_file_of_another_shape(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "results.json").write_text("[1, 2, 3]")
    _one_line_error(_evaluate("--policy", "pid", "--scenario", str(_scenario(tmp_path)), "--out", str(out),
                              "--resume"), "is not a results file of this project")


def test_a_tampered_model_is_a_one_line_error(tmp_path):
    folder = tmp_path / "ppo"
    shutil.copytree(PRETRAINED / "ppo" / "seed0", folder)
    with open(folder / "model.zip", "ab") as f:
        f.write(b"tampered")
    _one_line_error(_evaluate("--policy", f"ppo:{folder}", "--scenario", str(_scenario(tmp_path))),
                    r"model\.zip: sha256 .* does not match")


def test_the_console_table_keeps_its_units(tmp_path, capsys):
    assert cli.main(["--policy", "pid", "--scenario", str(_scenario(tmp_path)), "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "primary score = mean tracking RMSE [rad/s] over all robots" in out  # rich would eat "[rad/s]" as markup


def test_degenerate_bootstrap_samples_raise_no_warning():
    import warnings

    from evaluation.aggregate import bootstrap_ci

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for sample in ([1.0, 1.0, 2.0], [0.5, 0.7], [0.1, 0.1, 0.1, 0.1, 0.3]):
            lo, hi = bootstrap_ci(sample)
            assert min(sample) <= lo <= hi <= max(sample)
