"""Issue 18, the env and scenario side: hostile sizes, files and arguments are one-line errors before anything runs.

Each case would fail if its fix were reverted: a traceback (RecursionError, OverflowError, TypeError,
AssertionError), a silent acceptance (a duplicate key, a missing name, ``followers=1.5``), a warning
instead of an error, or an allocation of gigabytes before the refusal.
"""

import json
import re
import time
import tracemalloc

import numpy as np
import pytest

from common.cli_args import MAX_SEEDS
from common.safe_yaml import MAX_DEPTH, MAX_FILE_BYTES, load_json, load_yaml
from envs import leader_follower
from envs.gym_env import LeaderFollowerEnv
from envs.scenarios import MAX_FOLLOWERS, MAX_PHYSICS_STEPS, Scenario, load_scenario, paper_scenario
from envs.vector_env import LeaderFollowerVectorEnv
from evaluation import memory
from harness import cli

DEEP = 100_000


def _short() -> Scenario:
    return paper_scenario().truncate(0.05, name="short")


def _cli(capsys, *argv):
    """Run lf-evaluate in-process; returns (exit code, the one line it wrote)."""
    with pytest.raises(SystemExit) as exit_:
        cli.main([*argv, "--quiet"])
    err = capsys.readouterr().err
    code = exit_.value.code
    if isinstance(code, str):  # a ValueError: main exits with the message (status 1)
        err, code = code, 1
    assert "Traceback" not in err, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    return code, lines[0]


# --- scenario files: the one-line list and item 9's sizes -------------------------------------------------------

SCENARIO_FILES = [
    ("noname.yaml", "duration: 0.1\n", r"'name' is required"),
    ("dup.yaml", "name: x\nduration: 0.1\nduration: 0.2\n", r"duplicate key 'duration' \(line 3"),
    ("dup.json", '{"name": "x", "duration": 0.1, "duration": 0.2}', r"duplicate key 'duration'"),
    ("nested_dup.yaml", "name: x\nparams: {M: 2.0, M: 3.0}\n", r"duplicate key 'M'"),
    ("deep.yaml", "name: x\nparams: " + "[" * DEEP + "]" * DEEP + "\n", rf"nested more than {MAX_DEPTH} levels"),
    ("deep.json", '{"name": "x", "params": ' + "[" * DEEP + "]" * DEEP + "}", rf"nested more than {MAX_DEPTH}"),
    ("deep_map.yaml", "name: x\nparams: " + "{a: " * DEEP + "1" + "}" * DEEP + "\n", "nested more than"),
    ("huge.yaml", "name: x\nduration: 1.0e308\n", r"duration 1e\+308 s .* RK4 steps; at most 100,000,000"),
    ("digits.yaml", "name: x\nduration: " + "9" * 400 + "\n", r"duration must be finite, got a 400-digit integer"),
    ("digits.json", '{"name": "x", "duration": ' + "9" * 400 + "}", r"duration must be finite, got a 400-digit"),
    ("followers.json", '{"name": "x", "followers": 1e12}', r"followers must be an integer in \[0, 1,000\]"),
    ("followers.yaml", "name: x\nfollowers: " + "9" * 400 + "\n", r"followers must be an integer in \[0, 1,000\]"),
    ("physics_dt.yaml", "name: x\nphysics_dt: 1.0e-12\n", r"physics_dt 1e-12 s is 6e\+13 RK4 steps"),
    ("mass.yaml", "name: x\nparams: {M: " + "9" * 400 + "}\n", r"parameter M must be finite, got an integer of 400"),
    ("seed.yaml", "name: x\nduration: 0.1\nseed: -1\n", r"seed must be a non-negative integer, got -1"),
    ("delay.yaml", "name: x\nduration: 1000.0\nmeasurement_delay: 10001\n", r"measurement_delay 10,001 steps is more"),
    ("tiny_dt.yaml", "name: x\ncontrol_dt: 1.0e-320\nphysics_dt: 1.0e-320\n", r"RK4 steps; at most"),
]


@pytest.mark.parametrize("name, text, pattern", SCENARIO_FILES, ids=[c[0] for c in SCENARIO_FILES])
def test_bad_scenario_files_are_one_line_errors_naming_file_and_key(tmp_path, capsys, name, text, pattern):
    path = tmp_path / name
    path.write_text(text)
    start = time.perf_counter()
    with pytest.raises(ValueError, match=pattern) as err:
        load_scenario(path)
    assert str(err.value).startswith(str(path))
    code, line = _cli(capsys, "--policy", "pid", "--scenario", str(path))
    assert code == 1 and line.startswith(f"lf-evaluate: {path}: ") and re.search(pattern, line)
    assert time.perf_counter() - start < 5.0  # refused, not simulated (a physics_dt of 1e-12 s took hours)


def test_a_scenario_file_over_the_size_cap_is_refused_before_it_is_read(tmp_path, capsys, monkeypatch):
    path = tmp_path / "sparse.yaml"
    with path.open("wb") as f:
        f.truncate(20 * 1024**3)  # a 20 GB sparse file: reading it whole was a MemoryError
    monkeypatch.setattr("pathlib.Path.read_text", lambda *a, **k: pytest.fail("the file was read whole"))
    with pytest.raises(ValueError, match=r"sparse\.yaml: 20\.0 GiB, larger than the 16 MiB"):
        load_scenario(path)
    code, line = _cli(capsys, "--policy", "pid", "--scenario", str(path))
    assert code == 1 and "sparse.yaml: 20.0 GiB" in line
    path.write_bytes(b"name: x\n" + b"#" * MAX_FILE_BYTES)  # just over the cap, for real
    with pytest.raises(ValueError, match="larger than the 16 MiB"):
        load_scenario(path)


def test_the_readers_keep_what_they_accept():
    assert load_yaml("a: 1\nb: {c: [1, 2]}\n", "f") == {"a": 1, "b": {"c": [1, 2]}}
    assert load_json('{"a": 1, "b": {"a": 2}}', "f") == {"a": 1, "b": {"a": 2}}  # one key in two mappings
    nested = "[" * MAX_DEPTH + "]" * MAX_DEPTH
    assert load_yaml(nested, "f") is not None and load_json(nested, "f") is not None
    deeper = "[" * (MAX_DEPTH + 1) + "]" * (MAX_DEPTH + 1)
    with pytest.raises(ValueError, match="nested"):
        load_yaml(deeper, "f")
    with pytest.raises(ValueError, match="nested"):
        load_json(deeper, "f")


def test_scenarios_in_code_have_the_same_limits():
    base = paper_scenario().truncate(1.0)
    with pytest.raises(ValueError, match="RK4 steps; at most"):
        base.replace(physics_dt=1e-12, control_dt=0.01)
    with pytest.raises(ValueError, match=f"more than the {MAX_FOLLOWERS:,} supported"):
        base.replace(followers=MAX_FOLLOWERS + 1)
    with pytest.raises(ValueError, match="duration must be finite"):
        Scenario.from_dict({"name": "x", "duration": 10**400})
    with pytest.raises(ValueError, match="'name' is required"):
        Scenario.from_dict({"duration": 1.0})
    assert base.replace(physics_dt=base.duration / MAX_PHYSICS_STEPS).substeps == 1_000_000  # the limit itself


# --- evaluation sizes: item 9 --------------------------------------------------------------------------------------

@pytest.mark.parametrize("flags, pattern", [
    (["--seeds", str(10**20)], rf"--seeds: must be at most {MAX_SEEDS:,}"),
    (["--seeds", "9" * 5000], r"--seeds: must be an integer of at most 30 characters"),
    (["--followers", str(MAX_FOLLOWERS + 1)], rf"--followers: must be at most {MAX_FOLLOWERS:,}"),
])
def test_count_flags_are_bounded(capsys, flags, pattern):
    code, line = _cli(capsys, "--policy", "pid", "--suite", "paper", *flags)
    assert code == 2 and re.search(pattern, line), line


def test_a_formation_chain_too_long_for_memory_is_refused_before_anything_is_built(capsys, monkeypatch):
    import evaluation.suites
    from harness import runner

    monkeypatch.setattr(runner.Runner, "__init__", lambda *a, **k: pytest.fail("the run started"))
    evaluation.suites.load_suite("formation")  # imports done before measuring
    tracemalloc.start()
    try:
        code, line = _cli(capsys, "--policy", "formation:pid", "--suite", "formation", "--followers", "200")
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert code == 1
    assert "one episode takes 6.6 GiB (6,000 steps × 201 robots" in line and "formation/" in line
    assert peak < 500 * 1024**2  # it took 6.1 GB


def test_episode_bytes_bound_what_scoring_a_formation_episode_allocates():
    from controllers import make
    from controllers.base import ControlContext
    from evaluation.rollout import rollout
    from evaluation.scoring import episode_metrics

    scenario = load_scenario("formation").truncate(1.0, followers=12)
    traj = rollout(make("formation:pid", ControlContext.from_scenario(scenario)), [scenario], [0])
    tracemalloc.start()
    try:
        base = tracemalloc.get_traced_memory()[0]
        episode_metrics(traj, 0)
        scratch = tracemalloc.get_traced_memory()[1] - base
    finally:
        tracemalloc.stop()
    assert 0.5 * memory.scoring_bytes(scenario) < scratch <= memory.scoring_bytes(scenario)
    assert memory.log_bytes(scenario) == sum(a.nbytes for a in (traj.omega, traj.target, traj.ref, traj.curve, traj.tau,
                                                                 traj.estimate, traj.lumped, traj.pose, traj.identifier,
                                                                 traj.formation))


# --- the env: ValueError / RuntimeError as the README says ---------------------------------------------------------

def _aec_step_before_reset():
    leader_follower.env(scenario=_short()).step(np.zeros(2, np.float32))


def _aec_finished(action):
    env = leader_follower.env(scenario=_short())
    env.reset(seed=0)
    for _agent in env.agent_iter():
        _, _, term, trunc, _ = env.last()
        env.step(None if term or trunc else np.zeros(2, np.float32))
    env.step(action)


def _aec_action_for_a_done_agent():
    env = leader_follower.env(scenario=_short())
    env.reset(seed=0)
    while not env.terminations[env.agent_selection] and not env.truncations[env.agent_selection]:
        env.step(np.zeros(2, np.float32))
    env.step(np.zeros(2, np.float32))


ENV_CASES = [
    ("parallel reset seed='abc'", lambda: leader_follower.parallel_env(scenario=_short()).reset(seed="abc"),
     ValueError, r"reset\(seed=\.\.\.\) must be a non-negative integer or None, got 'abc'"),
    ("parallel reset seed=1.5", lambda: leader_follower.parallel_env(scenario=_short()).reset(seed=1.5),
     ValueError, "got 1.5"),
    ("parallel reset seed=True", lambda: leader_follower.parallel_env(scenario=_short()).reset(seed=True),
     ValueError, "got True"),
    ("gym reset seed=-1", lambda: LeaderFollowerEnv(scenario=_short()).reset(seed=-1), ValueError, "got -1"),
    ("gym reset seed='abc'", lambda: LeaderFollowerEnv(scenario=_short()).reset(seed="abc"), ValueError, "got 'abc'"),
    ("vector reset seed=[0, -1]", lambda: LeaderFollowerVectorEnv(2, scenario=_short()).reset(seed=[0, -1]),
     ValueError, "got -1"),
    ("vector reset seed='abc'", lambda: LeaderFollowerVectorEnv(2, scenario=_short()).reset(seed="abc"),
     ValueError, "got 'abc'"),
    ("AEC step before reset", _aec_step_before_reset, RuntimeError, r"before reset\(\)"),
    ("AEC observe before reset", lambda: leader_follower.env(scenario=_short()).observe("leader"), RuntimeError,
     r"observe\(\) called before reset\(\)"),
    ("AEC step after the end", lambda: _aec_finished(None), RuntimeError, "finished episode"),
    ("AEC action for a done agent", _aec_action_for_a_done_agent, RuntimeError, "whose episode has ended"),
    ("followers=1.5", lambda: leader_follower.parallel_env(scenario=_short(), followers=1.5),
     ValueError, "followers must be a non-negative integer or None, got 1.5"),
    ("gym followers='2'", lambda: LeaderFollowerEnv(scenario=_short(), followers="2"), ValueError, "got '2'"),
    ("parallel_env(scenario=5)", lambda: leader_follower.parallel_env(scenario=5), ValueError,
     "scenario must be a Scenario, a built-in name, a .yaml/.json path or a sampler"),
    ("gym scenario=None", lambda: LeaderFollowerEnv(scenario=None), ValueError, "got None"),
    ("effort_weight='a'", lambda: leader_follower.parallel_env(scenario=_short(), effort_weight="a"),
     ValueError, "effort_weight must be a number, got 'a'"),
    ("vector derivative_filter='a'", lambda: LeaderFollowerVectorEnv(2, scenario=_short(), derivative_filter="a"),
     ValueError, "derivative_filter must be a number"),
    ("interface sigma=10**400", lambda: leader_follower.parallel_env(scenario=_short(), interface={"sigma": 10**400}),
     ValueError, "interface sigma must be a positive number, got a 401-digit integer"),
    ("sample_scenario('a')", lambda: __import__("envs.randomize").randomize.sample_scenario("a"), ValueError,
     "seed must be a non-negative integer, got 'a'"),
    ("parallel_env followers=10**6", lambda: leader_follower.parallel_env(scenario=_short(), followers=10**6),
     ValueError, "more than the 1,000 supported"),
]


@pytest.mark.parametrize("call, error, pattern", [c[1:] for c in ENV_CASES], ids=[c[0] for c in ENV_CASES])
def test_env_misuse_raises_the_documented_error(call, error, pattern):
    with pytest.raises(error, match=pattern):
        call()


def test_valid_seeds_and_arguments_still_work():
    env = leader_follower.parallel_env(scenario=_short(), followers=np.int64(2), effort_weight=np.float64(1e-3))
    first, _ = env.reset(seed=np.int64(3))
    again, _ = env.reset(seed=3)
    assert env.possible_agents == ["leader", "follower_1", "follower_2"]
    assert all(np.array_equal(first[a], again[a]) for a in env.possible_agents)
    LeaderFollowerEnv(scenario=_short()).reset(seed=2**70)  # numpy seeds any non-negative integer
    LeaderFollowerVectorEnv(2, scenario=_short()).reset(seed=[None, 4])
    assert json.loads(json.dumps(_short().as_dict()))["name"] == "short"


@pytest.mark.parametrize("name, followers, delay", [("formation", 12, 3), ("paper", 5, 40), ("paper", 0, 0)])
def test_core_bytes_bound_the_cores_arrays(name, followers, delay):
    from envs.core import LeaderFollowerCore

    scenario = load_scenario(name).truncate(2.0, followers=followers, measurement_delay=delay)
    core = LeaderFollowerCore(scenario, 1)
    core.reset()
    owners = [core] + ([core.task_state] if core.task_state is not None else [])  # the task's arrays too
    held = sum(v.nbytes for o in owners for v in vars(o).values() if isinstance(v, np.ndarray))
    assert held <= memory.core_bytes(scenario) <= 1.25 * held
