"""Plug-ins run in a process of their own (issue 34, item 6): none can stop, hang, move or end the run.

Each hostile plug-in below behaves for 50 calls, then defeats what an in-process guard could do: it ignores
``SIGALRM`` and holds the GIL in a C loop, clears the timer and sleeps, calls ``os._exit(0)``, moves the
working directory, or raises ``KeyboardInterrupt``.  The run ends within the time limit, the other policy's
rows are written, and the exit status says a plug-in was stopped.
"""

import json
import os
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from controllers import plugins
from envs.scenarios import paper_scenario

ROOT = Path(__file__).resolve().parents[1]
LF_EVALUATE = str(Path(sys.executable).with_name("lf-evaluate"))

HOSTILE = textwrap.dedent('''
    import itertools, os, signal, time

    import numpy as np


    class Base:
        name, uses_ground_truth, estimate = "hostile", False, None

        def __init__(self, context, **options):
            self.calls = 0

        def reset(self, indices=None):
            pass

        def act(self, obs, truth=None):
            self.calls += 1
            if self.calls > 50:
                self.misbehave()
            return np.zeros(obs.shape[:2] + (2,))


    class GilLoop(Base):
        def misbehave(self):
            signal.signal(signal.SIGALRM, signal.SIG_IGN)
            sum(itertools.repeat(1, 10**11))  # a C loop that never releases the GIL


    class NoTimer(Base):
        def misbehave(self):
            signal.setitimer(signal.ITIMER_REAL, 0)
            time.sleep(10**6)


    class Exits(Base):
        def misbehave(self):
            os._exit(0)


    class Moves(Base):
        def misbehave(self):
            os.chdir("/")


    class Interrupts(Base):
        def misbehave(self):
            raise KeyboardInterrupt


    class NeedsK:
        name, uses_ground_truth, estimate = "needs-k", False, None

        def __init__(self, context, k):
            self.k = float(k)

        def reset(self, indices=None):
            pass

        def act(self, obs, truth=None):
            return np.zeros(obs.shape[:2] + (2,))
''')


@pytest.fixture
def folder(tmp_path):
    (tmp_path / "hostile_plugins.py").write_text(HOSTILE)
    scenario = tmp_path / "short.yaml"
    scenario.write_text(yaml.safe_dump(paper_scenario().truncate(1.0, name="short").as_dict()))
    return tmp_path


def _evaluate(folder, *args, timeout=120):
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(folder), str(ROOT)]))
    t0 = time.perf_counter()
    proc = subprocess.run([LF_EVALUATE, *args], cwd=folder, env=env, capture_output=True, text=True, timeout=timeout)
    return proc, time.perf_counter() - t0


@pytest.mark.parametrize("cls, reason", [
    pytest.param("GilLoop", r"act\(\) did not return within 3 s \(--plugin-timeout\); its process was killed",
                 marks=pytest.mark.slow),  # waits out the time limit: the slow tier
    pytest.param("NoTimer", r"act\(\) did not return within 3 s", marks=pytest.mark.slow),
    ("Exits", r"the plug-in's process ended \(exit status 0\)"),
])
def test_a_plugin_that_cannot_be_stopped_in_process_is_stopped_and_the_others_written(folder, cls, reason):
    import re

    spec = f"hostile_plugins:{cls}"
    proc, wall = _evaluate(folder, "--policy", f"pid,{spec}", "--scenario", "short.yaml", "--out", "out",
                           "--plugin-timeout", "3", "--quiet", "--figures", "none")
    assert proc.returncode == plugins.EXIT_PLUGIN_STOPPED, proc.stderr
    assert "Traceback" not in proc.stderr and f"policy '{spec}': its plug-in process was stopped" in proc.stderr
    assert wall < 60  # the limit, the interpreter's start and a 1 s episode of pid; not a hang
    records = json.loads((folder / "out" / "results.json").read_text())["records"]
    mine = [r for r in records if r["policy"] == spec]
    assert mine and all(r["failed"] and re.search(reason, r["reason"]) for r in mine), mine[0]["reason"]
    assert [r for r in records if r["policy"] == "pid" and not r["failed"]]


@pytest.mark.slow  # end to end, seconds long: the slow tier (.ci/run runs it)
def test_a_plugin_that_moves_the_working_directory_moves_only_its_own(folder):
    proc, _ = _evaluate(folder, "--policy", "pid,hostile_plugins:Moves", "--scenario", "short.yaml", "--out", "out",
                        "--quiet", "--figures", "none")
    assert proc.returncode == 0, proc.stderr
    records = json.loads((folder / "out" / "results.json").read_text())["records"]
    assert not any(r["failed"] for r in records)  # its chdir happened in its own process: nothing moved here


def test_a_plugin_raising_keyboard_interrupt_fails_its_episodes_only(folder):
    import policies
    from evaluation.rollout import rollout

    sys.path.insert(0, str(folder))
    try:
        traj = rollout(policies.make("hostile_plugins:Interrupts"), [paper_scenario().truncate(1.0)])
    finally:
        sys.path.remove(str(folder))
    assert traj.failed[0] and "KeyboardInterrupt" in traj.reason[0]


def test_options_reach_a_class_that_needs_them_on_its_first_build(folder):
    """``module:Class(k=…)`` was built once without its options first: a class that needs ``k`` failed (item 10)."""
    import policies

    sys.path.insert(0, str(folder))
    try:
        policy = policies.make("hostile_plugins:NeedsK(k=2.5)")
        assert policy.k == 2.5
        action = policy.act(np.zeros((3, 2, 8)))
        assert action.shape == (3, 2, 2)
    finally:
        sys.path.remove(str(folder))


def test_the_plugin_time_limit_is_bounded():
    with pytest.raises(ValueError, match=r"--plugin-timeout must be a number of seconds in \[0, 86400\]"):
        plugins.set_timeout(1e10)


def test_an_entry_point_into_the_standard_library_names_what_it_points_to(monkeypatch):
    """``os-system = os:system`` read "os.os-system is part of Python's standard library" (the name, not the target)."""
    from importlib import metadata

    import policies
    from policies import registry

    points = [metadata.EntryPoint("os-system", "os:system", registry.ENTRY_POINT_GROUP)]
    monkeypatch.setattr(registry, "_loaded", False)
    monkeypatch.setattr(registry, "_PROVIDERS", ())
    monkeypatch.setattr(registry.metadata, "entry_points", lambda group: points)
    try:
        registry._load_providers()
        with pytest.raises(ValueError, match=r"policy 'os-system': os\.system is part of Python's standard library"):
            policies.make("os-system")
    finally:
        registry.unregister("os-system")
