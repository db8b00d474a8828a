"""Issue 19 item 3: ``lf-train``'s options come from one definition, :class:`agents.train_config.TrainConfig`."""

from __future__ import annotations

import argparse
import dataclasses
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from agents import train_cli
from agents.algorithms import ALGORITHMS
from agents.residual import RESIDUAL_LEVELS
from agents.train_config import AGENT_MODES, DEFINING, TrainConfig, check_choices_and_bounds, defining, flag, setting
from envs.scenarios import TASKS

ROOT = Path(__file__).resolve().parents[1]

#: Every flag ``lf-train --help`` listed before the flags were generated (main at 1f1daba), with their spelling.
FLAGS_BEFORE = {"-h", "--help", "--algo", "--agent", "--residual", "--residual-scale", "--residual-level", "--driver",
                "--scenario", "--task", "--suite", "--timesteps", "--seed", "--n-envs", "--hyperparams", "--interface",
                "--out", "--name", "--eval-freq", "--eval-episodes", "--checkpoint-freq", "--resume", "--tune",
                "--study", "--sweep", "--ray", "--no-progress", "--no-tensorboard"}


def _help() -> str:
    return train_cli.parser().format_help()


def _actions() -> dict[str, argparse.Action]:
    return {a.dest: a for a in train_cli.parser()._actions}


def test_help_lists_all_six_algorithms_and_every_field() -> None:
    text = _help()
    assert len(ALGORITHMS) == 6 and "{" + ",".join(ALGORITHMS) + "}" in text
    assert "PPO, SAC or TD3" not in text and "default sac" not in text
    fields = [f.name for f in dataclasses.fields(TrainConfig)]
    cli = [f.name for f in train_cli.option_fields()]
    assert cli == [f for f in fields if f != "command"]  # command is the command line itself, recorded
    for field in train_cli.option_fields():
        assert flag(field) in text, field.name


def test_every_flag_keeps_its_spelling() -> None:
    flags = {s for a in train_cli.parser()._actions for s in a.option_strings}
    # the new flags: TrainConfig.print_validation, TrainConfig.trainer
    assert flags == FLAGS_BEFORE | {"--no-print-validation", "--trainer"}


def test_choices_come_from_the_constants() -> None:
    actions = _actions()
    for dest, constant in (("algo", ALGORITHMS), ("agent", AGENT_MODES), ("task", TASKS),
                           ("residual_level", RESIDUAL_LEVELS)):
        assert actions[dest].choices == list(constant), dest


def test_help_lines_are_the_field_docstrings_with_their_defaults() -> None:
    actions = _actions()
    docs = train_cli.field_docs(TrainConfig)
    assert set(docs) == {f.name for f in dataclasses.fields(TrainConfig)}  # every field has a docstring
    assert "the RL algorithm" in str(actions["algo"].help) and "(default: ppo)" in str(actions["algo"].help)
    assert str(actions["out"].help).endswith("(default: runs)")
    assert actions["progress_bar"].help == "do not show SB3's progress bar"
    assert "--driver" in str(actions["agent"].help)  # a ``field`` in a docstring is its flag in --help
    text = _help()
    assert "``" not in text and ":mod:" not in text and ":class:" not in text  # no reST in --help


def test_the_default_algorithm_is_the_shipped_one() -> None:
    shipped = yaml.safe_load((ROOT / "agents" / "shipped.yml").read_text())
    assert {cfg["algo"] for cfg in shipped.values()} == {TrainConfig().algo} == {"ppo"}


def test_defining_is_derived_in_the_order_meta_json_records() -> None:
    assert DEFINING == ("algo", "agent", "residual", "residual_scale", "driver", "scenario", "suite", "timesteps",
                        "seed", "n_envs", "hyperparams", "interface", "eval_freq", "eval_episodes", "checkpoint_freq",
                        "task", "residual_level", "trainer")


def test_no_flag_given_is_the_dataclass_default_and_flags_reach_their_fields() -> None:
    parser = train_cli.parser()
    args = parser.parse_args([])
    assert all(getattr(args, f.name) is None for f in train_cli.option_fields())  # resume tells given from default
    assert train_cli.config_from_args(args, []) == TrainConfig(command="python train.py")
    argv = ["--no-progress", "--no-print-validation", "--hyperparams", "gamma=0.9", "--interface", "reward=log",
            "--n-envs", "3", "--residual-scale", "0.1", "--out", "elsewhere"]
    config = train_cli.config_from_args(parser.parse_args(argv), argv)
    assert (config.progress_bar, config.tensorboard, config.print_validation) == (False, True, False)
    assert config.hyperparams == {"gamma": 0.9} and config.interface == {"reward": "log"}
    assert (config.n_envs, config.residual_scale, config.out) == (3, 0.1, Path("elsewhere"))


@pytest.mark.parametrize(("argv", "pattern"), [
    (["--algo", "a2c"], "argument --algo: invalid choice: 'a2c'"),
    (["--agent", "everyone"], "argument --agent: invalid choice"),
    (["--task", "platoon"], "argument --task: invalid choice"),
    (["--residual-level", "force"], "argument --residual-level: invalid choice"),
    (["--seed", "-1"], "argument --seed: must be an integer >= 0"),
    (["--eval-freq", "x"], "argument --eval-freq: must be an integer"),
    (["--residual-scale", "0"], "argument --residual-scale: must be a positive finite number"),
    (["--no-progress", "yes"], "unrecognized arguments: yes"),
])
def test_a_bad_value_is_one_line_naming_its_flag(argv: list[str], pattern: str,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as stop:
        train_cli.parser().parse_args(argv)
    assert stop.value.code == 2
    [line] = capsys.readouterr().err.strip().splitlines()
    assert line.startswith("lf-train: error: ") and pattern in line, line


def test_a_config_in_code_is_checked_against_the_same_choices_and_bounds() -> None:
    check_choices_and_bounds(TrainConfig())
    for kw, message in ((dict(algo="a2c"), "--algo must be one of ppo, sac, td3, recurrentppo, tqc, crossq"),
                        (dict(task="platoon"), "--task must be one of wheel_speed, formation"),
                        (dict(timesteps=0), "--timesteps must be a positive integer, got 0"),
                        (dict(eval_freq=True), "--eval-freq must be an integer >= 0, got True"),
                        (dict(residual_scale=float("inf")), "--residual-scale must be a positive number")):
        with pytest.raises(ValueError, match=message):
            check_choices_and_bounds(TrainConfig(**kw))
    check_choices_and_bounds(TrainConfig(timesteps=None, n_envs=None))  # None: from the hyperparameter file


def test_a_new_field_reaches_the_cli_by_construction() -> None:
    @dataclasses.dataclass
    class Extended(TrainConfig):
        horizon_steps: int = defining(7, bound="positive", metavar="N")
        """Steps of look-ahead, in control steps."""
        colour: str = defining("blue", choices=("blue", "red"))
        """Colour of the robots."""
        quiet_mode: bool = setting(True)
        """Talk while training."""

    parser = train_cli.parser(Extended)
    actions = {a.dest: a for a in parser._actions}
    assert actions["horizon_steps"].help == "steps of look-ahead, in control steps (default: 7)"
    assert actions["colour"].choices == ["blue", "red"]
    assert actions["quiet_mode"].option_strings == ["--no-quiet-mode"]
    args = parser.parse_args(["--horizon-steps", "3", "--colour", "red", "--no-quiet-mode"])
    assert (args.horizon_steps, args.colour, args.quiet_mode) == (3, "red", False)
    assert "horizon_steps" in {f.name for f in dataclasses.fields(Extended) if f.metadata["defining"]}


def test_a_field_without_a_docstring_or_a_reading_fails_the_parser_by_name() -> None:
    @dataclasses.dataclass
    class Undocumented(TrainConfig):
        knob: int = defining(1, bound="positive")

    with pytest.raises(TypeError, match="Undocumented.knob has no docstring"):
        train_cli.parser(Undocumented)

    @dataclasses.dataclass
    class Unbounded(TrainConfig):
        knob: int = defining(1)
        """A number of things."""

    with pytest.raises(TypeError, match="knob: a int option needs a bound"):
        train_cli.parser(Unbounded)

    @dataclasses.dataclass
    class Listed(TrainConfig):
        knob: list = defining(None)
        """Several things."""

    with pytest.raises(TypeError, match="knob: no command-line reading"):
        train_cli.parser(Listed)


def test_the_cli_imports_neither_torch_nor_stable_baselines3() -> None:
    """``lf-train --help`` and a refused flag answer without the training stack's imports (seconds)."""
    code = "import sys, agents.train_cli; print(sorted({'torch', 'stable_baselines3'} & set(sys.modules)))"
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0 and proc.stdout.strip() == "[]", proc.stderr
