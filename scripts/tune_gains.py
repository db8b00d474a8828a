"""Tune every classical and neuro-robust controller's gains by the one protocol of [`agents.gain_tuning`][].

The data, budget and objective of the RL hyper-parameter search: validation episodes of the training
family (never the heldout seeds), its trials, TPE sampler and median pruner, the IQM of the capped score;
each controller's declared search space; admissible if the torque's total variation stays within
3 × nominal feedback linearization's.  The winners go to ``controllers/gains.yaml`` with the procedure
and their validation and paper scores; the paper-scenario gains stay frozen in
``controllers/gains_paper.yaml`` (the ``NAME-papertuned`` ablation rows where they differ), the first
trial of each search.

Usage: ``python scripts/tune_gains.py [--only NAME ...] [--trials N] [--episodes N] [--out FILE]``;
``--compare`` tunes nothing and prints the table of docs/controllers.md (Gains): the committed gains
against the paper-scenario ones, each scored as the protocol scores its winner.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import yaml

from agents.gain_tuning import TUNABLE, Protocol, comparison_table, gains_record, tunable, tune
from agents.tuning import SEARCH_TRIALS
from common.io import atomic_write_text
from common.safe_yaml import load_yaml
from controllers.classical import GAINS_FILE, paper_gains, tuned_gains


def main(argv: list[str] | None = None) -> None:
    """Tune, print and write the gains file (``controllers/gains.yaml`` unless ``--out``)."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--only", nargs="+", default=list(TUNABLE), metavar="NAME",
                        help=f"controllers to tune (default: {' '.join(TUNABLE)})")
    parser.add_argument("--trials", type=int, default=SEARCH_TRIALS, help="Optuna trials (default: the RL search's)")
    parser.add_argument("--episodes", type=int, default=Protocol.episodes, help="validation episodes per trial")
    parser.add_argument("--seed", type=int, default=0, help="the TPE sampler's seed")
    parser.add_argument("--out", type=Path, default=GAINS_FILE, help="gains file to update (default: the shipped one)")
    parser.add_argument("--compare", action="store_true",
                        help="tune nothing: print the committed gains against the paper-scenario ones, scored")
    args = parser.parse_args(argv)
    try:
        protocol = Protocol(args.trials, args.episodes, args.seed)
        for name in args.only:
            tunable(name)
    except ValueError as err:
        parser.error(str(err))
    if args.compare:
        print(comparison_table(args.only, tuned_gains(), paper_gains(), protocol))
        return
    t0 = time.time()
    results = []
    for name in args.only:
        r = tune(name, protocol, start=paper_gains().get(name))
        results.append(r)
        print(f"{name:15s} {r.gains}  validation IQM {r.validation_iqm:.5f} ({100 * r.validation_failure_rate:.0f} % "
              f"failed)  paper {r.paper_score:.5f}  TV {r.torque_variation:.4f}  ({r.seconds:.0f} s)", flush=True)
    previous = load_yaml(args.out.read_text(), str(args.out)) if args.out.is_file() else {}
    record = gains_record(results, protocol, previous if previous.get("tuning") else None)
    atomic_write_text(args.out, yaml.safe_dump(record, sort_keys=False, allow_unicode=True))
    print(f"wrote {args.out} in {time.time() - t0:.0f} s")


if __name__ == "__main__":
    main()
