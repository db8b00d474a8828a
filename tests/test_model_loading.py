"""Loading trained models: only files whose sha256 was recorded are unpickled, and what is named is loaded."""

import json
import pathlib
import pickle
import shutil

import numpy as np
import pytest

from agents.loading import load_policy
from agents.runs import read_meta, sha256
from agents.training import TrainConfig, train


class _Payload:
    """A pickle that, when loaded, creates a marker file (what a planted pickle could do with any code)."""

    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return (pathlib.Path.touch, (pathlib.Path(self.marker),))


def _plant(path, marker):
    path.write_bytes(pickle.dumps(_Payload(marker)))


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("runs")
    config = TrainConfig(algo="ppo", timesteps=256, n_envs=2, out=out, name="tiny", eval_freq=128, eval_episodes=1,
                         checkpoint_freq=128, progress_bar=False, tensorboard=False, seed=1,
                         hyperparams={"n_steps": 64, "batch_size": 64, "n_epochs": 1})
    return train(config)


def _shipped_copy(run, dest, hashes=True):
    dest.mkdir(parents=True)
    for f in ("model.zip", "vecnormalize.pkl"):
        shutil.copy(run / f, dest / f)
    meta = read_meta(run)
    meta.pop("policy_file", None)
    meta["sha256"] = {f: sha256(dest / f) for f in ("model.zip", "vecnormalize.pkl")} if hashes else {}
    if not hashes:
        del meta["sha256"]
    (dest / "meta.json").write_text(json.dumps(meta))
    return dest


def test_training_records_the_hash_of_every_pickle_it_writes(run):
    meta = read_meta(run)
    assert meta["status"] == "done" and meta["policy_file"] == "best_model.zip"
    for rel, digest in meta["sha256"].items():
        assert sha256(run / rel) == digest, rel
    assert {"model.zip", "vecnormalize.pkl", "best_model.zip", "best_vecnormalize.pkl",
            "checkpoints/ckpt_128_steps.zip", "checkpoints/ckpt_vecnormalize_128_steps.pkl"} <= set(meta["sha256"])


def test_files_planted_beside_a_shipped_model_are_never_unpickled(run, tmp_path):
    folder = _shipped_copy(run, tmp_path / "pretrained" / "fake")
    marker = tmp_path / "pwned"
    shutil.copy(run / "model.zip", folder / "best_model.zip")
    _plant(folder / "best_vecnormalize.pkl", marker)
    policy = load_policy("fake", folder)
    assert not marker.exists() and policy.normalizer is not None
    _plant(folder / "vecnormalize.pkl", marker)  # the listed file itself replaced: refused before unpickling
    with pytest.raises(ValueError, match="vecnormalize.pkl: sha256 .* does not match"):
        load_policy("fake", folder)
    assert not marker.exists()


def test_a_model_without_recorded_hashes_is_refused_unless_allowed(run, tmp_path):
    folder = _shipped_copy(run, tmp_path / "nohash", hashes=False)
    with pytest.raises(ValueError, match="no sha256 is recorded .* --allow-unverified-models"):
        load_policy("nohash", folder)
    assert load_policy("nohash", folder, allow_unverified=True).normalizer is not None
    bare = tmp_path / "bare" / "model.zip"
    bare.parent.mkdir()
    shutil.copy(run / "model.zip", bare)
    with pytest.raises(ValueError, match="no sha256 is recorded"):
        load_policy("bare", bare, algo="ppo")


def test_a_checkpoint_is_scored_with_its_own_normalization(run):
    policy = load_policy("ckpt", run / "checkpoints" / "ckpt_128_steps.zip", algo="ppo")
    with open(run / "checkpoints" / "ckpt_vecnormalize_128_steps.pkl", "rb") as f:
        saved = pickle.load(f)
    np.testing.assert_array_equal(policy.normalizer.obs_rms.mean, saved.obs_rms.mean)
    final = load_policy("final", run / "model.zip", algo="ppo")
    assert not np.array_equal(final.normalizer.obs_rms.mean, saved.obs_rms.mean)


def test_a_normalized_model_without_its_normalization_is_refused(run, tmp_path):
    folder = _shipped_copy(run, tmp_path / "nonorm")
    (folder / "vecnormalize.pkl").unlink()
    with pytest.raises(ValueError, match="trained with observation normalization but .* is missing"):
        load_policy("nonorm", folder)


def test_the_algo_prefix_must_match_the_recorded_algorithm(run):
    with pytest.raises(ValueError, match="trained with 'ppo'.*not 'sac'.*--policy ppo:"):
        load_policy("x", run, algo="sac")
