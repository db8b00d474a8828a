"""Copy a finished run's chosen model into agents/pretrained/<name>/ with its metadata and sha256.

Usage: ``python scripts/ship_model.py runs/<run> <name> [--dest FOLDER]`` (e.g. ``sac``,
``neurorobust+sac``).  The shipped folder holds ``model.zip``, ``vecnormalize.json`` (when the run
normalized observations) and ``meta.json``: the run's metadata, the command that made it, its
validation history and the files' sha256.  The files copied are the ones the run's meta.json
names (``policy_file``: the best validation model, else the final one), read once and checked
against the hashes the run recorded, and written from those bytes: nothing else in the run
folder is shipped.  Loading checks the hashes again (and unpickles nothing: [`agents.loading`][]).  A run
whose kept model is its untrained start (validation never beat step 0: a residual's zero output, a plain
policy's random initialization) is refused: it is not a learned model (the catalog would not offer it either).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from agents.loading import normalizer_file
from agents.runs import read_meta, read_verified, sha256_bytes, write_meta
from common.io import atomic_write_bytes
from policies.catalog import PRETRAINED


def ship(run: Path, name: str, dest: Path = PRETRAINED) -> Path:
    """Ship ``run`` as ``dest/name``; returns the folder.  ``ValueError`` for an unfinished or unverifiable run."""
    meta = read_meta(run)
    if meta.get("status") != "done":
        raise ValueError(f"{run} has not finished training (status {meta.get('status')!r})")
    best = meta.get("best")
    if isinstance(best, dict) and best.get("timesteps") == 0:
        raise ValueError(f"{run} kept its untrained start (no validation beat step 0, {best.get('score')}): "
                         f"nothing learned to ship")
    model_rel = str(meta.get("policy_file", "model.zip"))
    files = {"model.zip": read_verified(run, model_rel, meta)}
    if (meta.get("hyperparams") or {}).get("normalize"):
        files["vecnormalize.json"] = read_verified(run, normalizer_file(model_rel), meta)
    folder = dest / name
    if folder.exists():
        raise ValueError(f"{folder} already exists; remove it first to ship a new model under that name")
    path = run / "validation.json"
    validation = json.loads(path.read_text()) if path.is_file() else []
    for file, data in files.items():
        atomic_write_bytes(folder / file, data)
    shipped = {k: v for k, v in meta.items() if k not in ("sha256", "policy_file", "best")}
    shipped.update(shipped_from=run.name, kept=meta.get("best"),
                   checkpoint="best validation score" if model_rel == "best_model.zip" else "final",
                   validation=validation, sha256={f: sha256_bytes(d) for f, d in files.items()})
    write_meta(folder, shipped)
    return folder


def main(argv: list[str] | None = None) -> None:
    """Ship one run."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run", type=Path)
    parser.add_argument("name")
    parser.add_argument("--dest", type=Path, default=PRETRAINED, help="parent folder (default agents/pretrained)")
    args = parser.parse_args(argv)
    try:
        folder = ship(args.run, args.name, args.dest)
    except ValueError as err:
        raise SystemExit(f"ship_model.py: {err}") from None
    print(f"shipped {args.run} as {folder}")


if __name__ == "__main__":
    main()
