"""Copy a run's best model into agents/pretrained/<name>/ with its metadata and sha256.

Usage: ``python scripts/ship_model.py runs/<run> <name>`` (e.g. ``sac``, ``neurorobust+sac``).
The shipped folder holds ``model.zip``, ``vecnormalize.pkl`` and ``meta.json`` (the run's
metadata, the command that made it, its validation history and the files' sha256); loading
verifies the hashes before unpickling anything.
"""

from __future__ import annotations

import argparse
import json
import shutil
from pathlib import Path

from agents.loading import PRETRAINED, sha256
from evaluation.io import atomic_write_text


def main() -> None:
    """Ship one run."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run", type=Path)
    parser.add_argument("name")
    args = parser.parse_args()
    meta = json.loads((args.run / "meta.json").read_text())
    if meta.get("status") != "done":
        raise SystemExit(f"{args.run} has not finished training (status {meta.get('status')!r})")
    best = (args.run / "best_model.zip").is_file()
    dest = PRETRAINED / args.name
    dest.mkdir(parents=True, exist_ok=True)
    shutil.copy(args.run / ("best_model.zip" if best else "model.zip"), dest / "model.zip")
    norm = args.run / ("best_vecnormalize.pkl" if best else "vecnormalize.pkl")
    files = ["model.zip"]
    if norm.is_file():
        shutil.copy(norm, dest / "vecnormalize.pkl")
        files.append("vecnormalize.pkl")
    validation = json.loads((args.run / "validation.json").read_text()) if (args.run / "validation.json").is_file() \
        else []
    meta.update(shipped_from=args.run.name, checkpoint="best validation score" if best else "final",
                validation=validation, sha256={f: sha256(dest / f) for f in files})
    atomic_write_text(dest / "meta.json", json.dumps(meta, indent=1, default=str))
    print(f"shipped {args.run} as {dest}")


if __name__ == "__main__":
    main()
