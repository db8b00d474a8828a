"""The evaluation's fast paths compute what the slow ones did.

* :mod:`agents.inference`: a learned policy's deterministic action without ``model.predict``, equal to it to
  float32 round-off (:data:`ATOL`, :data:`RTOL`) for the shipped models and every algorithm's actor, and
  ``predict`` itself for the models it does not know;
* :meth:`agents.policy.SB3Policy.normalize`: ``VecNormalize.normalize_obs`` bit for bit;
* :mod:`agents.loading`: a model is loaded once per process, still verified every time.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import policies
from agents import inference, loading
from agents.loading import load_policy
from controllers.base import ControlContext
from envs.scenarios import paper_scenario
from evaluation.rollout import rollout
from policies.catalog import PRETRAINED

ROOT = Path(__file__).resolve().parents[1]

#: How far the numpy actor may be from ``model.predict`` [normalized action units]: float32 round-off of three
#: 64-wide products (ε₃₂ = 1.2e-7 a rounding, a few dozen roundings, |a| ≤ 1).
ATOL = 2e-6
RTOL = 1e-5


def _observations(policy, rows: int = 64) -> np.ndarray:
    """Normalized observations the model sees: a real episode's features, and wide random ones."""
    scenario = paper_scenario().truncate(0.3)
    seen: list[np.ndarray] = []
    predict = policy.predict

    def spy(flat: np.ndarray) -> np.ndarray:
        seen.append(flat.copy())
        return predict(flat)

    policy.predict = spy
    try:
        rollout(policy, [scenario])
    finally:
        del policy.predict
    dim = seen[0].shape[1]
    wide = np.random.default_rng(0).normal(0.0, 3.0, (rows, dim)).astype(np.float32)
    return np.concatenate([*seen, wide])


@pytest.mark.parametrize("name", ["ppo@seed0", "pid+ppo@seed2"])
def test_shipped_models_act_as_predict_within_float32_roundoff(name):
    policy = policies.make(name, ControlContext())
    assert policy.actor is not None  # the shipped models take the fast path
    x = _observations(policy)
    ours = policy.actor(x)
    theirs, _ = policy.model.predict(x, deterministic=True)
    assert ours.dtype == theirs.dtype == np.float32 and ours.shape == theirs.shape
    np.testing.assert_allclose(ours, theirs, rtol=RTOL, atol=ATOL)


def test_a_shipped_model_scores_as_through_predict():
    """A whole (short) episode: the fast path's torques are predict's to round-off, closed loop."""
    scenario = paper_scenario().truncate(0.5)
    fast = policies.make("pid+ppo@seed0", ControlContext.from_scenario(scenario))
    slow = policies.make("pid+ppo@seed0", ControlContext.from_scenario(scenario))
    slow.actor = None
    a, b = rollout(fast, [scenario]), rollout(slow, [scenario])
    np.testing.assert_allclose(a.tau, b.tau, rtol=0, atol=1e-6 * scenario.torque_limit)
    np.testing.assert_allclose(a.omega, b.omega, rtol=0, atol=1e-5)


def _fresh(algo: str):
    from agents.algorithms import DEFAULT_POLICY, algo_class

    env = gym.make("Pendulum-v1")  # a Box of 3 observations and 1 action in [-2, 2]: the unscaling is exercised
    kwargs = {"policy_kwargs": {"net_arch": [16, 16]}, "seed": 0, "device": "cpu"}
    return algo_class(algo)(DEFAULT_POLICY.get(algo, "MlpPolicy"), env, **kwargs)


@pytest.mark.parametrize("algo", ["ppo", "sac", "td3", "tqc"])
def test_every_known_actor_acts_as_predict(algo):
    model = _fresh(algo)
    actor = inference.numpy_actor(model)
    assert actor is not None
    x = np.random.default_rng(1).normal(0.0, 2.0, (257, 3)).astype(np.float32)
    theirs, _ = model.predict(x, deterministic=True)
    np.testing.assert_allclose(actor(x), theirs, rtol=RTOL, atol=ATOL * 2)  # the action space is [-2, 2]
    with torch_no_grad():  # the weights are read in place: a model trained further is read as it is now
        for p in model.policy.parameters():
            p.mul_(1.5)
    theirs, _ = model.predict(x, deterministic=True)
    np.testing.assert_allclose(actor(x), theirs, rtol=RTOL, atol=ATOL * 2)


def torch_no_grad():
    import torch

    return torch.no_grad()


@pytest.mark.parametrize("algo", ["recurrentppo", "crossq"])
def test_unknown_actors_keep_predict(algo):
    """A recurrent policy and CrossQ's batch renormalization are not computed here: ``predict`` acts for them."""
    from agents.policy import SB3Policy

    model = _fresh(algo)
    assert inference.numpy_actor(model) is None
    policy = SB3Policy("probe", model, None, "shared", None, None, 0.0)
    assert policy.actor is None
    assert inference.numpy_actor(object()) is None


def _vecnormalize(saved):
    """SB3's own ``VecNormalize`` holding the statistics of ``saved`` (a ``Normalization``)."""
    from stable_baselines3.common.running_mean_std import RunningMeanStd
    from stable_baselines3.common.vec_env import VecNormalize

    vn = VecNormalize.__new__(VecNormalize)  # no env below it: only normalize_obs is called
    rms = RunningMeanStd(shape=saved.obs_rms.mean.shape)
    rms.mean, rms.var = saved.obs_rms.mean, saved.obs_rms.var
    vn.__dict__.update(norm_obs=True, obs_rms=rms, epsilon=saved.epsilon, clip_obs=saved.clip_obs)
    return vn


def test_the_normalization_is_vecnormalize_bit_for_bit():
    policy = policies.make("ppo@seed2", ControlContext())
    x = _observations(policy, rows=0)  # already normalized rows: undo nothing, just use them as raw inputs
    x = np.concatenate([x * 40.0, np.full((1, x.shape[1]), 1e6, np.float32)])  # the ±clip_obs edge too
    np.testing.assert_array_equal(policy.normalize(x), _vecnormalize(policy.normalizer).normalize_obs(x))
    np.testing.assert_array_equal(policy.normalizer.normalize_obs(x), _vecnormalize(policy.normalizer).normalize_obs(x))


def test_torch_threads_are_restored():
    import torch

    before = torch.get_num_threads()
    with inference.torch_threads(1):
        assert torch.get_num_threads() == 1
    assert torch.get_num_threads() == before
    assert inference.threads_for(10) == 1


def test_a_model_is_loaded_once_and_verified_every_time(monkeypatch, tmp_path):
    import shutil

    calls = []
    real = loading.load_zip
    monkeypatch.setattr(loading, "load_zip", lambda *a, **k: calls.append(a[2]) or real(*a, **k))
    monkeypatch.setattr(loading, "_LOADED", type(loading._LOADED)())
    folder = tmp_path / "ppo"
    shutil.copytree(PRETRAINED / "ppo" / "seed0", folder)
    first, second = load_policy("a", folder), load_policy("b", folder)
    assert len(calls) == 1 and first.model is second.model and first.fingerprint == second.fingerprint
    data = bytearray((folder / "model.zip").read_bytes())
    data[-1] ^= 1
    (folder / "model.zip").write_bytes(bytes(data))
    with pytest.raises(ValueError, match="sha256"):
        load_policy("c", folder)


def _feed(progress, batches, T=1000):
    """The runner's calls for ``batches`` = [(member, suite, after, total)], every step of each batch."""
    for member, suite, after, total in batches:
        for k in range(1, T + 1):
            progress(f"{member} on {suite} ({after}/{total} episodes)", k, T)


def test_progress_says_which_policy_how_far_how_fast_and_how_long():
    import io

    from harness.progress import EvaluationProgress

    now = [0.0]

    def clock():
        now[0] += 0.01  # every look at the clock: 10 ms later
        return now[0]

    out = io.StringIO()
    with EvaluationProgress(["pid", "ppo"], out, interactive=False, every_s=0.05, clock=clock) as progress:
        _feed(progress, [("pid", "robustness", 4, 6), ("pid", "robustness", 6, 6)])
        _feed(progress, [(f"ppo@seed{s}", "robustness", 2 * s + 2, 6) for s in range(3)])
    lines = out.getvalue().splitlines()
    assert all(line.startswith("lf-evaluate: ") for line in lines), lines
    assert any(re.search(r"ppo on robustness \[ppo@seed1\]: [23]/6 episodes \(\d+ %\), [\d.]+ episodes/s "
                         r"\([\d.]+ k episode-steps/s\), 0:00:0\d left", line) for line in lines), lines
    done = [line for line in lines if " in 0:" in line]
    assert [d.split(":")[1].strip() for d in done] == ["pid on robustness", "ppo on robustness"], done
    assert "6/6 episodes in 0:00:0" in done[1]
    # the episodes of a batch count in proportion to its steps: the count rises inside the first pid batch
    counts = [int(m[1]) for line in lines if (m := re.search(r"pid on robustness: (\d)/6", line))]
    assert counts == sorted(counts) and 0 < counts[0] < 4, counts


def test_progress_bar_on_a_terminal_runs_and_goes_away():
    import io

    from harness.progress import EvaluationProgress

    out = io.StringIO()
    with EvaluationProgress(["pid"], out, interactive=True) as progress:
        _feed(progress, [("pid", "paper", 1, 1)])
        assert progress._rich.tasks[0].fields["info"].startswith("1/1 episodes (100 %)")


def test_lf_evaluate_reports_progress_on_stderr_unless_quiet(tmp_path):
    import contextlib
    import io

    import yaml

    from harness import cli

    path = tmp_path / "short.yaml"
    path.write_text(yaml.safe_dump(paper_scenario().truncate(0.05, name="short").as_dict()))
    for quiet in (False, True):
        out, err = io.StringIO(), io.StringIO()
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            assert cli.main(["--policy", "pid", "--scenario", str(path), *(["--quiet"] if quiet else [])]) == 0
        assert "pid" in out.getvalue() and "lf-evaluate" not in out.getvalue()
        if quiet:
            assert err.getvalue() == ""
        else:
            assert re.fullmatch(r"lf-evaluate: pid on scenarios: 1/1 episodes in 0:00:0\d, [\d.]+ (k )?episodes/s "
                                r"\([\d.]+ (k |M )?episode-steps/s\)\n", err.getvalue()), err.getvalue()


# --- the batched core's threads ------------------------------------------------------------------------------------


@pytest.fixture
def no_thread_setting(monkeypatch):
    from envs import core

    monkeypatch.delenv(core.THREADS_ENV, raising=False)
    monkeypatch.setattr(core.ThreadChoice, "_ready", False)  # this process's view of the multi-threaded build
    monkeypatch.setattr(core.ThreadChoice, "_looked_on_disk", False)
    monkeypatch.setattr(core.ThreadChoice, "serial_seconds", 0.0)
    core.set_threads(None)
    yield core
    core.set_threads(None)


def test_auto_threads_keep_the_fastest_and_measure_again(monkeypatch, no_thread_setting):
    """``auto`` times each candidate, keeps the fastest, and falls back when the threads stop paying."""
    import time

    import numba

    core = no_thread_setting
    monkeypatch.setattr(core, "max_threads", lambda: 4)
    used: list[int] = []
    monkeypatch.setattr(numba, "set_num_threads", used.append)
    cost = {1: 0.004, 2: 0.002, 4: 0.003}  # seconds a step, by thread count

    def kernel(threads):
        def step(*args):
            time.sleep(cost[threads() if threads else 1])
            return 0
        return step

    from envs import kernel as kernels

    monkeypatch.setattr(kernels, "step_serial", kernel(None))
    monkeypatch.setattr(kernels, "step_parallel", kernel(lambda: used[-1]))
    choice = core.ThreadChoice(10_000)
    assert choice.candidates == [1, 2, 4]
    choice.REPROBE = 5
    for _ in range(3 * (choice.PROBE + 1)):
        assert choice.step() == 0
    assert choice.threads == 2 and choice.history[-1][0] == 2
    cost.update({1: 0.001, 2: 0.004, 4: 0.004})  # another process took the cores
    for _ in range(5 + 3 * (choice.PROBE + 1)):
        choice.step()
    assert choice.threads == 1 and len(choice.history) == 2
    assert core.ThreadChoice(100).candidates == [1]  # a small batch: one thread, nothing measured
    assert core.ThreadChoice(10_000, setting=2).candidates == [2]


def test_auto_threads_compile_only_once_one_thread_took_as_long(monkeypatch, no_thread_setting):
    """Ski rental: the multi-threaded kernel's JIT (30 s) is paid only after as long on one thread."""
    core = no_thread_setting
    monkeypatch.setattr(core, "max_threads", lambda: 2)
    monkeypatch.setattr(core.ThreadChoice, "JIT_PAYBACK_S", 0.05)
    monkeypatch.setattr(core.ThreadChoice, "serial_seconds", 0.0)
    calls: list[int] = []

    class Uncompiled:
        signatures: list = []

        def __call__(self, *args):
            calls.append(2)
            return 0

    def serial(*args):
        calls.append(1)
        time.sleep(0.01)
        return 0

    from envs import kernel

    monkeypatch.setattr(kernel, "step_serial", serial)
    monkeypatch.setattr(kernel, "step_parallel", Uncompiled())
    choice = core.ThreadChoice(10_000)
    assert not choice.compiled
    for _ in range(4):
        choice.step()
    assert calls == [1] * 4  # 40 ms on one thread: not yet worth a compilation
    for _ in range(2 + 2 * (choice.PROBE + 1)):
        choice.step()
    assert 2 in calls and choice.history  # past 50 ms the threads were tried


def test_thread_settings_and_their_one_line_errors(monkeypatch, no_thread_setting, capsys):
    from envs import kernel
    from harness import cli

    core = no_thread_setting
    big = [paper_scenario().truncate(0.05)] * core.PARALLEL_THRESHOLD
    monkeypatch.setenv(core.THREADS_ENV, "1")
    assert core.LeaderFollowerCore(big, len(big)).threads.candidates == [1]
    core.set_threads("auto")  # the flag wins over the variable
    assert core.LeaderFollowerCore(big, len(big)).threads.candidates[-1] == core.max_threads()
    core.set_threads(None)
    assert core.LeaderFollowerCore(big, len(big)).threads.candidates == [1]
    small = core.LeaderFollowerCore(big[:-1], len(big) - 1)
    assert not small.threads.large and small._step_kernel is kernel.step_serial
    assert core.LeaderFollowerCore(big, len(big)).threads.large
    for value, pattern in (("0", "positive number"), ("x", "positive number"), ("9999", "at most")):
        monkeypatch.setenv(core.THREADS_ENV, value)
        with pytest.raises(ValueError, match=f"LF_THREADS='{value}': .*{pattern}"):
            core.threads_setting()
        with pytest.raises(SystemExit, match=f"^lf-evaluate: LF_THREADS='{value}': .*{pattern}"):
            cli.main(["--policy", "pid", "--scenario", "paper", "--quiet"])
    monkeypatch.delenv(core.THREADS_ENV)
    with pytest.raises(SystemExit, match="^lf-evaluate: --threads='two': give a positive number of threads or 'auto'$"):
        cli.main(["--policy", "pid", "--scenario", "paper", "--quiet", "--threads", "two"])


def test_one_thread_runs_the_multi_threaded_kernel_once_it_is_ready(monkeypatch, no_thread_setting):
    """A large batch on one thread runs the multi-threaded build (the faster one) once it is compiled or on disk;
    before, the serial build; a small batch always the serial one; a set count above one compiles at once."""
    core = no_thread_setting
    monkeypatch.setattr(core, "max_threads", lambda: 2)
    calls: list[tuple[str, int]] = []
    threads: list[int] = []
    import numba

    from envs import kernel

    monkeypatch.setattr(numba, "set_num_threads", threads.append)
    monkeypatch.setattr(kernel, "step_serial", lambda *a: calls.append(("serial", 1)) or 0)

    class Uncompiled:
        signatures: list = []

        def __call__(self, *args):
            calls.append(("parallel", threads[-1]))
            return 0

    monkeypatch.setattr(kernel, "step_parallel", Uncompiled())
    looked: list[int] = []
    monkeypatch.setattr(kernel, "on_disk", lambda f, a: looked.append(1) or False)
    core.ThreadChoice(10_000, setting=1).step()
    core.ThreadChoice(100, setting=2).step()
    assert calls == [("serial", 1)] * 2 and looked == [1]  # not on disk: serial (looked for once)
    core.ThreadChoice(10_000, setting=2).step()
    assert calls[-1] == ("parallel", 2)  # asked for: compiled at once, and ready from now on
    core.ThreadChoice(10_000, setting=1).step()
    core.ThreadChoice(100, setting=1).step()
    assert calls[-2:] == [("parallel", 1), ("serial", 1)] and looked == [1]
    monkeypatch.setattr(core.ThreadChoice, "_ready", False)
    monkeypatch.setattr(core.ThreadChoice, "_looked_on_disk", False)
    monkeypatch.setattr(kernel, "on_disk", lambda f, a: True)  # found in numba's disk cache
    core.ThreadChoice(10_000, setting=1).step()
    assert calls[-1] == ("parallel", 1)


def test_each_build_of_the_kernel_has_its_own_entry_in_numbas_disk_cache():
    """numba's cache index tells builds apart by Python function, not by ``parallel``: the same function under
    both would load the serial build for the multi-threaded one (one thread, the "not cached" mistake)."""
    from envs import kernel

    builds = (kernel.step_serial, kernel.step_parallel, kernel.reset_serial)
    assert len({b.py_func for b in builds}) == len(builds)
    assert len({b._cache._cache_file._index_name for b in builds}) == len(builds)
    assert all(b.targetoptions.get("parallel") == (b is kernel.step_parallel) for b in builds)


def test_on_disk_finds_a_cached_build_and_loads_it(tmp_path):
    """kernel.on_disk: False before the first compilation, then True in a new process, with nothing compiled."""
    (tmp_path / "tiny.py").write_text("from numba import njit\n\n@njit(cache=True)\ndef f(x):\n    return x + 1\n")
    code = ("import sys, numpy as np; sys.path.insert(0, sys.argv[1]); from tiny import f; from envs import kernel\n"
            "x = np.ones(3); found = kernel.on_disk(f, (x,)); loaded = bool(f.signatures)\n"
            "f(x); print(found, loaded, f.stats.cache_hits.total() if found else 0)")
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    runs = [subprocess.run([sys.executable, "-c", code, str(tmp_path)], capture_output=True, text=True, env=env,
                           check=True).stdout.split() for _ in range(2)]
    assert runs == [["False", "False", "0"], ["True", "True", "1"]]


@pytest.mark.slow  # the multi-threaded kernel's JIT: about 30 s of CPU in the first process after a change
def test_any_thread_count_steps_the_same_episodes_bit_for_bit(monkeypatch, no_thread_setting):
    from envs.scenarios import load_scenario

    core = no_thread_setting
    monkeypatch.setattr(core.ThreadChoice, "JIT_PAYBACK_S", 0.0)  # auto tries the threads at once
    scenarios = [load_scenario("paper").truncate(12.0, sensor_noise=0.01 * (b % 3), measurement_delay=b % 4)
                 for b in range(core.PARALLEL_THRESHOLD + 44)]
    runs = []
    for setting in (1, "auto", core.max_threads()):
        core.set_threads(setting)
        c = core.LeaderFollowerCore(scenarios, len(scenarios))
        c.threads.REPROBE = 7  # switch often: every count steps some of the episodes
        c.reset(seeds=list(range(len(scenarios))))
        rng = np.random.default_rng(0)
        for _ in range(120):
            c.step(rng.uniform(-1, 1, c.action.shape))
        runs.append((c.state.copy(), c.obs.copy(), c.truth.copy(), c.reward.copy(), c.status.copy()))
    c = core.LeaderFollowerCore(scenarios, len(scenarios))  # one thread of the multi-threaded kernel (compiled now)
    c.reset(seeds=list(range(len(scenarios))))
    rng = np.random.default_rng(0)
    for _ in range(120):
        c.action[...] = rng.uniform(-1, 1, c.action.shape)
        assert c.threads._call(1, c._kernel_args) == 0
    runs.append((c.state.copy(), c.obs.copy(), c.truth.copy(), c.reward.copy(), c.status.copy()))
    for other in runs[1:]:
        for a, b in zip(runs[0], other, strict=True):
            np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("script", ["bench_eval.py", "bench_threads.py"])
def test_the_speed_benchmarks_parse_their_options(script, monkeypatch, capsys):
    """``--help`` in this process, as ``python benchmarks/SCRIPT --help`` (the runs themselves take minutes)."""
    import runpy
    import sys
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "benchmarks" / script
    monkeypatch.syspath_prepend(str(path.parent))
    monkeypatch.setattr(sys, "argv", [str(path), "--help"])
    with pytest.raises(SystemExit) as exit_:
        runpy.run_path(str(path), run_name="__main__")
    assert exit_.value.code == 0 and "usage" in capsys.readouterr().out


# --- a seed group's members in one rollout ---------------------------------------------------------------------------


UNTRAINED = Path(__file__).resolve().parent / "data" / "untrained"  # seed groups kept at step 0, no longer shipped


@pytest.mark.parametrize("policy", ["ppo", f"ppo:{UNTRAINED / 'neurorobust-lp+ppo'}",
                                    f"ppo:{UNTRAINED / 'formation-pid+ppo'}"])
def test_a_seed_group_in_one_rollout_records_what_its_members_alone_do(policy):
    """The stacked members' records equal one member at a time's, bit for bit (estimates, the formation task)."""
    from envs.scenarios import load_scenario
    from evaluation.suites import Suite, SuiteEntry
    from harness.group import stack_jobs
    from harness.jobs import run_job
    from harness.runner import MEMORY_BUDGET, RunConfig, Runner
    from policies import registry

    policy = registry.resolve(policy)  # an ALGO:PATH spec is registered when first named, as lf-evaluate does
    base = load_scenario("formation" if "formation" in policy else "paper").truncate(0.3)
    entries = (SuiteEntry(base.replace(name="a")), SuiteEntry(base.replace(name="b", sensor_noise=0.01)),
               SuiteEntry(base.replace(name="c", torque_limit=0.02)))
    suite = Suite("tiny", 1, "three short scenarios", entries)
    runner = Runner(RunConfig([policy], [suite], seeds=2))
    jobs = runner.jobs(suite, policy)
    groups = stack_jobs(jobs, 256, MEMORY_BUDGET)
    assert len(jobs) == 3 * len(groups) and all(len(g) == 3 for g in groups)  # each batch of the 3 seeds as one
    grouped = runner.run()
    alone = [r for job in jobs for _, records in run_job(job) for r in records]

    def key(r):
        return r["member"], r["scenario"], r["seed"], r["agent"]

    def text(records):  # NaN-aware equality, every float bit for bit (repr)
        return {key(r): json.dumps(r, sort_keys=True) for r in records}

    assert sorted(map(key, grouped)) == sorted(map(key, alone))
    assert text(grouped) == text(alone)


def test_stack_jobs_keeps_chunk_and_lone_jobs():
    from types import SimpleNamespace

    from harness.group import stack_jobs

    scenario = paper_scenario().truncate(0.1)

    def job(member, seeds):
        cells = [SimpleNamespace(digest="d", seed=s, entry=SimpleNamespace(scenario=scenario)) for s in seeds]
        return SimpleNamespace(policy="p", member=member, cells=cells)

    jobs = [job("p@0", [0, 1]), job("p@0", [2]), job("p@1", [0, 1]), job("p@1", [2]), job("p@2", [0, 1])]
    groups = stack_jobs(jobs, chunk=4, budget=10**12)
    assert [[j.member for j in g] for g in groups] == [["p@0", "p@1"], ["p@0", "p@1"], ["p@2"]]
    assert [[j.member for j in g] for g in stack_jobs(jobs, chunk=1, budget=10**12)] == [[j.member] for j in jobs]
