"""Evaluate policies: ``python evaluate.py --help`` (the same CLI as ``lf-evaluate``; see evaluation/cli.py)."""

import sys

from evaluation.cli import main

if __name__ == "__main__":
    sys.exit(main())
