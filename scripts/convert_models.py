"""Convert run or shipped folders once: each pickled ``VecNormalize`` becomes JSON, checked bit for bit.

Usage: ``python scripts/convert_models.py FOLDER [FOLDER ...]`` (a run folder, a shipped folder, or a folder
of ``seed<k>/`` folders).  Earlier versions saved a model's observation normalization as SB3's pickle
(``vecnormalize.pkl``, ``best_vecnormalize.pkl``, ``checkpoints/ckpt_vecnormalize_<N>_steps.pkl``); scoring
now reads only JSON ([`agents.normalization`][]).  For each pickle whose sha256 ``meta.json`` records (a
pickle without one is refused: converting unpickles it, so only a folder you trust), this writes the JSON
beside it, checks that the model loaded the new way ([`agents.loading.load_policy`][], nothing unpickled)
acts exactly as it did loaded the old way (``PPO.load`` and the unpickled ``VecNormalize``) on a batch of
observations, records the JSON's sha256 in ``meta.json`` in place of the pickle's, and removes the pickle.
The model zip is not rewritten (its bytes and sha256 stay).
"""

from __future__ import annotations

import argparse
import pickle
import re
from pathlib import Path

import numpy as np

from agents import normalization
from agents.loading import load_model, load_policy
from agents.policy import SB3Policy
from agents.runs import META, read_meta, read_verified, sha256_bytes, write_meta

#: Observations of the equality check (rows of the model's input, around the normalization's mean).
CHECK_ROWS = 4096


def _model_of(pkl_rel: str) -> str:
    """The model zip a pickled normalization was saved with (the inverse of [`agents.loading.normalizer_file`][])."""
    name = Path(pkl_rel).name
    m = re.fullmatch(r"ckpt_vecnormalize_(\d+)_steps\.pkl", name)
    if m:
        return str(Path(pkl_rel).with_name(f"ckpt_{m.group(1)}_steps.zip"))
    return str(Path(pkl_rel).with_name(name.replace("vecnormalize", "model").replace(".pkl", ".zip")))


def check_same_actions(old: SB3Policy, new: SB3Policy, seed: int = 0) -> None:
    """``AssertionError`` unless ``old`` and ``new`` normalize and act bit for bit alike on `CHECK_ROWS` rows."""
    rms = old.normalizer.obs_rms
    rng = np.random.default_rng(seed)
    rows = (rms.mean + np.sqrt(rms.var) * rng.standard_normal((CHECK_ROWS, len(rms.mean)))).astype(np.float32)
    x_old, x_new = old.normalize(rows), new.normalize(rows)
    np.testing.assert_array_equal(x_old, x_new)
    np.testing.assert_array_equal(old.predict(x_old), new.predict(x_new))
    np.testing.assert_array_equal(old.model.predict(x_old, deterministic=True)[0],
                                  new.model.predict(x_new, deterministic=True)[0])


def convert(folder: Path) -> list[str]:
    """Convert the pickled normalizations of run folder ``folder``; the files written (relative paths)."""
    meta = read_meta(folder)
    algo = meta.get("algo")
    digests = meta.setdefault("sha256", {})
    written = []
    for rel in sorted(r for r in list(digests) if re.search(r"(^|/)(best_|ckpt_)?vecnormalize(_\d+_steps)?\.pkl$", r)):
        if not (folder / rel).is_file():
            continue
        data = read_verified(folder, rel, meta)  # a recorded hash, matching: refused otherwise
        vn = pickle.loads(data)  # noqa: S301 - verified against the folder's own record, run only on trusted folders
        json_rel = rel[: -len(".pkl")] + ".json"
        normalization.write(vn, folder / json_rel)
        digests[json_rel] = sha256_bytes((folder / json_rel).read_bytes())
        write_meta(folder, meta)
        model_rel = _model_of(rel)
        model_bytes = read_verified(folder, model_rel, meta)
        old = SB3Policy("old", load_model(str(algo), model_bytes, folder / model_rel), vn, "shared", None, None, 0.0)
        check_same_actions(old, load_policy("new", folder / model_rel))
        del digests[rel]
        write_meta(folder, meta)
        (folder / rel).unlink()
        written.append(json_rel)
    return written


def main(argv: list[str] | None = None) -> None:
    """Convert each folder given (and its ``seed<k>/`` folders)."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("folders", type=Path, nargs="+")
    args = parser.parse_args(argv)
    try:
        for top in args.folders:
            runs = [top] if (top / META).is_file() else sorted(p.parent for p in top.glob(f"*/{META}"))
            if not runs:
                raise ValueError(f"{top} holds no {META} (neither a run folder nor a folder of them)")
            for run in runs:
                done = convert(run)
                print(f"{run}: {', '.join(done) if done else 'nothing to convert'}")
    except (ValueError, AssertionError) as err:
        raise SystemExit(f"convert_models.py: {str(err).strip().splitlines()[0]}") from None


if __name__ == "__main__":
    main()
