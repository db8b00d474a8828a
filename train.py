"""Train an RL policy: ``python train.py --help`` (the same CLI as ``lf-train``; see agents/train_cli.py)."""

import sys

from agents.train_cli import main

if __name__ == "__main__":
    sys.exit(main())
