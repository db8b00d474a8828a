"""The compiled kernel's disk cache is keyed by every source it inlines (envs/kernel_cache.py)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from envs import kernel, kernel_cache

ROOT = Path(__file__).resolve().parents[1]


def test_the_kernels_sources_are_found_by_its_imports():
    names = {p.name for p in kernel_cache.kernel_sources()}
    assert {"kernel.py", "dynamics.py", "reference.py", "params.py"} <= names
    sensor = {p.name for p in kernel_cache.kernel_sources(ROOT / "envs" / "formation_sensor.py")}
    assert {"formation_sensor.py", "formation.py", "kernel.py", "dynamics.py"} <= sensor


def test_the_cache_folder_is_named_by_the_sources_digest():
    folder = Path(kernel.step_serial._cache._cache_path)
    assert f"kernel-{kernel_cache.source_digest(ROOT / 'envs' / 'kernel.py')}" in str(folder)


def test_an_edit_of_an_inlined_module_changes_the_digest(tmp_path):
    copy = tmp_path / "envs"
    shutil.copytree(ROOT / "envs", copy, ignore=shutil.ignore_patterns("__pycache__"))
    before = kernel_cache.source_digest(copy / "kernel.py")
    dyn = copy / "dynamics.py"
    dyn.write_text(dyn.read_text() + "\n# an edit\n")
    assert kernel_cache.source_digest(copy / "kernel.py") != before


def test_numbas_folder_setting_is_restored_after_the_block():
    from numba.core import config

    before = config.CACHE_DIR
    with kernel_cache.keyed_cache_dir():
        assert config.CACHE_DIR != before or not before
    assert config.CACHE_DIR == before


_STEP = """
import numpy as np
from envs.core import LeaderFollowerCore
from envs.scenarios import load_scenario
c = LeaderFollowerCore([load_scenario("paper").truncate(0.5)], 1)
c.reset(seeds=[0])
for _ in range(20):
    a = np.zeros(c.action.shape); a[..., 0], a[..., 1] = 0.5, -0.2  # unequal wheels: the Coriolis term acts
    c.step(a)
print(repr(float(c.state[0, 0, 0])))
"""


@pytest.mark.slow  # two compilations of the serial kernel in fresh processes: about 40 s of CPU
def test_an_edit_of_dynamics_changes_the_next_processs_results(tmp_path):
    """The old build of the kernel is not loaded after a change of envs/dynamics.py (not the kernel's own file)."""
    for package in ("envs", "common"):
        shutil.copytree(ROOT / package, tmp_path / package, ignore=shutil.ignore_patterns("__pycache__"))
    env = {**os.environ, "PYTHONPATH": str(tmp_path), "NUMBA_CACHE_DIR": ""}
    env.pop("NUMBA_CACHE_DIR")

    def run() -> float:
        out = subprocess.run([sys.executable, "-c", _STEP], cwd=tmp_path, env=env, capture_output=True, text=True,
                             check=True)
        return float(out.stdout.split()[-1])

    first = run()
    assert run() == first  # the cached build, same sources: same result
    dyn = tmp_path / "envs" / "dynamics.py"
    src = dyn.read_text()
    old = "    return c * e * (m1 * wL + m2 * wR), -c * e * (m2 * wL + m1 * wR)"
    assert old in src
    dyn.write_text(src.replace(old, "    return 2.0 * c * e * (m1 * wL + m2 * wR), -2.0 * c * e * (m2 * wL + m1 * wR)"))
    assert run() != first


def test_the_event_columns_are_named_and_match_the_plants_parameters():
    from envs.params import PARAM_NAMES

    assert kernel.EVENT_COLUMNS == len(kernel.EVENT_FIELDS)
    assert all(name in kernel.EVENT_FIELDS for name in PARAM_NAMES)
    assert kernel.EVENT_FIELDS[:2] == ("start", "end")
