"""Train an RL policy (stable-baselines3 PPO, SAC or TD3) on the leader–follower chain.

Examples::

    python train.py --algo sac --agent shared                       # domain randomization (default)
    python train.py --algo ppo --agent leader --timesteps 200000    # followers driven by neurorobust
    python train.py --algo sac --residual neurorobust               # the residual policy neurorobust+sac
    python train.py --algo sac --resume runs/sac_shared_random_s0_20261213-150000

Hyperparameters come from ``agents/hyperparams/<algo>.yml``; ``--hyperparams key=value``
overrides them.  The run folder is printed at the end; evaluate it with
``python evaluate.py --policy sac:RUN_FOLDER --suite heldout``.
"""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

from agents.training import TrainConfig, parse_override, train


def main(argv: list[str] | None = None) -> int:
    """Entry point."""
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--algo", choices=["ppo", "sac", "td3"], default="sac")
    p.add_argument("--agent", choices=["leader", "follower", "shared"], default="shared")
    p.add_argument("--residual", default=None, help="base controller of a residual policy (e.g. neurorobust)")
    p.add_argument("--residual-scale", type=float, default=0.05, help="largest correction, normalized units")
    p.add_argument("--driver", default="neurorobust", help="controller of the robots that do not learn")
    p.add_argument("--scenario", default="random", help="'random' (default), a built-in name or a file")
    p.add_argument("--suite", default=None, help="train on a suite (not heldout)")
    p.add_argument("--timesteps", type=int, default=None)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--n-envs", type=int, default=None, help="episodes per batch")
    p.add_argument("--hyperparams", nargs="*", default=[], metavar="KEY=VALUE")
    p.add_argument("--out", type=Path, default=Path("runs"))
    p.add_argument("--name", default=None, help="run folder name")
    p.add_argument("--eval-freq", type=int, default=20000)
    p.add_argument("--eval-episodes", type=int, default=8)
    p.add_argument("--checkpoint-freq", type=int, default=20000)
    p.add_argument("--resume", type=Path, default=None, help="run folder to continue")
    p.add_argument("--no-progress", action="store_true")
    p.add_argument("--no-tensorboard", action="store_true")
    args = p.parse_args(argv)
    try:
        overrides = dict(parse_override(h) for h in args.hyperparams)
        config = TrainConfig(
            algo=args.algo, agent=args.agent, residual=args.residual, residual_scale=args.residual_scale,
            driver=args.driver, scenario=args.scenario, suite=args.suite, timesteps=args.timesteps, seed=args.seed,
            n_envs=args.n_envs, hyperparams=overrides, out=args.out, name=args.name, eval_freq=args.eval_freq,
            eval_episodes=args.eval_episodes, checkpoint_freq=args.checkpoint_freq, resume=args.resume,
            progress_bar=not args.no_progress, tensorboard=not args.no_tensorboard,
            command=shlex.join(["python", "train.py", *(argv if argv is not None else sys.argv[1:])]))
        run = train(config)
    except ValueError as err:
        raise SystemExit(f"train.py: {err}") from None
    print(run)
    return 0


if __name__ == "__main__":
    sys.exit(main())
