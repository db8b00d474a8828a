"""``lf-evaluate`` / ``python evaluate.py``: run any policy on any scenario or suite, print the leaderboard.

Examples::

    lf-evaluate --policy neurorobust --scenario paper
    lf-evaluate --policy all --suite robustness --out results/robustness
    lf-evaluate --policy pid,adrc --scenario my_scenario.yaml --seeds 5 --out results/mine --resume
    lf-evaluate --policy sac:runs/my_run --suite heldout                # a trained model (ALGO:PATH)
    lf-evaluate --policy my_pkg.my_module:MyController --scenario paper   # your own controller class
    lf-evaluate --policy formation:neurorobust,neurorobust --scenario formation   # formation keeping vs wheel replay
    lf-evaluate --policy formation:all,neurorobust --suite formation --out results/formation
    lf-evaluate --policy all --suite heldout --seeds 2 --out results/h --ray          # cells as Ray tasks
    lf-evaluate --policy all --suite heldout --out results/h --resume --shard 3/8     # one job of a SLURM array
    lf-evaluate --recompute docs/results/heldout --out results/heldout-again          # tables from records, no run

The primary score (lower is better) is the mean tracking RMSE over all robots and wheels,
each robot against its own target; see ``evaluation/scoring.py``.  A user mistake (an unknown
policy, a bad scenario file, an output folder that cannot be written) ends with one line on
stderr and exit status 1, before anything is simulated.  Ctrl-C ends with one line (how many cells
of the run are kept and the command that resumes it) and exit status 130; the tables written before
it say they are partial.
"""

from __future__ import annotations

import argparse
import os
import re
import shlex
import sys
from pathlib import Path
from typing import Any

from common.cli_args import OneLineParser, fraction, int_between, policy_pair, positive_int, seed_count, shard
from envs.scenarios import MAX_FOLLOWERS
from evaluation.suites import available_suites

PROG = "lf-evaluate"

#: Shortest estimated run [s] whose estimate is printed before it starts (a paper scenario takes seconds).
ESTIMATE_FROM_S = 10.0

#: The name of the suite that the ``--scenario`` arguments form (its cells' key and files: leaderboard_scenarios.png).
ADHOC = "scenarios"

#: Exit status after Ctrl-C (128 + SIGINT, what a shell reports for a process ended by it).
INTERRUPTED = 130


class Interrupted(Exception):
    """Ctrl-C during a run: the one line to print (cells kept, how to resume)."""


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    """The command line."""
    p = OneLineParser(prog=PROG, description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--policy", default=None,
                   help="a registered name, ALGO:PATH (a trained model), module:Class (your controller; "
                        "module:Class(k=2.0) passes it options, Python literals), "
                        "formation:NAME (the l–ψ formation law over wheel controller NAME), a comma-separated list, "
                        "'all' (every registered policy) or 'formation:all' (the law over every wheel controller, and "
                        "the models trained for the formation task)")
    p.add_argument("--recompute", type=Path, default=None, metavar="DIR",
                   help="remake every table and figure of DIR (an earlier --out) from its records.jsonl.gz, "
                        "simulating nothing, into --out NEW (printed only without --out); --success-tolerance "
                        "and --compare apply, the options that choose what to simulate do not")
    p.add_argument("--scenario", action="append", default=[],
                   help="built-in scenario name or a .yaml/.json file (repeatable)")
    p.add_argument("--suite", action="append", default=[], choices=available_suites(),
                   help="a named suite (repeatable)")
    p.add_argument("--seeds", type=seed_count, default=1,
                   help="noise seeds per scenario with sensor noise (default 1; noise-free scenarios run once)")
    p.add_argument("--followers", type=int_between(0, MAX_FOLLOWERS), default=None,
                   help="override the chain length of every scenario")
    p.add_argument("--out", type=Path, default=None, help="folder for results.json, leaderboard.md/.csv and figures")
    group = p.add_mutually_exclusive_group()
    group.add_argument("--resume", action="store_true",
                       help="continue OUT: skip the cells already recorded there (stale ones are re-run)")
    group.add_argument("--overwrite", action="store_true", help="replace this project's result files in OUT")
    p.add_argument("--figures", nargs="?", const="all", default="first", metavar="WHICH",
                   help="policies whose paper Figures 3-7 (formation scenarios: paths, errors, animation) are drawn "
                        "into OUT/figures/ on each suite's first scenario, only with --out (comma list, 'all', "
                        "'none'; bare --figures: all; default 'first', drawn whenever --out is given: "
                        "formation:neurorobust or neurorobust if evaluated, else the first policy)")
    p.add_argument("--chunk", type=positive_int, default=256, help="most episodes per batch")
    p.add_argument("--success-tolerance", type=fraction, default=None, metavar="FRACTION",
                   help="an episode succeeds when it does not diverge and its score is at most FRACTION of the "
                        "reference's RMS wheel speed (formation: of the robot's width, and no collision); default: "
                        "each suite's (0.02; formation 0.25), see evaluation/success.py")
    p.add_argument("--compare", action="append", default=[], type=policy_pair, metavar="X,Y",
                   help="also compare X and Y paired, episode by episode, on every suite (the top five always "
                        "are): P(X better than Y) and the IQM difference with CIs (repeatable)")
    p.add_argument("--ray", nargs="?", const="local", default=None, metavar="ADDRESS",
                   help="run the cells as Ray tasks: a local Ray for the run (default 'local'), 'auto' (this "
                        "machine's cluster) or ray://HOST:PORT; needs the ray extra")
    p.add_argument("--shard", type=shard, default=None, metavar="I/N",
                   help="run only the cells of shard I of N (their key's sha256 modulo N), e.g. one per job of a "
                        "SLURM array into a shared --out; a last run with --resume and no --shard merges them")
    p.add_argument("--quiet", action="store_true",
                   help="no progress on stderr (default: a bar on a terminal, else a line every 15 s and per policy)")
    p.add_argument("--allow-unverified-models", action="store_true",
                   help="deprecated, does nothing: models are loaded without unpickling anything (agents/loading.py)")
    p.add_argument("--plugin-timeout", type=float, default=60.0, metavar="SECONDS",
                   help="most seconds one call into a plug-in (module:Class, an entry point) may take: building it, "
                        "reset, act; past it the call fails (its episodes are scored failed). 0: no limit (a "
                        "debugger in your act). Built-in controllers are not timed (default 60)")
    p.add_argument("--threads", default=None, metavar="N|auto",
                   help="threads of the batched core for batches of 256 episodes or more: N (1: one thread) or "
                        "'auto', measured at run time from what is free (default: the LF_THREADS environment "
                        "variable, else auto); results are the same bit for bit")
    return p.parse_args(argv)


def resolve_policies(spec: str) -> list[str]:
    """Policy names from ``--policy`` (registering ``ALGO:PATH`` and ``module:Class`` specs)."""
    from policies import registry

    if spec == "all":
        return [n for n in registry.available(aliases=False) if registry.task(n) == "wheel_speed"]
    names = [s.strip() for s in re.split(r",(?![^()]*\))", spec) if s.strip()]  # not inside a plug-in's (k=v, ...)
    if not names:
        raise ValueError(f"--policy {spec!r} names no policy")
    out: list[str] = []
    for n in names:
        for name in registry.formation_policies() if n == f"{registry.FORMATION_PREFIX}:all" else [registry.resolve(n)]:
            name = registry.canonical(name)  # an alias is its target's row, never a second one
            if name not in out:
                out.append(name)
    return out


def figure_policies(spec: str, policies: list[str]) -> list[str]:
    """The policies ``--figures`` asks for; a name not being evaluated is an error."""
    if spec == "first":
        preferred: list[str] = [p for p in ("formation:neurorobust", "neurorobust") if p in policies]
        return preferred[:1] or policies[:1]
    if spec == "all":
        return list(policies)
    if spec == "none":
        return []
    names = [p.strip() for p in re.split(r",(?![^()]*\))", spec) if p.strip()]
    unknown = [n for n in names if n not in policies]
    if unknown or not names:
        raise ValueError(f"--figures {spec!r}: {unknown or 'no policy'} not among the evaluated policies "
                         f"({', '.join(policies)}); use first, all, none or a comma list of them")
    return names


def title(board: str, suites: list[Any]) -> str:
    """What the terminal calls a table: the ad-hoc suite by its scenarios (``paper``; ``a, b, c and 2 more``)."""
    name, sep, rest = board.partition(" (episode set ")
    adhoc = next((s for s in suites if s.name == ADHOC), None)
    if name != ADHOC or adhoc is None:
        return board
    names = [e.scenario.name for e in adhoc.entries]
    shown = ", ".join(names[:3]) + (f" and {len(names) - 3} more" if len(names) > 3 else "")
    return shown + (f" (episode set {rest}" if sep else "")


def compare_pairs(pairs: list[tuple[str, str]], policies: list[str]) -> list[tuple[str, str]]:
    """``--compare`` pairs by their rows' names (aliases resolved); a name not evaluated, or X with itself, raises."""
    from policies import registry

    out = []
    for x, y in pairs:
        names = []
        for n in (x, y):
            try:
                name = registry.canonical(registry.resolve(n))
            except ValueError as err:
                raise ValueError(f"--compare {x},{y}: {err}") from None
            if name not in policies:
                raise ValueError(f"--compare {x},{y}: {n} is not among the evaluated policies ({', '.join(policies)})")
            names.append(name)
        if names[0] == names[1]:
            raise ValueError(f"--compare {x},{y} compares {names[0]} with itself (an alias is its target's row); "
                             f"name two different policies")
        out.append((names[0], names[1]))
    return out


def build_suites(args: argparse.Namespace) -> list[Any]:
    """The suites of the run: named suites, then the ``--scenario`` arguments as the suite ``scenarios``."""
    from envs.scenarios import load_scenario
    from evaluation.suites import Suite, SuiteEntry, load_suite

    suites = [load_suite(name, args.followers) for name in args.suite]
    if args.scenario:
        named = [s for s in args.scenario if s in available_suites() and not Path(s).exists()]
        try:
            scenarios = [load_scenario(s) for s in args.scenario]
        except ValueError as err:
            if named:  # `--scenario robustness`: a suite's name given as a scenario
                raise ValueError(f"{err}; {named[0]!r} is a suite: --suite {named[0]}") from None
            raise
        if args.followers is not None:
            scenarios = [s.replace(followers=args.followers) for s in scenarios]
        suites.append(Suite(ADHOC, 0, "scenarios given on the command line",
                            tuple(SuiteEntry(s) for s in scenarios)))
    if not suites:
        raise ValueError("give --scenario NAME|FILE or --suite NAME")
    return suites


def _run_with_progress(runner: Any, console: Any) -> None:
    """Run with the progress on stderr (policy, episodes done, rate, time left: [`harness.progress`][])."""
    from harness.progress import EvaluationProgress

    with EvaluationProgress(runner.config.policies) as progress:
        runner.progress = progress
        runner.run()


def recompute(args: argparse.Namespace) -> int:
    """``--recompute DIR``: print (and with ``--out`` write) DIR's tables remade from its records."""
    from rich.console import Console

    from evaluation.leaderboard import rich_table
    from harness.recompute import recompute as remake

    given = [flag for flag, value in (("--policy", args.policy), ("--suite", args.suite),
                                      ("--scenario", args.scenario), ("--seeds", args.seeds != 1),
                                      ("--followers", args.followers is not None), ("--resume", args.resume),
                                      ("--shard", args.shard), ("--ray", args.ray),
                                      ("--figures", args.figures != "first")) if value]
    if given:
        raise ValueError(f"--recompute remakes {args.recompute}'s tables from its records, simulating nothing: "
                         f"{', '.join(given)} do{'es' if len(given) == 1 else ''} not apply")
    console = Console(width=None if sys.stdout.isatty() else 200)
    boards, notices = remake(args.recompute, args.out, args.overwrite, args.success_tolerance, args.compare)
    for suite, rows in boards.items():
        console.print(rich_table(rows, suite))
    for notice in notices:
        console.print(notice, markup=False)
    if args.out is not None:
        console.print(f"{args.recompute}'s tables recomputed from its records in {args.out}/", markup=False)
    return 0


def run(args: argparse.Namespace) -> int:
    """Evaluate as ``args`` say and print the tables (``ValueError`` for a user mistake)."""
    from rich.console import Console

    from controllers import plugins
    from envs import core
    from evaluation import paired
    from evaluation.leaderboard import rich_table
    from evaluation.report import agent_table, seeds_notes
    from harness.estimate import estimate
    from harness.runner import RunConfig, Runner
    from harness.scale import for_scale
    from policies.checks import check_policies

    plugins.set_timeout(args.plugin_timeout)
    if args.allow_unverified_models:
        print("lf-evaluate: --allow-unverified-models is deprecated and does nothing (models are loaded without "
              "running any code of theirs)", file=sys.stderr)
    core.set_threads(args.threads)  # a bad --threads or LF_THREADS is one line before anything runs
    console = Console(width=None if sys.stdout.isatty() else 200)
    policies = resolve_policies(args.policy)
    suites = build_suites(args)
    compare = compare_pairs(args.compare, policies)  # before anything runs: a typo is not found at the end
    check_policies(policies, [e.scenario for s in suites for e in s.entries])  # plug-ins act once, tasks match
    if args.out is None and args.figures not in ("first", "none"):
        console.print(f"--figures {args.figures}: figures are drawn into --out DIR/figures/; without --out none are",
                      markup=False)
    config = RunConfig(policies, suites, args.seeds, args.out, args.resume, args.chunk,
                       figure_policies(args.figures, policies), overwrite=args.overwrite, shard=args.shard,
                       ray=args.ray, success_tolerance=args.success_tolerance,
                       compare=compare,
                       allow_unverified=args.allow_unverified_models)
    runner = Runner(config)
    try:
        if not args.quiet:
            told = estimate(runner)
            if told.seconds >= ESTIMATE_FROM_S:
                print(f"{PROG}: {told.line(os.cpu_count())}", file=sys.stderr, flush=True)
        if args.quiet or args.ray is not None:
            runner.run()
        else:
            _run_with_progress(runner, console)
    except KeyboardInterrupt:
        raise Interrupted(_interrupted(runner, args)) from None
    for notice in runner.notices:
        console.print(notice, markup=False)
    boards = runner.leaderboards()  # every table's bootstrap, once
    for suite, rows in boards.items():
        console.print(rich_table(rows, title(suite, suites)))
        if " (episode set " not in suite and (suite == ADHOC or len(runner.records) <= 4 * len(policies)):
            console.print(agent_table(runner.records, suite, title(suite, suites)))
    for line in [*seeds_notes(config), *([scale] if (scale := for_scale(config)) else [])]:
        console.print(line, markup=False)
    for x, y in config.compare:
        for suite in boards:
            try:
                c = paired.compare(runner.records, suite.split(" (episode set ")[0], x, y)
            except ValueError as err:
                console.print(f"--compare {x},{y} on {suite}: {err}", markup=False)
                continue
            console.print(f"{suite}: P({x} better than {y}) = {c['p_better']:.2f} [{c['p_better_ci'][0]:.2f}, "
                          f"{c['p_better_ci'][1]:.2f}] over {c['episodes']} shared episodes; ΔIQM = "
                          f"{c['delta_iqm']:+.3g} [{c['delta_iqm_ci'][0]:+.3g}, {c['delta_iqm_ci'][1]:+.3g}]: "
                          f"{paired.verdict(c)}", markup=False)
    if args.out is not None:
        console.print(f"results in {args.out}/ (results.json, leaderboard.md, leaderboard.csv, paired comparisons, "
                      f"figures)", markup=False)
    stopped = plugins.stopped_plugins(runner.records)  # a plug-in killed or ended: exit status 3 says so
    for line in stopped:
        print(f"{PROG}: {line}", file=sys.stderr)
    return plugins.EXIT_PLUGIN_STOPPED if stopped else 0


def _interrupted(runner: Any, args: argparse.Namespace) -> str:
    """What Ctrl-C leaves: the tables rewritten as partial, and the line saying how many cells are kept."""
    if args.out is None:
        return "interrupted: nothing is kept without --out"
    try:
        runner.write()  # the tables on disk say they are partial, with the cells kept up to now
        kept, planned = runner.kept()
    except (KeyboardInterrupt, ValueError, OSError):  # a second Ctrl-C, or a folder that cannot take the write
        return f"interrupted: the cells finished are kept in {args.out}/cells/; resume with: {_resume_command(args)}"
    return f"interrupted: {kept} of {planned} cells kept in {args.out}/; resume with: {_resume_command(args)}"


def _resume_command(args: argparse.Namespace) -> str:
    """The command line that continues this run (``--overwrite`` becomes ``--resume``)."""
    argv = [a for a in (args.argv or []) if a != "--overwrite"]
    return shlex.join([PROG, *argv, *([] if "--resume" in argv else ["--resume"])])


def main(argv: list[str] | None = None) -> int:
    """Entry point: one line on stderr and exit status 1 for a user mistake, 130 after Ctrl-C."""
    args = parse_args(argv)
    args.argv = list(sys.argv[1:] if argv is None else argv)
    try:
        if args.recompute is not None:
            return recompute(args)
        if args.policy is None:
            raise ValueError("the following arguments are required: --policy (or --recompute DIR)")
        return run(args)
    except Interrupted as stop:
        print(f"{PROG}: {stop}", file=sys.stderr, flush=True)
        return INTERRUPTED
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted before any cell ran{'' if args.out is None else ' (nothing new in --out)'}",
              file=sys.stderr, flush=True)
        return INTERRUPTED
    except ValueError as err:
        raise SystemExit(f"{PROG}: {err}") from None
    except OSError as err:  # a file or folder the run cannot use, found after the checks (a full disk, a race)
        where = f"{err.filename}: " if err.filename else ""
        raise SystemExit(f"{PROG}: {where}{err.strerror or err}") from None
