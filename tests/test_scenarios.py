import json

import numpy as np
import pytest
import yaml

from envs.randomize import HELDOUT_SEEDS, RandomScenarios, sample_scenario
from envs.scenarios import Scenario, builtin_scenarios, load_scenario, paper_scenario

HAND_WRITTEN = """
name: paper
duration: 60.0            # s
control_dt: 0.01          # s; actions are held (zero-order hold) for one control step
physics_dt: 0.001         # s; RK4 sub-steps inside a control step (control_dt a multiple of it)
torque_limit: 0.05        # N·m per wheel; actions in [-1, 1] scale to it
followers: 1              # leader + this many followers in a chain
reference:
  kind: lissajous         # lissajous | circle | constant, more welcome
  amplitude: [1.0, 0.5]   # m (x, y)
  frequency: [0.20944, 0.41888]   # rad/s (x, y)
  phase: [0.0, 0.0]       # rad (x, y)
params: {}                # the true plant's M, d, R, L, J; missing keys take Table 1 nominal
events:                   # [start, end) windows, seconds
  - {start: 10.0, end: 20.0, agents: all, params: {M: 4.4}}
  - {start: 30.0, end: 40.0, agents: all, disturbance: {right: 7.5, left: 0.0}}  # rad/s²
sensor_noise: 0.0         # std of additive wheel-speed measurement noise, rad/s
measurement_delay: 0      # control steps between measuring and observing
seed: 0                   # the noise's seed
"""


def test_paper_scenario_is_model_section_5():
    s = paper_scenario()
    assert (s.duration, s.control_dt, s.physics_dt, s.followers) == (60.0, 0.01, 0.001, 1)
    assert s.substeps == 10 and s.num_steps == 6000
    mass, dist = s.events
    assert (mass.start, mass.end, dict(mass.params)) == (10.0, 20.0, {"M": 4.4})
    assert (dist.start, dist.end, dist.disturbance) == (30.0, 40.0, (7.5, 0.0))
    assert s.params.as_dict() == {"M": 2.2, "d": 0.04, "R": 0.03, "L": 0.0975, "J": 4.1e-6}


def test_hand_written_schema_file_loads(tmp_path):
    path = tmp_path / "mine.yaml"
    path.write_text(HAND_WRITTEN)
    assert load_scenario(path) == paper_scenario()


def test_json_and_round_trip(tmp_path):
    s = sample_scenario(7)
    path = tmp_path / "s.json"
    path.write_text(json.dumps(s.as_dict()))
    assert load_scenario(path) == s
    assert Scenario.from_dict(yaml.safe_load(yaml.safe_dump(s.as_dict()))) == s


@pytest.mark.parametrize("patch, key", [
    ({"colour": 1}, "colour"),
    ({"reference": {"kind": "lissajous", "amplitude": [1, 1], "frequency": [0.2, 0.4], "speed": 1}}, "speed"),
    ({"params": {"mass": 3}}, "mass"),
    ({"events": [{"start": 1, "end": 2, "strength": 3}]}, "strength"),
    ({"events": [{"start": 1, "end": 2, "disturbance": {"up": 3}}]}, "up"),
])
def test_unknown_keys_are_refused_by_name(tmp_path, patch, key):
    spec = yaml.safe_load(HAND_WRITTEN)
    spec.update(patch)
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(spec))
    with pytest.raises(ValueError, match=key):
        load_scenario(path)


@pytest.mark.parametrize("patch, message", [
    ({"physics_dt": 0.003}, "multiple"),
    ({"duration": -1.0}, "positive"),
    ({"followers": -1}, "followers"),
    ({"measurement_delay": 1.5}, "integer"),
    ({"events": [{"start": 5, "end": 2}]}, "start < end"),
    ({"events": [{"start": 1, "end": 2, "agents": ["follower_7"]}]}, "follower_7"),
    ({"reference": {"kind": "line", "speed": 0.0}}, "speed must be > 0"),
    ({"reference": {"kind": "lissajous", "amplitude": [1.0, 0.5], "frequency": [0.2, 0.2]}}, "slows"),
    ({"reference": {"kind": "spiral"}}, "spiral"),
    ({"torque_limit": "a lot"}, "torque_limit"),
    # the malformed inputs of the seams review: each a one-line ValueError naming the problem
    ({"followers": [1]}, "followers must be an integer"),
    ({"followers": "two"}, "followers must be an integer"),
    ({"events": [5]}, r"events\[0\] must be a mapping"),
    ({"events": 5}, "events must be a list"),
    ({"reference": 5}, "reference must be a mapping"),
    ({"params": 5}, "params must be a mapping"),
    ({"events": [{"start": 1, "end": 2, "agents": 7}]}, "agents must be"),
    ({"events": [{"start": 1, "end": 2, "agents": "everyone"}]}, "everyone"),
    ({"events": [{"start": 1, "end": 2, "params": {"M": "heavy"}}]}, "params.M must be a number"),
    ({"events": [{"start": 70, "end": 80}]}, "after the episode ends"),
    ({"measurement_delay": 6000}, "not shorter than the episode"),
    ({"reference": {"kind": "circle", "radius": -1.0, "angular_rate": 0.2}}, "radius must be > 0"),
    ({"reference": {"kind": "lissajous", "amplitude": [1.0, "x"], "frequency": [0.2, 0.4]}}, "amplitude"),
])
def test_bad_values_get_clear_errors(patch, message):
    spec = yaml.safe_load(HAND_WRITTEN)
    spec.update(patch)
    with pytest.raises(ValueError, match=message):
        Scenario.from_dict(spec)


def test_unknown_builtin_names_the_choices():
    with pytest.raises(ValueError, match="paper"):
        load_scenario("no-such-scenario")
    assert "paper" in builtin_scenarios()


def test_reference_kinds_give_their_curves():
    from envs.reference import reference_pose, unicycle_reference

    for spec in ({"kind": "circle", "radius": 1.0, "angular_rate": 0.2},
                 {"kind": "line", "speed": 0.2, "heading": 0.3},
                 {"kind": "constant", "wheel_speeds": [6.0, 4.0]}):
        s = paper_scenario().replace(reference=Scenario.from_dict({"name": "x", "reference": spec}).reference)
        curve = s.reference.curve(0.03, 0.0975)
        v, thd, vdot, _ = unicycle_reference(np.linspace(0, 30, 50), curve)
        assert np.allclose(vdot, 0.0, atol=1e-12)
        if spec["kind"] == "constant":
            assert np.allclose(v, 0.03 * 5.0) and np.allclose(thd, 0.03 * 2.0 / (2 * 0.0975))
        if spec["kind"] == "circle":
            x, y, _ = reference_pose(np.linspace(0, 30, 50), curve)
            assert np.allclose(np.hypot(x, y), 1.0)


def test_random_scenarios_are_reproducible_varied_and_valid():
    a = [sample_scenario(s) for s in range(30)]
    assert a == [sample_scenario(s) for s in range(30)]
    assert len({s.reference for s in a}) == 30
    assert any(s.events for s in a) and any(s.sensor_noise > 0 for s in a)
    kinds = {e.params[0][0] for s in a for e in s.events if e.params}
    assert kinds == {"M", "d", "J"}
    assert any(e.disturbance[1] != 0 for s in a for e in s.events)  # left wheel too
    assert any(min(e.disturbance) < 0 for s in a for e in s.events)  # both signs


def test_training_sampler_never_draws_heldout_seeds():
    sampler = RandomScenarios()
    rng = np.random.default_rng(0)
    seeds = [sampler(rng).seed for _ in range(50)]
    assert all(s < HELDOUT_SEEDS.start for s in seeds)


def test_objects_built_in_code_are_validated_like_files():
    from envs.reference_kinds import Circle, Lissajous
    from envs.scenarios import Event

    with pytest.raises(ValueError, match="start < end"):
        Event(5.0, 2.0)
    with pytest.raises(ValueError, match="unknown plant parameter"):
        Event(1.0, 2.0, params=(("mass", 3.0),))
    with pytest.raises(ValueError, match="disturbance"):
        Event(1.0, 2.0, disturbance=(float("nan"), 0.0))
    with pytest.raises(ValueError, match="amplitude"):
        Lissajous(amplitude=(1.0, float("inf")))
    with pytest.raises(ValueError, match="angular_rate"):
        Circle(radius=1.0, angular_rate=0.0)
    with pytest.raises(ValueError, match="after the episode ends"):
        paper_scenario().replace(events=(Event(70.0, 80.0),))
    assert Event(1, 2, agents=["leader"]).agents == ("leader",)  # lists become tuples: hashable, frozen


def test_a_yaml_alias_bomb_is_refused_before_it_expands(tmp_path):
    lines = ["name: bomb", "a: &a [x, x, x, x, x, x, x, x, x]"]
    for i in range(1, 9):
        prev, cur = chr(ord("a") + i - 1), chr(ord("a") + i)
        lines.append(f"{cur}: &{cur} [" + ", ".join([f"*{prev}"] * 9) + "]")
    path = tmp_path / "bomb.yaml"
    path.write_text("\n".join(lines) + "\n")
    assert path.stat().st_size < 600
    with pytest.raises(ValueError, match="aliases"):
        load_scenario(path)


def test_a_broken_json_file_is_named(tmp_path):
    path = tmp_path / "broken.json"
    path.write_text('{"name": "x", "duration": ')
    with pytest.raises(ValueError, match=r"broken\.json: not valid JSON"):
        load_scenario(path)
