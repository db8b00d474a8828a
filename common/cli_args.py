"""argparse value types shared by the command-line tools: a bad value is one line naming the flag."""

from __future__ import annotations

import argparse
from collections.abc import Callable
from typing import NoReturn

#: Most noise seeds per scenario an evaluation runs (``--seeds``): every seed is an episode and a cell file.
MAX_SEEDS = 1000


def positive_int(text: str) -> int:
    """An integer >= 1."""
    return _int_at_least(text, 1)


def nonnegative_int(text: str) -> int:
    """An integer >= 0."""
    return _int_at_least(text, 0)


def seed_count(text: str) -> int:
    """``--seeds``: an integer in [1, [`MAX_SEEDS`][]]."""
    return _int_at_least(text, 1, MAX_SEEDS)


def int_between(lo: int, hi: int) -> Callable[[str], int]:
    """An argparse type: an integer in [``lo``, ``hi``] (``--followers``: ``int_between(0, MAX_FOLLOWERS)``)."""
    def parse(text: str) -> int:
        return _int_at_least(text, lo, hi)

    return parse


def _int_at_least(text: str, lo: int, hi: int | None = None) -> int:
    if len(text) > 30:  # int() of a 5 000-digit text raises; no count of this project is that long
        raise argparse.ArgumentTypeError(f"must be an integer of at most 30 characters, got {len(text):,}")
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer, got {text!r}") from None
    if value < lo:
        raise argparse.ArgumentTypeError(f"must be an integer >= {lo}, got {value}")
    if hi is not None and value > hi:
        raise argparse.ArgumentTypeError(f"must be at most {hi:,}, got {value:,}")
    return value


def positive_float(text: str) -> float:
    """A finite number > 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number, got {text!r}") from None
    if not (value > 0 and value != float("inf")):
        raise argparse.ArgumentTypeError(f"must be a positive finite number, got {text!r}")
    return value


def fraction(text: str) -> float:
    """A success tolerance: a finite number > 0 and at most 10 (a fraction of the task's scale)."""
    value = positive_float(text)
    if value > 10:
        raise argparse.ArgumentTypeError(f"must be a fraction of the reference's scale (0 < x <= 10), got {text!r}")
    return value


def policy_pair(text: str) -> tuple[str, str]:
    """``X,Y``: two different policy names."""
    names = [t.strip() for t in text.split(",")]
    if len(names) != 2 or not all(names) or names[0] == names[1]:
        raise argparse.ArgumentTypeError(f"must be two different policy names X,Y, got {text!r}")
    return names[0], names[1]


def shard(text: str) -> tuple[int, int]:
    """``i/N`` with 0 <= i < N: shard i of N."""
    i, sep, n = text.partition("/")
    try:
        index, count = int(i), int(n)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be i/N (e.g. 0/4), got {text!r}") from None
    if not sep or count < 1 or not 0 <= index < count:
        raise argparse.ArgumentTypeError(f"must be i/N with 0 <= i < N, got {text!r}")
    return index, count


class OneLineParser(argparse.ArgumentParser):
    """``ArgumentParser`` whose errors are one line (``prog: error: … (see --help)``), not a usage block."""

    def error(self, message: str) -> NoReturn:  # noqa: D102
        self.exit(2, f"{self.prog}: error: {message} (see --help)\n")
