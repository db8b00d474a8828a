"""Run any policy on any scenario or suite and print the leaderboard.

Examples::

    python evaluate.py --policy neurorobust --scenario paper
    python evaluate.py --policy all --suite robustness --out results/robustness
    python evaluate.py --policy pid,adrc --scenario my_scenario.yaml --seeds 5 --out results/mine --resume

The primary score (lower is better) is the mean tracking RMSE over all robots and wheels,
each robot against its own target; see ``evaluation/scoring.py``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import controllers
from envs.scenarios import load_scenario
from evaluation.suites import Suite, SuiteEntry, available_suites, load_suite


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    """The command line."""
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--policy", required=True,
                   help="a registered name, a comma-separated list, or 'all' (every controller and trained agent)")
    p.add_argument("--scenario", action="append", default=[],
                   help="built-in scenario name or a .yaml/.json file (repeatable)")
    p.add_argument("--suite", action="append", default=[], choices=available_suites(),
                   help="a named suite (repeatable)")
    p.add_argument("--seeds", type=int, default=1,
                   help="noise seeds per scenario with sensor noise (default 1; noise-free scenarios run once)")
    p.add_argument("--followers", type=int, default=None, help="override the chain length of every scenario")
    p.add_argument("--out", type=Path, default=None, help="folder for results.json, leaderboard.md/.csv and figures")
    p.add_argument("--resume", action="store_true", help="skip episodes already in OUT/results.json")
    p.add_argument("--figures", default="first",
                   help="policies whose paper Figures 3-7 are drawn on each suite's first scenario (comma list, "
                        "'all', 'none'; default 'first': neurorobust if evaluated, else the first policy)")
    p.add_argument("--chunk", type=int, default=256, help="most episodes per batch")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--allow-unverified-models", action="store_true",
                   help="load shipped RL models even if their sha256 does not match (they are pickles: only for "
                        "files you trust)")
    return p.parse_args(argv)


def resolve_policies(spec: str) -> list[str]:
    """Policy names from ``--policy``."""
    import agents  # registers the trained agents shipped in agents/pretrained

    if spec == "all":
        return controllers.available()
    names = [s.strip() for s in spec.split(",") if s.strip()]
    try:
        names = [agents.register_path(n) if ":" in n else n for n in names]
    except ValueError as err:
        raise SystemExit(f"evaluate.py: {err}") from None
    unknown = [n for n in names if n not in controllers.available()]
    if unknown or not names:
        raise SystemExit(f"evaluate.py: unknown policy {unknown or spec!r}; "
                         f"available: {', '.join(controllers.available())}")
    return names


def main(argv: list[str] | None = None) -> int:
    """Entry point."""
    args = parse_args(argv)
    from rich.console import Console

    import agents

    agents.ALLOW_UNVERIFIED = args.allow_unverified_models

    from evaluation.runner import RunConfig, Runner

    console = Console(width=None if sys.stdout.isatty() else 200)
    policies = resolve_policies(args.policy)
    suites = [load_suite(name, args.followers) for name in args.suite]
    if args.scenario:
        try:
            scenarios = [load_scenario(s) for s in args.scenario]
        except ValueError as err:
            raise SystemExit(f"evaluate.py: {err}") from None
        if args.followers is not None:
            scenarios = [s.replace(followers=args.followers) for s in scenarios]
        suites.append(Suite("scenarios", 0, "scenarios given on the command line",
                            tuple(SuiteEntry(s) for s in scenarios)))
    if not suites:
        raise SystemExit("evaluate.py: give --scenario NAME|FILE or --suite NAME")
    first = ["neurorobust"] if "neurorobust" in policies else policies[:1]
    figures_for = {"first": first, "all": policies, "none": []}.get(
        args.figures, [p.strip() for p in args.figures.split(",")])
    config = RunConfig(policies, suites, args.seeds, args.out, args.resume, args.chunk, figures_for)
    if args.quiet:
        runner = Runner(config)
        runner.run()
    else:
        from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

        with Progress(TextColumn("{task.description}"), BarColumn(), TextColumn("{task.percentage:>3.0f}%"),
                      TimeElapsedColumn(), console=console, transient=True) as bar:
            tasks: dict[str, Any] = {}

            def progress(label: str, k: int, total: int) -> None:
                if label not in tasks:
                    tasks[label] = bar.add_task(label, total=total)
                if k % 50 == 0 or k == total:
                    bar.update(tasks[label], completed=k)

            runner = Runner(config, progress)
            runner.run()
    from evaluation.leaderboard import rich_table
    from evaluation.report import agent_table

    for suite, rows in runner.leaderboards().items():
        console.print(rich_table(rows, suite))
        if suite == "scenarios" or len(runner.records) <= 4 * len(policies):
            console.print(agent_table(runner.records, suite))
    if args.out is not None:
        console.print(f"results in {args.out}/ (results.json, leaderboard.md, leaderboard.csv, figures)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
