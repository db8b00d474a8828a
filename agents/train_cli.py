r"""``lf-train`` / ``python train.py``: train an RL policy (SB3 or sb3-contrib) on the leader–follower chain.

Examples::

    lf-train --interface observation=tracking action=accel reward=log   # the shipped design (PPO, shared)
    lf-train --algo sac --agent leader --timesteps 200000    # the leader learns; followers run neurorobust
    lf-train --algo sac --residual neurorobust               # the residual policy neurorobust+sac
    lf-train --resume runs/ppo_shared_random_s0_20261213-150000
    lf-train --trainer batched --interface observation=tracking action=accel reward=log  # 512 slots at once
    lf-train --tune 20 --timesteps 300000                    # Optuna search, validation seeds only
    lf-train --agent follower --driver pid --task formation --residual formation:pid \
             --residual-level command --interface action=torque   # a learned correction of the formation law
    lf-train --sweep sweep.yml --ray auto                    # a sweep as Ray Tune trials (agents/sweep.py)
    lf-train --sweep sweep.yml --resume runs/small           # finish a killed sweep

Hyperparameters come from ``agents/hyperparams/<algo>.yml``; ``--hyperparams key=value``
overrides them (unknown keys and bad values are refused).  ``--resume RUN`` continues a killed
run with the configuration recorded in its meta.json; a flag that would change it is refused.
Each validation's score (lower is better: the wheel-speed RMSE [rad/s], or the slot error [m] of the
formation task) is printed as training goes, the final and best ones and the run folder at the end;
evaluate it with
``lf-evaluate --policy ALGO:RUN_FOLDER --suite heldout`` (e.g. ``ppo:runs/ppo_shared_random_s0_…``).

The run's options are generated from [`agents.train_config.TrainConfig`][] ([`parser`][]):
a field is a flag, its docstring the flag's help, so an option is written once.
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import inspect
import re
import shlex
import sys
import textwrap
import types
import typing
from pathlib import Path
from typing import Any

from agents.train_config import TrainConfig, flag
from common.cli_args import OneLineParser, nonnegative_int, positive_float, positive_int

#: How a number field's ``bound`` reads its value on the command line (one line naming the flag otherwise).
_READERS: dict[tuple[type, str | None], Any] = {(int, "positive"): positive_int, (int, "nonnegative"): nonnegative_int,
                                                (float, "positive"): positive_float}


def option_fields(config: type = TrainConfig) -> list[dataclasses.Field[Any]]:
    """The fields of ``config`` that are flags ([`TrainConfig`][agents.train_config.TrainConfig]: not ``command``)."""
    return [f for f in dataclasses.fields(config) if f.metadata["cli"]]


def field_docs(cls: type) -> dict[str, str]:
    """The docstring of each field of dataclass ``cls`` and its bases (the string after its annotation), on one line."""
    docs: dict[str, str] = {}
    for klass in reversed([k for k in cls.__mro__ if dataclasses.is_dataclass(k)]):
        body = ast.parse(textwrap.dedent(inspect.getsource(klass))).body[0]
        assert isinstance(body, ast.ClassDef)
        for node, after in zip(body.body, body.body[1:], strict=False):
            if isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name) and isinstance(after, ast.Expr) \
                    and isinstance(after.value, ast.Constant) and isinstance(after.value.value, str):
                docs[node.target.id] = " ".join(after.value.value.split())
    return docs


def _plain(doc: str, flags: dict[str, str]) -> str:
    """A field docstring as a help line: a quoted field name becomes its flag (``flags``), reST markup goes.

    (First letter lowercase unless the first word is an acronym, no final period, ``%`` escaped.)
    """
    text = re.sub(r"``([^`]*)``", lambda m: flags.get(m[1], m[1]), doc)
    text = re.sub(r":\w+:`~?([^`]*)`", r"\1", text).rstrip(".")
    first = text.split(" ", 1)[0]
    if first[:1].isupper() and not first[1:2].isupper():
        text = text[0].lower() + text[1:]
    return text.replace("%", "%%")


def _value_type(hint: Any) -> Any:
    """``X`` of ``X``, ``X | None`` or ``dict[...]`` (then ``dict``)."""
    if typing.get_origin(hint) in (typing.Union, types.UnionType):
        (hint,) = [a for a in typing.get_args(hint) if a is not type(None)]
    return typing.get_origin(hint) or hint


def _argument(field: dataclasses.Field[Any], hint: Any, help_text: str) -> dict[str, Any]:
    """``add_argument`` keywords of a field (default None: resume tells a given flag from a default)."""
    kind, meta = _value_type(hint), field.metadata
    if kind is bool:
        if field.default is not True:
            raise TypeError(f"{field.name}: a bool option must default to True (the flag turns it off)")
        return dict(dest=field.name, action="store_false", default=None, help="do not " + help_text)
    kw: dict[str, Any] = dict(dest=field.name, default=None, metavar=meta.get("metavar"))
    if field.default is not None and field.default is not dataclasses.MISSING:
        help_text = f"{help_text} (default: {field.default})"
    if kind is dict:
        kw.update(nargs="*", metavar=meta.get("metavar") or "KEY=VALUE")
    elif kind in (int, float):
        if (kind, meta.get("bound")) not in _READERS:
            raise TypeError(f"{field.name}: a {kind.__name__} option needs a bound of "
                            f"{[b for k, b in _READERS if k is kind]}")
        kw["type"] = _READERS[kind, meta["bound"]]
    elif kind is Path:
        kw["type"] = Path
    elif kind is not str:
        raise TypeError(f"{field.name}: no command-line reading for {hint}")
    if meta.get("choices") is not None:
        kw.update(choices=list(meta["choices"]), metavar=None)
    return dict(kw, help=help_text)


def add_options(group: Any, config: type = TrainConfig) -> None:
    """One flag per [`option_fields`][] field of dataclass ``config`` on ``group`` (a parser or argument group).

    ``TypeError`` naming the field when one has no docstring or no command-line reading (a field type
    other than str, Path, a bounded int or float, a dict of ``KEY=VALUE`` items, or a bool switch).
    """
    hints, docs = typing.get_type_hints(config), field_docs(config)
    fields = option_fields(config)
    flags = {f.name: flag(f) for f in fields}
    for field in fields:
        if not docs.get(field.name):
            raise TypeError(f"{config.__name__}.{field.name} has no docstring: it is the help of {flags[field.name]}")
        group.add_argument(flags[field.name], **_argument(field, hints[field.name], _plain(docs[field.name], flags)))


def parser(config: type = TrainConfig) -> argparse.ArgumentParser:
    """The command line: one flag per [`option_fields`][] field of ``config``, then the search and sweep modes."""
    description = re.sub(r":\w+:`~?([^`]*)`", r"\1", (__doc__ or "").replace("``", ""))
    p = OneLineParser(prog="lf-train", description=description, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_options(p.add_argument_group("options of the run (agents.train_config.TrainConfig)"), config)
    modes = p.add_argument_group("search and sweeps")
    modes.add_argument("--tune", type=positive_int, default=None, metavar="N",
                       help="run N Optuna trials (validation seeds only) instead of one run; see agents/tuning.py")
    modes.add_argument("--study", default=None, metavar="NAME",
                       help="study name for --tune, its folder under --out (default tune_POLICY_AGENT); a killed "
                            "search resumes from its journal")
    modes.add_argument("--sweep", type=Path, default=None, metavar="FILE",
                       help="run the sweep of FILE on Ray Tune (agents/sweep.py; FILE sets the run options: of the "
                            "flags above only --out and --resume apply); with --resume DIR, finish that sweep")
    modes.add_argument("--ray", nargs="?", const="local", default=None, metavar="ADDRESS",
                       help="the Ray cluster of --sweep: 'local' (default: started for the sweep), 'auto' or "
                            "ray://HOST:PORT")
    return p


def config_from_args(args: argparse.Namespace, argv: list[str]) -> TrainConfig:
    """The TrainConfig the flags ask for (from the run's meta.json when resuming)."""
    from agents.hyperparameters import parse_override

    hints = typing.get_type_hints(TrainConfig)
    given: dict[str, Any] = {}
    for field in option_fields():
        value = getattr(args, field.name)
        if value is not None and _value_type(hints[field.name]) is dict:
            value = dict(parse_override(item, flag(field)) for item in value)  # KEY=VALUE items, YAML values
        if value is not None:
            given[field.name] = value
    given["command"] = shlex.join(["python", "train.py", *argv])
    resume = given.pop("resume", None)
    if resume is not None:
        from agents.training import resume_config

        return resume_config(resume, **given)
    return TrainConfig(**given)


def main(argv: list[str] | None = None) -> int:
    """Entry point: one line on stderr and exit status 1 for a user mistake (2 for a flag argparse refuses)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    args = parser().parse_args(argv)
    try:
        from agents.training import train

        if args.sweep is not None:
            from agents.sweep import run_sweep

            print(run_sweep(args.sweep, args.out or TrainConfig.out, args.ray, args.resume))
            return 0
        if args.ray is not None:
            raise ValueError("--ray runs a --sweep; a single run trains in this process")
        config = config_from_args(args, argv)
        if args.tune is not None:
            if args.resume is not None:
                raise ValueError("--tune and --resume cannot be combined (a study resumes from its journal)")
            from agents.tuning import tune

            print(tune(config, args.tune, args.study))
            return 0
        if config.trainer == "batched":
            from agents.batched_trainer import train_batched

            run = train_batched(config)
        else:
            run = train(config)
    except ValueError as err:
        raise SystemExit(f"lf-train: {err}") from None
    from agents.validation import summary

    for line in summary(run):
        print(line)
    print(run)
    return 0
