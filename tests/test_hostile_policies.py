"""Policies under a hostile user (issue 18, items 6, 7, 8, 12): aliases, names that become paths, plug-ins that
misbehave (refused before anything is simulated, or scored failed while the other policies finish), plug-ins that
hang (a time limit), seed folders of mixed configurations, formation policies on wheel-speed scenarios."""

import functools
import json
import re
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

import controllers
import policies
from common.io import path_component
from controllers import plugins
from envs.scenarios import load_scenario, paper_scenario
from evaluation.rollout import rollout
from evaluation.suites import Suite, SuiteEntry
from harness import cli
from harness.runner import RunConfig, Runner
from policies import registry
from policies.catalog import PRETRAINED
from policies.checks import check_policies

ROOT = Path(__file__).resolve().parents[1]
SHORT = paper_scenario().truncate(0.5, name="short")


class Plain:
    """A well-behaved plug-in: zero torque."""

    name = "plain"
    uses_ground_truth = False
    estimate = None

    def __init__(self, context, **options):
        self.context, self.calls = context, 0

    def reset(self, indices=None):
        self.calls = 0

    def act(self, obs, truth=None):
        self.calls += 1
        return np.zeros(obs.shape[:2] + (2,))


class Flat(Plain):
    def act(self, obs, truth=None):
        return np.zeros(2)


class Scalar(Plain):
    def act(self, obs, truth=None):
        return 0.0


class Nothing(Plain):
    def act(self, obs, truth=None):
        return None


class Huge(Plain):
    def act(self, obs, truth=None):
        return np.zeros((1000, 1000, 2))


class NotANumber(Plain):
    def act(self, obs, truth=None):
        return np.full(obs.shape[:2] + (2,), np.nan)


class InitRaises(Plain):
    def __init__(self, context, **options):
        raise RuntimeError("boom in __init__")


class ResetRaises(Plain):
    def reset(self, indices=None):
        raise RuntimeError("boom in reset")


class BadEstimate(Plain):
    def act(self, obs, truth=None):
        self.estimate = np.zeros(3)
        return super().act(obs, truth)


class Late(Plain):
    """Behaves for 10 steps, then fails as ``how`` says."""

    how = "raise"

    def act(self, obs, truth=None):
        action = super().act(obs, truth)
        if self.calls <= 10:
            return action
        if self.how == "raise":
            raise RuntimeError("late boom")
        if self.how == "shape":
            return np.zeros(2)
        if self.how == "exit":
            sys.exit(3)
        self.estimate = "not an array"
        return action


class Sleeper(Plain):
    def act(self, obs, truth=None):
        if self.calls >= 3:
            time.sleep(1e6)
        return super().act(obs, truth)


class Stubborn(Plain):
    def act(self, obs, truth=None):
        try:
            time.sleep(1e6)
        except Exception:  # a "robust" plug-in: the time limit is not an Exception it could swallow here
            time.sleep(1e6)


class SlowInit(Plain):
    def __init__(self, context, **options):
        time.sleep(1e6)


@pytest.fixture
def plugin():
    """Register classes of this module as plug-ins (what module:Class and entry points give), removed after."""
    names = []

    def add(cls, name=None, **attrs):
        if attrs:
            cls = type(cls.__name__, (cls,), attrs)
        name = name or f"test-hostile-{cls.__name__.lower()}-{len(names)}"
        registry.register(name, functools.partial(registry.construct, name, cls), kind="user", plugin=True)
        names.append(name)
        return name

    yield add
    for name in names:
        registry.unregister(name)


@pytest.fixture
def timeout():
    """Set the plug-in time limit for one test and restore it."""
    before = plugins.TIMEOUT_S
    yield plugins.set_timeout
    plugins.TIMEOUT_S = before


def _suite(*scenarios):
    return Suite("t", 0, "test", tuple(SuiteEntry(s) for s in scenarios or (SHORT,)))


# Item 6: an alias beside its target is one row.

def test_an_alias_beside_its_target_is_one_row():
    assert cli.resolve_policies("neurorobust-paper,neurorobust") == ["neurorobust"]
    assert cli.resolve_policies("neurorobust,pid,neurorobust-paper") == ["neurorobust", "pid"]
    assert cli.resolve_policies("formation:neurorobust-paper,formation:neurorobust") == ["formation:neurorobust"]


# Item 7: names that become paths.

HOSTILE_NAMES = ["ppo:../../../../elsewhere/run", "../../../escape", "..", ".", "", "a/b", "a\\b", "x\0y", "x" * 300,
                 "proportional:Proportional", "proportional:proportional", "my_ctl", "formation:my_ctl", "a.", "CON"]


def test_every_policy_name_gets_its_own_safe_folder():
    folders = [registry.folder_name(n) for n in HOSTILE_NAMES + policies.available()]
    for folder in folders:
        assert path_component(folder, "figure folder") == folder and folder not in (".", "..")
    assert len({f.lower() for f in folders}) == len(folders)  # distinct, also on a case-blind disk
    assert registry.folder_name("formation:neurorobust") == "formation_neurorobust"  # the README's figure paths
    assert registry.folder_name("neurorobust") == "neurorobust"


def test_figures_of_a_policy_named_like_a_path_stay_inside_out(tmp_path, monkeypatch):
    from evaluation import figures  # the runner draws through evaluation.episode_figures and harness.results

    def draw(traj, b, folder, title):
        (folder / "fig3.png").write_bytes(b"png")
        return [folder / "fig3.png"]

    monkeypatch.setattr(figures, "paper_figures", draw)
    for plot in ("leaderboard_dots", "performance_profiles"):  # not what this test is about
        monkeypatch.setattr(figures, plot, lambda *args: [], raising=False)
    name = "../../../escape"
    registry.register(name, lambda context=None, **o: controllers.make("pid", context, **o), kind="test")
    try:
        out = tmp_path / "deep" / "er" / "out"
        Runner(RunConfig([name], [_suite()], out=out, figures_for=[name])).run()
    finally:
        registry.unregister(name)
    drawn = out / "figures" / "t" / registry.folder_name(name) / "fig3.png"  # drawn apart, installed there
    assert drawn.read_bytes() == b"png" and drawn.resolve().parent.parent == (out / "figures" / "t").resolve()
    assert [p.name for p in tmp_path.rglob("fig3.png")] == ["fig3.png"] and not list(tmp_path.rglob("escape"))


def test_an_entry_point_with_an_unsafe_name_is_refused(monkeypatch, capsys):
    from importlib import metadata

    points = [metadata.EntryPoint(n, "tests.test_hostile_policies:Plain", registry.ENTRY_POINT_GROUP)
              for n in ("../../../escape", "fine-plugin")]
    monkeypatch.setattr(registry, "_loaded", False)
    monkeypatch.setattr(registry, "_PROVIDERS", ())
    monkeypatch.setattr(registry.metadata, "entry_points", lambda group: points)
    try:
        registry._load_providers()
        assert "fine-plugin" in registry.available() and "../../../escape" not in registry.available()
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "'../../../escape'" in err[0] and "refused" in err[0]
        with pytest.raises(ValueError, match=r"policy '\.\./\.\./\.\./escape': entry point .* refused"):
            registry.resolve("../../../escape")
    finally:
        registry.unregister("fine-plugin")
        registry._REFUSED.pop("../../../escape", None)


# Item 8: plug-ins that cannot act are refused before anything is simulated ...

@pytest.mark.parametrize("cls, problem", [
    (Flat, r"act\(\) returned shape \(2,\), expected"),
    (Scalar, r"act\(\) returned shape \(\), expected"),
    (Nothing, r"act\(\) returned None"),
    (Huge, r"act\(\) returned shape \(1000, 1000, 2\)"),
    (NotANumber, "non-finite actions"),
    (InitRaises, "building it raised RuntimeError: boom in __init__"),
    (ResetRaises, r"reset\(\) raised RuntimeError: boom in reset"),
    (BadEstimate, r"its estimate is \(3,\), expected None or an array"),
])
def test_a_plugin_that_cannot_act_is_refused_before_anything_is_simulated(plugin, cls, problem):
    name = plugin(cls)
    with pytest.raises(ValueError, match=f"policy '{name}'.*{problem}"):
        check_policies(["pid", name], [SHORT])
    check_policies(["pid", plugin(Plain)], [SHORT])


def test_the_cli_refuses_a_broken_plugin_with_one_line_and_writes_nothing(tmp_path):
    (tmp_path / "hostile_mod.py").write_text(textwrap.dedent('''
        import numpy as np

        class Flat:
            name, uses_ground_truth, estimate = "flat", False, None

            def __init__(self, context):
                pass

            def reset(self, indices=None):
                pass

            def act(self, obs, truth=None):
                return np.zeros(2)
    '''))
    out = tmp_path / "out"
    proc = _evaluate(tmp_path, "--policy", "pid,hostile_mod:Flat", "--scenario", "paper", "--out", str(out))
    assert proc.returncode == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert proc.stderr.strip().count("\n") == 0 and "'hostile_mod:Flat'" in proc.stderr
    assert not out.exists()  # refused before pid (listed first) ran


def test_policy_all_checks_its_entry_point_plugins_before_simulating(tmp_path):
    (tmp_path / "hostile_ep.py").write_text(textwrap.dedent('''
        class Scalar:
            name, uses_ground_truth, estimate = "scalar", False, None

            def __init__(self, context):
                pass

            def reset(self, indices=None):
                pass

            def act(self, obs, truth=None):
                return 0.0
    '''))
    info = tmp_path / "hostile_ep-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: hostile_ep\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(f"[{registry.ENTRY_POINT_GROUP}]\nscalar-plugin = hostile_ep:Scalar\n")
    out = tmp_path / "out"
    proc = _evaluate(tmp_path, "--policy", "all", "--scenario", "paper", "--out", str(out))
    assert proc.returncode == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert proc.stderr.strip().count("\n") == 0, proc.stderr
    assert "policy 'scalar-plugin' on scenario 'paper': act() returned shape ()" in proc.stderr
    assert not out.exists()


# ... and plug-ins that fail later are scored failed while the run goes on.

@pytest.mark.parametrize("how, reason", [
    ("raise", "policy raised at t = 0.10 s: RuntimeError: late boom"),
    ("shape", r"broke the Controller Protocol at t = 0.10 s: act\(\) returned shape \(2,\)"),
    ("estimate", r"broke the Controller Protocol at t = 0.10 s: its estimate is str"),
    ("exit", r"policy raised at t = 0.10 s: PluginError: .* called sys.exit\(3\)"),
])
def test_a_plugin_failing_mid_run_is_scored_failed_and_the_others_finish(plugin, tmp_path, how, reason):
    name = plugin(Late, how=how)
    records = Runner(RunConfig([name, "pid"], [_suite()], out=tmp_path / "out")).run()
    mine = [r for r in records if r["policy"] == name]
    assert mine and all(r["failed"] and re.search(reason, r["reason"]) for r in mine), mine[0]["reason"]
    pid = [r for r in records if r["policy"] == "pid"]
    assert pid and not any(r["failed"] for r in pid)


def test_a_plugin_that_hangs_is_stopped_by_the_time_limit(plugin, timeout):
    timeout(0.2)
    before = signal.getsignal(signal.SIGALRM)
    t0 = time.perf_counter()
    traj = rollout(policies.make(plugin(Sleeper)), [SHORT])
    assert time.perf_counter() - t0 < 5
    assert traj.failed[0] and "act() did not return within 0.2 s (--plugin-timeout)" in traj.reason[0]
    assert traj.valid_steps[0] == 3  # the three steps before it hung are kept
    traj = rollout(policies.make(plugin(Stubborn)), [SHORT])
    assert traj.failed[0] and "act() did not return within 0.2 s" in traj.reason[0]
    with pytest.raises(ValueError, match=r"building it raised PluginTimeout: .* within 0.2 s"):
        policies.make(plugin(SlowInit))
    assert signal.getsignal(signal.SIGALRM) is before and signal.getitimer(signal.ITIMER_REAL)[0] == 0


def test_only_plugins_are_timed_and_the_limit_is_checked(plugin, timeout):
    from controllers.plugin_process import Worker

    assert not isinstance(policies.make("pid"), (plugins.Guarded, Worker))
    assert isinstance(policies.make(plugin(Plain)), Worker)  # in a process of its own
    assert cli.parse_args(["--policy", "pid", "--plugin-timeout", "0"]).plugin_timeout == 0
    timeout(0)
    with plugins.deadline("x"):
        assert signal.getitimer(signal.ITIMER_REAL)[0] == 0  # 0: no limit
    for bad in (-1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="--plugin-timeout must be"):
            timeout(bad)


# Item 12: one policy is one configuration; a formation policy needs a formation.

def _seed_folder(tmp_path, *sources):
    root = tmp_path / "seeds"
    for k, source in enumerate(sources):
        (root / f"seed{k}").mkdir(parents=True)
        shutil.copy(PRETRAINED / source / "meta.json", root / f"seed{k}" / "meta.json")
    return root


def test_seed_folders_of_another_configuration_are_refused(tmp_path):
    mixed = _seed_folder(tmp_path / "a", "ppo/seed0", "ppo/seed1", "pid+ppo/seed2")
    with pytest.raises(ValueError, match=r"seed2 is another configuration, not another seed of seed0 \(meta.json "
                                         r"residual: None in seed0, 'pid' in seed2\)"):
        registry.resolve(f"ppo:{mixed}")
    same = _seed_folder(tmp_path / "b", "ppo/seed0", "ppo/seed1", "ppo/seed2")
    spec = registry.resolve(f"ppo:{same}")
    try:
        assert len(registry.members(spec)) == 3
    finally:
        for name in [*registry.members(spec), spec]:
            registry.unregister(name)


def test_a_formation_policy_on_a_wheel_speed_scenario_is_refused_before_simulating():
    with pytest.raises(ValueError, match=r"policy 'formation:pid' is made for the formation task; scenario 'short' "
                                         r"is a wheel-speed scenario"):
        check_policies(["pid", "formation:pid"], [SHORT])
    check_policies(["pid", "formation:pid"], [load_scenario("formation").truncate(0.5)])  # wheel replay: a baseline


# The one-line list, policy side.

def _evaluate(cwd, *args):
    return subprocess.run([sys.executable, str(ROOT / "evaluate.py"), *args, "--quiet"], cwd=cwd, env=_env(cwd),
                          capture_output=True, text=True, timeout=120, stdin=subprocess.DEVNULL)


def _env(path):
    import os

    return {**os.environ, "PYTHONPATH": os.pathsep.join([str(path), str(ROOT)])}


@pytest.mark.parametrize("spec, pattern", [
    ("os:system", "standard library"),
    ("sys:exit", "standard library"),
    ("code:interact", "standard library"),
    ("builtins:input", "standard library"),
    ("antigravity:fly", "standard library"),
    ("raising_mod:Raises", "building it raised RuntimeError: boom"),
    ("raising_mod:Exits", r"building it raised PluginError: .*called sys.exit\(0\)"),
])
def test_a_hostile_policy_spec_is_one_line(tmp_path, spec, pattern):
    (tmp_path / "raising_mod.py").write_text(textwrap.dedent('''
        import sys

        class Raises:
            def __init__(self, context):
                raise RuntimeError("boom")

        class Exits:
            def __init__(self, context):
                sys.exit(0)
    '''))
    proc = _evaluate(tmp_path, "--policy", spec, "--scenario", "paper")
    assert proc.returncode in (1, 2) and "Traceback" not in proc.stderr, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and f"'{spec}'" in lines[0] and re.search(pattern, lines[0]), proc.stderr


def test_a_residual_plugin_that_raises_is_one_line(plugin):
    from agents.policy import SB3Policy

    name = plugin(InitRaises)
    with pytest.raises(ValueError, match=f"policy '{name}': building it raised RuntimeError: boom in __init__"):
        SB3Policy("test-residual", None, None, "shared", None, policies.make(name), 0.05)


def test_the_shipped_meta_files_still_form_one_configuration_per_policy():
    for name in ("ppo", "pid+ppo"):
        seeds = sorted((PRETRAINED / name).glob("seed*"))
        assert len(seeds) >= 2
        metas = [json.loads((seed / "meta.json").read_text()) for seed in seeds]
        from policies.catalog import _same_configuration

        _same_configuration(name, seeds, metas)
