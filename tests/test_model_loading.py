"""Loading trained models: nothing is ever unpickled, what meta.json names is loaded, and it acts as SB3's own load."""

import base64
import io
import json
import pathlib
import pickle
import shutil
import zipfile

import numpy as np
import pytest

from agents import normalization
from agents.loading import load_policy
from agents.policy import SB3Policy
from agents.runs import read_meta, sha256
from agents.training import TrainConfig, train
from policies.catalog import PRETRAINED


class _Payload:
    """A pickle that, when loaded, creates a marker file (what a planted pickle could do with any code)."""

    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return (pathlib.Path.touch, (pathlib.Path(self.marker),))


def _payload(marker):
    return pickle.dumps(_Payload(marker))


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("runs")
    config = TrainConfig(algo="ppo", timesteps=256, n_envs=2, out=out, name="tiny", eval_freq=128, eval_episodes=1,
                         checkpoint_freq=128, progress_bar=False, tensorboard=False, seed=1,
                         hyperparams={"n_steps": 64, "batch_size": 64, "n_epochs": 1})
    return train(config)


def _shipped_copy(run, dest, hashes=True):
    dest.mkdir(parents=True)
    for f in ("model.zip", "vecnormalize.json"):
        shutil.copy(run / f, dest / f)
    meta = read_meta(run)
    meta.pop("policy_file", None)
    meta["sha256"] = {f: sha256(dest / f) for f in ("model.zip", "vecnormalize.json")}
    if not hashes:
        del meta["sha256"]
    (dest / "meta.json").write_text(json.dumps(meta))
    return dest


def _rehash(folder):
    """A foreign folder's meta.json hashing its own files (which proves integrity, not origin)."""
    meta = json.loads((folder / "meta.json").read_text())
    meta["sha256"] = {p.name: sha256(p) for p in folder.iterdir() if p.name != "meta.json"}
    (folder / "meta.json").write_text(json.dumps(meta))


def _rewrite_zip(path, replace):
    """Rewrite the zip ``path`` with some members replaced (``replace``: name -> bytes)."""
    with zipfile.ZipFile(path) as z:
        members = {n: z.read(n) for n in z.namelist()}
    members.update(replace)
    with zipfile.ZipFile(path, "w") as z:
        for name, data in members.items():
            z.writestr(name, data)


def _rows(policy, n=512, seed=0):
    rms = policy.normalizer.obs_rms
    rng = np.random.default_rng(seed)
    return (rms.mean + np.sqrt(rms.var) * rng.standard_normal((n, len(rms.mean)))).astype(np.float32)


def test_training_writes_no_pickle_for_the_normalization_and_hashes_every_file(run):
    meta = read_meta(run)
    assert meta["status"] == "done" and meta["policy_file"] == "best_model.zip"
    for rel, digest in meta["sha256"].items():
        assert sha256(run / rel) == digest, rel
    assert {"model.zip", "vecnormalize.json", "best_model.zip", "best_vecnormalize.json",
            "checkpoints/ckpt_128_steps.zip", "checkpoints/ckpt_vecnormalize_128_steps.json"} <= set(meta["sha256"])
    assert not [p for p in run.rglob("*vecnormalize*.pkl")]


def test_the_safe_loader_acts_as_sb3s_own_load_bit_for_bit(run):
    from stable_baselines3 import PPO

    untrained = PRETRAINED.parents[1] / "tests" / "data" / "untrained"  # a formation model (moved: kept step 0)
    for folder, model in ((run, run / "best_model.zip"), (PRETRAINED / "ppo" / "seed0", None),
                          (untrained / "formation-pid+ppo" / "seed1", None)):
        policy = load_policy("x", folder)
        sb3 = PPO.load(model or folder / "model.zip", device="cpu")
        x = policy.normalize(_rows(policy))
        ours, _ = policy.model.predict(x, deterministic=True)
        theirs, _ = sb3.predict(x, deterministic=True)
        np.testing.assert_array_equal(ours, theirs)
        # the numpy actor (what scoring calls) reads the same weights as over SB3's own model
        over_sb3 = SB3Policy("y", sb3, None, "shared", None, None, 0.0)
        np.testing.assert_array_equal(policy.predict(x), over_sb3.predict(x))


def test_a_foreign_folder_that_hashes_its_own_payload_runs_no_code(run, tmp_path):
    marker = tmp_path / "pwned"
    serialized = base64.b64encode(_payload(marker)).decode()
    # (1) every pickled field of the zip's data replaced by the payload: never unpickled, the model still loads
    folder = _shipped_copy(run, tmp_path / "foreign" / "fields")
    with zipfile.ZipFile(folder / "model.zip") as z:
        fields = json.loads(z.read("data"))
    for value in fields.values():
        if isinstance(value, dict) and ":serialized:" in value:
            value[":serialized:"] = serialized
    _rewrite_zip(folder / "model.zip", {"data": json.dumps(fields).encode()})
    (folder / "vecnormalize.pkl").write_bytes(_payload(marker))  # a pickle beside it, hashed too
    _rehash(folder)
    policy = load_policy("foreign", folder)
    assert not marker.exists()
    x = policy.normalize(_rows(policy))
    np.testing.assert_array_equal(policy.predict(x), load_policy("own", run / "model.zip").predict(x))
    # (2) the weights themselves a payload: refused in one line, nothing run
    folder = _shipped_copy(run, tmp_path / "foreign" / "weights")
    _rewrite_zip(folder / "model.zip", {"policy.pth": _payload(marker)})
    _rehash(folder)
    with pytest.raises(ValueError, match="policy.pth is not plain tensors .* refused without running it"):
        load_policy("foreign", folder)
    assert not marker.exists()
    # (3) only a pickled normalization: refused (pointing at the converter), nothing run
    folder = _shipped_copy(run, tmp_path / "foreign" / "pickled")
    (folder / "vecnormalize.json").unlink()
    (folder / "vecnormalize.pkl").write_bytes(_payload(marker))
    _rehash(folder)
    with pytest.raises(ValueError, match="pickle .* never loaded; convert the folder once"):
        load_policy("foreign", folder)
    assert not marker.exists()


def test_a_foreign_folder_scored_by_the_cli_runs_no_code(run, tmp_path, capsys):
    import yaml

    import evaluate
    from envs.scenarios import paper_scenario

    marker = tmp_path / "pwned"
    folder = _shipped_copy(run, tmp_path / "foreign")
    with zipfile.ZipFile(folder / "model.zip") as z:
        fields = json.loads(z.read("data"))
    fields["policy_class"][":serialized:"] = base64.b64encode(_payload(marker)).decode()
    _rewrite_zip(folder / "model.zip", {"data": json.dumps(fields).encode()})
    _rehash(folder)
    scenario = tmp_path / "short.yaml"
    scenario.write_text(yaml.safe_dump(paper_scenario().truncate(0.5, name="short").as_dict()))
    assert evaluate.main(["--policy", f"ppo:{folder}", "--scenario", str(scenario), "--quiet", "--figures",
                          "none"]) == 0
    assert not marker.exists() and f"ppo:{folder}" in capsys.readouterr().out


def test_files_planted_beside_a_model_are_never_read(run, tmp_path):
    folder = _shipped_copy(run, tmp_path / "pretrained" / "fake")
    shutil.copy(run / "model.zip", folder / "best_model.zip")
    (folder / "best_vecnormalize.json").write_text("not json")
    policy = load_policy("fake", folder)
    assert policy.normalizer is not None
    doc = json.loads((folder / "vecnormalize.json").read_text())
    doc["obs_rms"]["mean"][0] += 1.0
    (folder / "vecnormalize.json").write_text(json.dumps(doc))  # the listed file itself changed: refused
    with pytest.raises(ValueError, match="vecnormalize.json: sha256 .* does not match .* not the file the run wrote"):
        load_policy("fake", folder)


def test_a_model_without_recorded_hashes_loads_without_any_flag(run, tmp_path):
    folder = _shipped_copy(run, tmp_path / "nohash", hashes=False)
    assert load_policy("nohash", folder).normalizer is not None
    bare = tmp_path / "bare" / "model.zip"
    bare.parent.mkdir()
    shutil.copy(run / "model.zip", bare)
    shutil.copy(run / "vecnormalize.json", bare.parent / "vecnormalize.json")
    assert load_policy("bare", bare, algo="ppo").normalizer is not None


def test_a_checkpoint_is_scored_with_its_own_normalization(run):
    policy = load_policy("ckpt", run / "checkpoints" / "ckpt_128_steps.zip", algo="ppo")
    saved = normalization.parse((run / "checkpoints" / "ckpt_vecnormalize_128_steps.json").read_bytes(), run)
    np.testing.assert_array_equal(policy.normalizer.obs_rms.mean, saved.obs_rms.mean)
    final = load_policy("final", run / "model.zip", algo="ppo")
    assert not np.array_equal(final.normalizer.obs_rms.mean, saved.obs_rms.mean)


def test_a_normalized_model_without_its_normalization_is_refused(run, tmp_path):
    folder = _shipped_copy(run, tmp_path / "nonorm")
    (folder / "vecnormalize.json").unlink()
    with pytest.raises(ValueError, match="trained with observation normalization but .* is missing"):
        load_policy("nonorm", folder)


def test_the_algo_prefix_must_match_the_recorded_algorithm(run):
    with pytest.raises(ValueError, match="trained with 'ppo'.*not 'sac'.*--policy ppo:"):
        load_policy("x", run, algo="sac")


def test_the_normalization_json_round_trips_vecnormalize_bit_for_bit(run, tmp_path):
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    saved = normalization.parse((run / "vecnormalize.json").read_bytes(), run / "vecnormalize.json")
    import gymnasium as gym

    dim = len(saved.obs_rms.mean)

    class _Env(gym.Env):
        observation_space = gym.spaces.Box(-1e6, 1e6, (dim,), np.float32)
        action_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)

    vn = normalization.restore(saved, DummyVecEnv([_Env]))
    assert isinstance(vn, VecNormalize) and vn.epsilon == saved.epsilon and vn.clip_obs == saved.clip_obs
    x = _rows(load_policy("x", run)) * 30.0  # past ±clip_obs too
    np.testing.assert_array_equal(vn.normalize_obs(x), saved.normalize_obs(x))
    assert normalization.as_json(vn) == (run / "vecnormalize.json").read_text()


@pytest.mark.parametrize("edit, message", [
    (lambda d: d["obs_rms"]["mean"].__setitem__(0, float("nan")), "not finite"),
    (lambda d: d.pop("epsilon"), "holds exactly"),
    (lambda d: d.__setitem__("format", "pickle"), "format"),
    (lambda d: d["obs_rms"]["var"].__setitem__(0, -1.0), "var be ≥ 0"),
    (lambda d: d["obs_rms"].__setitem__("mean", "abc"), "list of numbers"),
])
def test_a_malformed_normalization_is_one_line(run, tmp_path, edit, message):
    doc = json.loads((run / "vecnormalize.json").read_text())
    edit(doc)
    with pytest.raises(ValueError, match=message):
        normalization.parse(json.dumps(doc).encode(), tmp_path / "vecnormalize.json")


def test_a_pickled_folder_is_converted_once_with_the_same_actions(run, tmp_path):
    """The converter the shipped models went through: a trusted old folder's pickle becomes JSON, same actions."""
    import sys

    import gymnasium as gym
    from stable_baselines3.common.vec_env import DummyVecEnv

    sys.path.insert(0, str(pathlib.Path(__file__).parents[1] / "scripts"))
    import convert_models

    folder = _shipped_copy(run, tmp_path / "old")
    before = load_policy("before", folder)
    saved = normalization.parse((folder / "vecnormalize.json").read_bytes(), folder)
    dim = len(saved.obs_rms.mean)

    class _Env(gym.Env):
        observation_space = gym.spaces.Box(-1e6, 1e6, (dim,), np.float32)
        action_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)

    normalization.restore(saved, DummyVecEnv([_Env])).save(str(folder / "vecnormalize.pkl"))
    (folder / "vecnormalize.json").unlink()
    _rehash(folder)  # as an earlier version left a run: model.zip and vecnormalize.pkl, both hashed
    assert convert_models.convert(folder) == ["vecnormalize.json"]
    assert not (folder / "vecnormalize.pkl").exists() and set(read_meta(folder)["sha256"]) == {"model.zip",
                                                                                             "vecnormalize.json"}
    after = load_policy("after", folder)
    x = _rows(before)
    np.testing.assert_array_equal(before.predict(before.normalize(x)), after.predict(after.normalize(x)))
    (folder / "vecnormalize.pkl").write_bytes(io.BytesIO(b"").getvalue())
    assert convert_models.convert(folder) == []  # an unrecorded pickle is not converted (nor unpickled)


@pytest.mark.parametrize("algo, policy_kwargs, interface", [
    ("ppo", {"net_arch": [16, 16], "activation_fn": "relu"}, {"observation": "tracking"}),  # kwargs pickled whole
    ("ppo", {"net_arch": [16]}, {"observation": "tracking", "privileged": True}),  # the asymmetric critic's actor
    ("sac", {"net_arch": [16, 16]}, {"observation": "tracking"}),
    ("td3", {"net_arch": [16]}, {"observation": "tracking"}),
    ("recurrentppo", {"net_arch": [16], "lstm_hidden_size": 8}, {"observation": "tracking"}),
])
def test_each_algorithm_is_rebuilt_from_its_configuration_as_sb3_loads_it(algo, policy_kwargs, interface, tmp_path):
    """Untrained models of every kind the project trains, saved by SB3: our load predicts what SB3's load does."""
    import gymnasium as gym
    from stable_baselines3.common.vec_env import DummyVecEnv

    from agents.algorithms import algo_class
    from agents.hyperparameters import sb3_policy_kwargs
    from agents.model_file import load_zip
    from envs.interface import Interface
    from envs.kernel import OBS_BOUND

    chosen = Interface.from_mapping(interface)
    dim = chosen.obs_dim("wheel_speed")

    class _Env(gym.Env):
        observation_space = gym.spaces.Box(-OBS_BOUND, OBS_BOUND, (dim,), np.float32)
        action_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)

    kwargs = sb3_policy_kwargs(policy_kwargs)
    policy = "MlpLstmPolicy" if algo == "recurrentppo" else "MlpPolicy"
    if chosen.privileged:
        from agents.asymmetric import AsymmetricActorCriticPolicy

        policy, kwargs["hidden"] = AsymmetricActorCriticPolicy, chosen.privileged_columns()
    extra = {"n_steps": 8, "batch_size": 8} if algo in ("ppo", "recurrentppo") else {"learning_starts": 0}
    model = algo_class(algo)(policy, DummyVecEnv([_Env]), policy_kwargs=kwargs, device="cpu", seed=3, **extra)
    buffer = io.BytesIO()
    model.save(buffer)
    meta = {"algo": algo, "hyperparams": {"policy_kwargs": policy_kwargs}, "interface": interface}
    ours = load_zip(algo, buffer.getvalue(), tmp_path / "model.zip", meta)
    theirs = algo_class(algo).load(io.BytesIO(buffer.getvalue()), device="cpu")
    x = np.random.default_rng(0).standard_normal((64, dim)).astype(np.float32)
    if algo == "recurrentppo":
        starts = np.ones(64, dtype=bool)
        a, state_a = ours.predict(x, None, starts, deterministic=True)
        b, state_b = theirs.predict(x, None, starts, deterministic=True)
        np.testing.assert_array_equal(state_a[0], state_b[0])
    else:
        a, _ = ours.predict(x, deterministic=True)
        b, _ = theirs.predict(x, deterministic=True)
    np.testing.assert_array_equal(a, b)
