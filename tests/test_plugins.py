"""Bring-your-own controllers (module:Class and entry points), and a registry that does not depend on import order."""

import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LF_EVALUATE = str(Path(sys.executable).with_name("lf-evaluate"))


def _run(args, cwd, env_path=None, timeout=180):
    import os

    env = dict(os.environ)
    if env_path is not None:
        env["PYTHONPATH"] = os.pathsep.join(str(p) for p in env_path)
    return subprocess.run(args, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)


def test_the_documented_example_is_the_shipped_example():
    example = (ROOT / "examples" / "proportional.py").read_text()
    body = example.split('"""', 2)[2].strip()  # everything after the module docstring
    assert body in (ROOT / "docs" / "controllers.md").read_text()  # "Bring your own controller", moved from the README


@pytest.mark.slow  # end to end, seconds long: the slow tier (.ci/run runs it)
def test_a_controller_class_in_the_users_module_is_evaluated_from_another_folder(tmp_path):
    proc = _run([LF_EVALUATE, "--policy", "proportional:Proportional,nominal-fl", "--scenario", "paper", "--quiet"],
                cwd=tmp_path, env_path=[ROOT / "examples"])
    assert proc.returncode == 0, proc.stderr
    row = next(line for line in proc.stdout.splitlines() if "proportional:Proportional" in line)
    assert "user" in row and "0 %" in row


@pytest.mark.slow  # end to end, seconds long: the slow tier (.ci/run runs it)
def test_an_entry_point_registers_a_controller(tmp_path):
    (tmp_path / "myplug").mkdir()
    (tmp_path / "myplug" / "__init__.py").write_text(textwrap.dedent('''
        from proportional import Proportional

        class Stiff(Proportional):
            name = "stiff"

            def __init__(self, context, k=40.0):
                super().__init__(context, k)
    '''))
    info = tmp_path / "myplug-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: myplug\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text("[leader_follower.controllers]\nstiff = myplug:Stiff\n")
    code = "import policies; print('stiff' in policies.available(), policies.registry.kind('stiff'))"
    proc = _run([sys.executable, "-c", code], cwd=tmp_path, env_path=[tmp_path, ROOT / "examples"])
    assert proc.stdout.split() == ["True", "plugin", "(myplug)"], proc.stderr
    proc = _run([LF_EVALUATE, "--policy", "stiff", "--scenario", "paper", "--quiet"], cwd=tmp_path,
                env_path=[tmp_path, ROOT / "examples"])
    assert proc.returncode == 0 and "stiff" in proc.stdout, proc.stderr


def test_a_class_that_is_not_a_controller_is_a_one_line_error(tmp_path):
    (tmp_path / "notctl.py").write_text("class Thing:\n    def __init__(self, context):\n        pass\n")
    proc = _run([LF_EVALUATE, "--policy", "notctl:Thing", "--scenario", "paper"], cwd=tmp_path, env_path=[tmp_path])
    assert proc.returncode == 1 and "Traceback" not in proc.stderr
    assert "lacks ['name', 'uses_ground_truth', 'estimate', 'reset', 'act']" in proc.stderr


def test_the_shipped_models_are_registered_whatever_is_imported_first():
    code = ("import sys, policies; names = policies.available(); "
            "print('ppo' in names, 'ppo@seed1' in names, 'torch' in sys.modules)")
    proc = _run([sys.executable, "-c", code], cwd=ROOT)
    assert proc.stdout.split() == ["True", "True", "False"], proc.stderr  # listed without importing torch
