"""The MARL examples' command line: one flag per field of their ``Options`` dataclass, each value checked.

Counts (``--n-envs``, ``--n-steps``, ``--frames``, ``--frames-per-batch``, ``--minibatch``, …) are integers
>= 1, ``--seed`` an integer >= 0, ``--minutes`` a finite number > 0, ``--out`` a folder (not an existing
file) and ``--scenario`` ``random`` or a scenario that loads; anything else is one line
(``prog: error: argument --n-envs: must be an integer >= 1, got 0 (see --help)``), before any library is
imported or anything is trained.
"""

from __future__ import annotations

import argparse
import dataclasses
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from common.cli_args import OneLineParser, nonnegative_int, positive_float, positive_int


def _folder(text: str) -> Path:
    path = Path(text)
    if path.exists() and not path.is_dir():
        raise argparse.ArgumentTypeError(f"{text} is a file, not a folder")
    return path


def _type(field: dataclasses.Field[Any]) -> Any:
    if field.name == "seed":
        return nonnegative_int
    if isinstance(field.default, bool):
        raise TypeError(f"{field.name}: a bool option needs its own flag")
    if isinstance(field.default, int):
        return positive_int
    if isinstance(field.default, float):
        return positive_float
    if isinstance(field.default, Path):
        return _folder
    return str


def parse_options(options: type, argv: Sequence[str] | None, description: str,
                  choices: dict[str, Sequence[str]] | None = None) -> Any:
    """An ``options`` instance from the command line ``argv``; a bad value exits with one line (status 2)."""
    parser = OneLineParser(description=description)
    for field in dataclasses.fields(options):
        extra: dict[str, Any] = {"choices": list(choices[field.name])} if choices and field.name in choices else {}
        parser.add_argument(f"--{field.name.replace('_', '-')}", type=_type(field), default=field.default, **extra)
    args = parser.parse_args(argv)
    scenario = getattr(args, "scenario", "random")
    if scenario != "random":
        from envs.scenarios import load_scenario

        try:
            load_scenario(scenario)
        except (ValueError, OSError) as err:
            parser.error(f"argument --scenario: {err}")
    return options(**vars(args))
