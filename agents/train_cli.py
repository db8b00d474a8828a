"""``lf-train`` / ``python train.py``: train an RL policy (SB3 PPO, SAC or TD3) on the leader–follower chain.

Examples::

    lf-train --algo sac --agent shared                       # domain randomization (default)
    lf-train --algo ppo --agent leader --timesteps 200000    # followers driven by neurorobust
    lf-train --algo sac --residual neurorobust               # the residual policy neurorobust+sac
    lf-train --resume runs/sac_shared_random_s0_20261213-150000
    lf-train --algo ppo --tune 20 --timesteps 300000         # Optuna search, validation seeds only
    lf-train --algo ppo --agent follower --driver pid --task formation --residual formation:pid \
             --residual-level command --interface action=torque   # a learned correction of the formation law
    lf-train --sweep sweep.yml --ray auto                    # a sweep as Ray Tune trials (agents/sweep.py)
    lf-train --sweep sweep.yml --resume runs/small           # finish a killed sweep

Hyperparameters come from ``agents/hyperparams/<algo>.yml``; ``--hyperparams key=value``
overrides them (unknown keys and bad values are refused).  ``--resume RUN`` continues a killed
run with the configuration recorded in its meta.json; a flag that would change it is refused.
Each validation's score is printed as training goes, the final and best ones and the run folder at
the end; evaluate it with
``lf-evaluate --policy sac:RUN_FOLDER --suite heldout``.
"""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path
from typing import Any

from agents.algorithms import ALGORITHMS
from common.cli_args import OneLineParser, nonnegative_int, positive_float, positive_int

#: Flags whose value, when given, becomes a TrainConfig field of the same name.
_FIELDS = ("algo", "agent", "residual", "residual_scale", "driver", "scenario", "suite", "timesteps", "seed",
           "n_envs", "out", "name", "eval_freq", "eval_episodes", "checkpoint_freq", "task", "residual_level")


def parser() -> argparse.ArgumentParser:
    """The command line (defaults are None so that resume can tell a given flag from a default)."""
    p = OneLineParser(prog="lf-train", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--algo", choices=list(ALGORITHMS), help="default sac")
    p.add_argument("--agent", choices=["leader", "follower", "shared"], help="default shared")
    p.add_argument("--residual", help="base controller of a residual policy (e.g. neurorobust)")
    p.add_argument("--residual-scale", type=positive_float, help="largest correction, normalized units (0.05)")
    p.add_argument("--residual-level", choices=["torque", "command"],
                   help="torque (default): correct the base's torques; command: correct the follower velocity of "
                        "a formation layer base (formation:NAME, or velocity:NAME for a learned formation layer)")
    p.add_argument("--driver", help="controller of the robots that do not learn (neurorobust)")
    p.add_argument("--scenario", help="'random' (default), a built-in name or a file")
    p.add_argument("--task", choices=["wheel_speed", "formation"],
                   help="wheel_speed (default) or formation: the randomized family and validation scenarios")
    p.add_argument("--suite", help="train on a suite (not heldout)")
    p.add_argument("--timesteps", type=positive_int)
    p.add_argument("--seed", type=nonnegative_int, help="default 0")
    p.add_argument("--n-envs", type=positive_int, help="episodes per batch")
    p.add_argument("--hyperparams", nargs="*", default=None, metavar="KEY=VALUE")
    p.add_argument("--interface", nargs="*", default=None, metavar="KEY=VALUE",
                   help="observation/action/reward options (envs.interface), e.g. observation=tracking reward=log")
    p.add_argument("--out", type=Path, help="parent folder of run folders (runs)")
    p.add_argument("--name", help="run folder name")
    p.add_argument("--eval-freq", type=nonnegative_int, help="default 20000 (0: never)")
    p.add_argument("--eval-episodes", type=nonnegative_int, help="default 8")
    p.add_argument("--checkpoint-freq", type=nonnegative_int, help="default 20000 (0: never)")
    p.add_argument("--resume", type=Path, default=None, help="run folder to continue")
    p.add_argument("--tune", type=positive_int, default=None, metavar="N",
                   help="run N Optuna trials (validation seeds only) instead of one run; see agents/tuning.py")
    p.add_argument("--study", default=None, help="study name for --tune (default tune_<algo>_<agent>)")
    p.add_argument("--sweep", type=Path, default=None, metavar="FILE",
                   help="run the sweep of FILE on Ray Tune (agents/sweep.py); with --resume DIR, finish that sweep")
    p.add_argument("--ray", nargs="?", const="local", default=None, metavar="ADDRESS",
                   help="the Ray cluster of --sweep: 'local' (default: started for the sweep), 'auto' or ray://HOST:PORT")
    p.add_argument("--no-progress", action="store_true")
    p.add_argument("--no-tensorboard", action="store_true")
    return p


def config_from_args(args: argparse.Namespace, argv: list[str]) -> Any:
    """The TrainConfig the flags ask for (from the run's meta.json when resuming)."""
    from agents.hyperparameters import parse_override
    from agents.training import TrainConfig, resume_config

    given: dict[str, Any] = {k: getattr(args, k) for k in _FIELDS if getattr(args, k) is not None}
    if args.hyperparams is not None:
        given["hyperparams"] = dict(parse_override(h) for h in args.hyperparams)
    if args.interface is not None:
        given["interface"] = dict(parse_override(h, "--interface") for h in args.interface)
    command = shlex.join(["python", "train.py", *argv])
    flags: dict[str, Any] = dict(progress_bar=not args.no_progress, tensorboard=not args.no_tensorboard,
                                 command=command)
    if args.resume is not None:
        return resume_config(args.resume, **given, **flags)
    return TrainConfig(**given, **flags)


def main(argv: list[str] | None = None) -> int:
    """Entry point: one line on stderr and exit status 2 for a user mistake."""
    argv = list(sys.argv[1:] if argv is None else argv)
    args = parser().parse_args(argv)
    try:
        from agents.training import train

        if args.sweep is not None:
            from agents.sweep import run_sweep

            print(run_sweep(args.sweep, args.out or Path("runs"), args.ray, args.resume))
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
        run = train(config)
    except ValueError as err:
        raise SystemExit(f"lf-train: {err}") from None
    from agents.validation import summary

    for line in summary(run):
        print(line)
    print(run)
    return 0
