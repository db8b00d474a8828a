"""An SB3 model zip read without unpickling anything: the policy's weights and the run's configuration.

``BaseAlgorithm.load`` unpickles two things from a model zip: the ``data`` JSON's ``:serialized:`` fields
(cloudpickles of the policy class, the spaces, the schedules, the last observation, …) and every ``.pth``
member (``torch.load(weights_only=False)``, SB3's ``save_util.load_from_zip_file``).  Either runs whatever
code the file names.  [`load_zip`][] reads the same zip safely by construction:

* the weights: the ``policy.pth`` member through ``torch.load(weights_only=True)`` (tensors and plain
  containers only; a pickle naming anything else is refused by torch before it is built);
* the policy class: from ``meta.json``'s configuration, as training chose it (the algorithm's
  ``policy_aliases[hyperparams.policy]``, or [`agents.asymmetric.AsymmetricActorCriticPolicy`][] for a
  ``privileged`` interface), checked against the module name the zip records in plain text;
* the spaces: the training env's, ``Box(±OBS_BOUND, (F,))`` observations and ``Box(−1, 1, (2,))`` actions
  ([`agents.vec_env.AgentVecEnv`][]), with F the ``_shape`` the zip records as plain JSON;
* ``policy_kwargs`` and ``use_sde``: the plain JSON the zip records, a serialized ``activation_fn`` replaced by
  the class its configuration names.  Any other serialized field is ignored (it only matters for training).

Nothing of the optimizer, the schedules or the rollout state is read: scoring only acts.  The policy is
built as SB3's ``_setup_model`` builds it and its state dict loaded with ``strict=True``, so the actions are
SB3's own (``tests/test_model_loading.py`` compares them with ``PPO.load``'s bit for bit).
"""

from __future__ import annotations

import io
import json
import warnings
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from agents.algorithms import algo_class
from agents.hyperparameters import sb3_policy_kwargs
from envs.interface import Interface

__all__ = ["LoadedModel", "load_zip"]

#: Algorithms whose policy SB3 builds with ``use_sde`` passed apart (on-policy); the others record it in
#: ``policy_kwargs`` when they support it.
_ON_POLICY = ("ppo", "a2c", "recurrentppo")


class LoadedModel:
    """What scoring needs of an SB3 algorithm: its ``policy`` and ``predict`` (``BaseAlgorithm.predict``'s).

    Attributes:
        algo: the algorithm's name (``ppo``, ``sac``, …); policy: the SB3 policy module, in evaluation mode.
        recurrent: True for RecurrentPPO (``predict`` then takes and returns the LSTM state).
        observation_space, action_space: the policy's (as the algorithm's).
    """

    def __init__(self, algo: str, policy: Any) -> None:
        self.algo = algo
        self.policy = policy
        self.recurrent = algo == "recurrentppo"
        self.observation_space = policy.observation_space
        self.action_space = policy.action_space

    def predict(self, observation: np.ndarray, state: Any = None, episode_start: Any = None,
                deterministic: bool = False) -> tuple[np.ndarray, Any]:
        """Actions (and the next recurrent state) of ``observation``, as ``BaseAlgorithm.predict``."""
        return self.policy.predict(observation, state, episode_start, deterministic)  # type: ignore[no-any-return]


def _plain(value: Any) -> bool:
    """True when ``value`` is a field SB3 wrote as plain JSON (not a ``:serialized:`` pickle)."""
    return not (isinstance(value, dict) and ":serialized:" in value)


def policy_class(algo: str, meta: dict[str, Any], path: Path) -> Any:
    """The policy class training used for the run ``meta`` describes (module docstring)."""
    hyperparams = meta.get("hyperparams") or {}
    if Interface.from_mapping(meta.get("interface")).privileged:
        from agents.asymmetric import AsymmetricActorCriticPolicy

        return AsymmetricActorCriticPolicy
    from agents.algorithms import DEFAULT_POLICY

    name = hyperparams.get("policy", DEFAULT_POLICY.get(algo, "MlpPolicy"))
    aliases = getattr(algo_class(algo), "policy_aliases", {})
    if not isinstance(name, str) or name not in aliases:
        raise ValueError(f"{path}: policy {name!r:.60} is not one of {algo}'s ({', '.join(sorted(aliases))})")
    return aliases[name]


def _members(data: bytes, path: Path) -> tuple[dict[str, Any], Any]:
    """The zip's ``data`` JSON and its ``policy.pth`` state dict (``weights_only=True``)."""
    import torch

    try:
        with zipfile.ZipFile(io.BytesIO(data)) as archive:
            names = set(archive.namelist())
            if not {"data", "policy.pth"} <= names:
                raise ValueError(f"{path} is not an SB3 model zip (it has no 'data' or no 'policy.pth')")
            fields = json.loads(archive.read("data"))
            weights = archive.read("policy.pth")
    except (zipfile.BadZipFile, OSError, EOFError, UnicodeDecodeError, json.JSONDecodeError, RecursionError) as err:
        raise ValueError(f"{path} is not a readable SB3 model zip ({type(err).__name__}: {str(err)[:120]})") from None
    if not isinstance(fields, dict):
        raise ValueError(f"{path}: its 'data' member is not a JSON object")
    try:
        with warnings.catch_warnings():  # torch warns of a protocol it does not write; the refusal below says enough
            warnings.simplefilter("ignore", UserWarning)
            state = torch.load(io.BytesIO(weights), map_location="cpu", weights_only=True)
    except Exception as err:  # noqa: BLE001 - torch raises UnpicklingError, RuntimeError, …: one line instead
        first = str(err).strip().splitlines()[0][:160] if str(err).strip() else ""
        raise ValueError(f"{path}: its policy.pth is not plain tensors ({type(err).__name__}: {first}); it is "
                         f"refused without running it") from None
    if not isinstance(state, dict) or not all(isinstance(k, str) and isinstance(v, torch.Tensor)
                                              for k, v in state.items()):
        raise ValueError(f"{path}: its policy.pth is not a state dict of named tensors")
    for key, tensor in state.items():
        if tensor.is_complex() or (tensor.is_floating_point() and not bool(torch.isfinite(tensor).all())):
            raise ValueError(f"{path}: policy.pth weight {key!r} is complex or not finite")
    return fields, state


#: Off-policy algorithms whose policy takes ``use_sde`` in ``policy_kwargs`` (SB3's ``sde_support``).
_SDE_IN_KWARGS = ("sac", "tqc", "crossq")


def _configured_kwargs(algo: str, fields: dict[str, Any], meta: dict[str, Any], path: Path) -> dict[str, Any]:
    """``policy_kwargs`` as training built them from the configuration (when the zip pickled them whole)."""
    configured = (meta.get("hyperparams") or {}).get("policy_kwargs") or {}
    if not isinstance(configured, dict):
        raise ValueError(f"{path}: meta.json's hyperparams.policy_kwargs is not a mapping")
    out = sb3_policy_kwargs(configured)
    interface = Interface.from_mapping(meta.get("interface"))
    if interface.privileged:
        out["hidden"] = interface.privileged_columns(meta.get("task", "wheel_speed"))
    if algo in _SDE_IN_KWARGS and isinstance(fields.get("use_sde"), bool):
        out["use_sde"] = fields["use_sde"]
    return out


def _policy_kwargs(algo: str, fields: dict[str, Any], meta: dict[str, Any], path: Path) -> dict[str, Any]:
    """The ``policy_kwargs`` the zip records, a serialized ``activation_fn`` rebuilt from the configuration.

    SB3 pickles the whole mapping when a value is a class (``activation_fn``): it is then rebuilt as training
    built it (`_configured_kwargs`).
    """
    recorded = fields.get("policy_kwargs", {})
    if isinstance(recorded, dict) and not _plain(recorded):
        return _configured_kwargs(algo, fields, meta, path)
    if not isinstance(recorded, dict):
        raise ValueError(f"{path}: its policy_kwargs are not a mapping")
    configured = ((meta.get("hyperparams") or {}).get("policy_kwargs")) or {}
    out: dict[str, Any] = {}
    for key, value in recorded.items():
        if key == "device":
            continue  # SB3's load drops it too
        if _plain(value):
            out[key] = value
        elif key == "activation_fn" and isinstance(configured.get("activation_fn"), str):
            out[key] = sb3_policy_kwargs({"activation_fn": configured["activation_fn"]})["activation_fn"]
        else:
            raise ValueError(f"{path}: policy_kwargs.{key} is pickled and meta.json does not name it; it cannot be "
                             f"rebuilt without running the pickle")
    if "hidden" in out:
        out["hidden"] = tuple(out["hidden"])
    return out


def _spaces(fields: dict[str, Any], path: Path) -> tuple[Any, Any]:
    """The training env's observation and action spaces ([`agents.vec_env.AgentVecEnv`][]'s)."""
    from gymnasium import spaces

    from envs.kernel import OBS_BOUND

    shapes = []
    for key in ("observation_space", "action_space"):
        shape = fields.get(key, {}).get("_shape") if isinstance(fields.get(key), dict) else None
        if not (isinstance(shape, list) and len(shape) == 1 and isinstance(shape[0], int)
                and not isinstance(shape[0], bool) and 0 < shape[0] <= 4096):
            raise ValueError(f"{path}: its {key} is not a flat Box this project trains ({shape!r:.40})")
        shapes.append(shape[0])
    if shapes[1] != 2:
        raise ValueError(f"{path}: its actions have {shapes[1]} components, a wheel-speed policy 2")
    return (spaces.Box(-OBS_BOUND, OBS_BOUND, (shapes[0],), np.float32),
            spaces.Box(-1.0, 1.0, (2,), np.float32))


def load_zip(algo: str, data: bytes, path: Path, meta: dict[str, Any]) -> LoadedModel:
    """The model of algorithm ``algo`` in the zip bytes ``data`` of ``path`` (module docstring); nothing unpickled.

    A zip this cannot rebuild (another algorithm's, a policy class or keyword only a pickle names, weights of
    another shape, anything but tensors in ``policy.pth``) is a one-line ``ValueError`` naming the file.
    """
    fields, state = _members(data, path)
    cls = policy_class(algo, meta, path)
    recorded_module = (fields.get("policy_class") or {}).get("__module__") if isinstance(
        fields.get("policy_class"), dict) else None
    if recorded_module is not None and recorded_module != cls.__module__:
        raise ValueError(f"{path}: cannot load it as a {algo} model (its policy class is from {recorded_module!r:.60}, "
                         f"a {algo} policy from {cls.__module__})")
    kwargs = _policy_kwargs(algo, fields, meta, path)
    if algo in _ON_POLICY:
        use_sde = fields.get("use_sde", False)
        kwargs["use_sde"] = use_sde if isinstance(use_sde, bool) else False
    obs_space, act_space = _spaces(fields, path)
    try:
        policy = cls(obs_space, act_space, lambda _progress: 0.0, **kwargs)
        policy.load_state_dict(state, strict=True)
    except (TypeError, ValueError, RuntimeError, KeyError) as err:
        first = str(err).strip().splitlines()[0][:200] if str(err).strip() else ""
        raise ValueError(f"{path}: cannot load it as a {algo} model ({type(err).__name__}: {first})") from None
    policy.set_training_mode(False)
    return LoadedModel(algo, policy)
