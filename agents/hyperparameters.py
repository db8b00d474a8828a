"""Hyperparameter files (rl-baselines3-zoo convention) and the checks every value passes before training.

``agents/hyperparams/<algo>.yml`` holds one block per env id; ``--hyperparams key=value``
overrides a key, the value parsed as YAML.  Every key must be one the algorithm's constructor
takes or one of this project's ([`PROJECT_KEYS`][]), and every value of a known key must have
the right type and range, so that a typo or a bad value is refused by name before a run folder
exists, not hours into training.

``policy_kwargs`` is checked the same way: its keys are those of the algorithm's policy class
(less the ones that take a Python class, which a file cannot name, and those training sets),
``net_arch`` is a list of layer widths (or a mapping of ``pi``/``vf``/``qf`` to such lists),
``activation_fn`` is one of [`ACTIVATIONS`][] by name, and the networks it describes may hold at
most [`MAX_PARAMETERS`][] weights each (counted before anything is allocated).
"""

from __future__ import annotations

import inspect
import math
from pathlib import Path
from typing import Any

from agents.algorithms import DEFAULT_POLICY, algo_class
from common.safe_yaml import load_yaml
from envs.interface import Interface

FOLDER = Path(__file__).with_name("hyperparams")
ENV_ID = "LeaderFollower-v0"

#: Keys of the hyperparameter files that are not constructor arguments of the algorithm.
PROJECT_KEYS = ("n_envs", "n_timesteps", "policy", "normalize", "action_noise_std", "interface", "zero_init",
                "init_log_std", "final_log_std")

#: Constructor arguments that training sets itself (seeded, CPU, logged to the run folder).
_SET_BY_TRAINING = ("self", "env", "policy", "kwargs", "seed", "device", "verbose", "tensorboard_log",
                    "_init_setup_model")

_NORMALIZE_KEYS = ("norm_obs", "norm_reward", "clip_obs", "clip_reward", "epsilon")

#: ``policy_kwargs.activation_fn`` by name: the torch.nn module each name means.
ACTIVATIONS = ("tanh", "relu", "elu", "leaky_relu", "gelu", "silu")
_ACTIVATION_CLASSES = {"tanh": "Tanh", "relu": "ReLU", "elu": "ELU", "leaky_relu": "LeakyReLU", "gelu": "GELU",
                       "silu": "SiLU"}
#: Most weights one network of ``net_arch`` may hold (20 M: 80 MB of float32, several copies with the
#: optimizer's moments and target networks; the shipped models have ~10 k).
MAX_PARAMETERS = 20_000_000
#: Widest observation the weight count assumes for a network's first layer.
_OBS_WIDTH = 64
#: Policy-class arguments a file may not set: they take Python classes, or training sets them.
_POLICY_CLASS_ARGS = ("self", "observation_space", "action_space", "lr_schedule", "features_extractor_class",
                      "optimizer_class", "features_extractor_kwargs", "lstm_kwargs", "kwargs")


def _number(lo: float, hi: float, lo_open: bool = False, hi_open: bool = False) -> Any:
    def check(v: Any) -> str | None:
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            return "a finite number"
        if (v <= lo if lo_open else v < lo) or (v >= hi if hi_open else v > hi):
            return f"in {'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}"
        return None
    return check


def _integer(lo: int) -> Any:
    def check(v: Any) -> str | None:
        return None if isinstance(v, int) and not isinstance(v, bool) and v >= lo else f"an integer >= {lo}"
    return check


def _linear_start(v: Any) -> Any:
    """X of ``lin_X`` (float, ValueError if X is not a number); ``v`` itself when it is not such a string."""
    return float(v[4:]) if isinstance(v, str) and v.startswith("lin_") else v


def _schedule(v: Any) -> str | None:
    """A positive number, or ``lin_<number>`` (rl-baselines3-zoo: decays linearly to 0 over training)."""
    try:
        v = _linear_start(v)
    except ValueError:
        return "a positive number or lin_<positive number>"
    return _number(0.0, math.inf, lo_open=True)(v)


def schedule(value: Any) -> Any:
    """The SB3 value of a checked learning rate: a float, or for ``lin_X`` the schedule p ↦ p·X (p: 1 → 0)."""
    start = _linear_start(value)
    return _Linear(start) if start is not value else value


class _Linear:
    """Linear schedule p ↦ p·start (SB3 calls it with the remaining progress p, 1 at the start, 0 at the end)."""

    def __init__(self, start: float) -> None:
        self.start = start

    def __call__(self, progress_remaining: float) -> float:
        return progress_remaining * self.start


def _ent_coef(v: Any) -> str | None:
    if isinstance(v, str) and (v == "auto" or v.startswith("auto_")):
        return None
    return _number(0.0, math.inf)(v)


def _normalize(v: Any) -> str | None:
    if isinstance(v, bool):
        return None
    if isinstance(v, dict) and set(v) <= set(_NORMALIZE_KEYS):
        return None
    return f"true, false or a mapping with keys from {list(_NORMALIZE_KEYS)}"


def _interface(v: Any) -> str | None:
    if not isinstance(v, dict):
        return "a mapping of interface options (envs.interface)"
    try:
        Interface.from_mapping(v)
    except ValueError as err:
        return f"valid ({err})"
    return None


_CHECKS: dict[str, Any] = {
    "learning_rate": _schedule, "gamma": _number(0.0, 1.0, lo_open=True),
    "gae_lambda": _number(0.0, 1.0), "tau": _number(0.0, 1.0, lo_open=True), "clip_range": _number(0.0, 1.0, True),
    "max_grad_norm": _number(0.0, math.inf, lo_open=True), "vf_coef": _number(0.0, math.inf),
    "action_noise_std": _number(0.0, math.inf), "ent_coef": _ent_coef, "normalize": _normalize,
    "n_envs": _integer(1), "n_timesteps": _integer(1), "n_steps": _integer(2), "batch_size": _integer(1),
    "n_epochs": _integer(1), "buffer_size": _integer(1), "learning_starts": _integer(0), "train_freq": _integer(1),
    "gradient_steps": _integer(1), "policy_delay": _integer(1),
    "policy": lambda v: None if isinstance(v, str) else "a policy name such as MlpPolicy",
    "policy_kwargs": lambda v: None if isinstance(v, dict) else "a mapping",  # its keys: check_policy_kwargs
    "interface": _interface, "zero_init": lambda v: None if isinstance(v, bool) else "true or false",
    "init_log_std": _number(-20.0, 2.0),
    "final_log_std": _number(-20.0, 2.0),
}


def allowed_keys(algo: str) -> list[str]:
    """Every key a hyperparameter file of ``algo`` may hold."""
    params = inspect.signature(algo_class(algo).__init__).parameters
    return sorted({*(p for p in params if p not in _SET_BY_TRAINING), *PROJECT_KEYS})


def check_hyperparams(algo: str, hp: dict[str, Any], where: str = "hyperparameters") -> None:
    """``ValueError`` naming the first unknown key or bad value of ``hp``."""
    allowed = allowed_keys(algo)
    unknown = sorted(set(hp) - set(allowed))
    if unknown:
        raise ValueError(f"{where}: unknown key(s) {unknown} for {algo}; allowed keys are {allowed}")
    for key, value in hp.items():
        check = _CHECKS.get(key)
        problem = check(value) if check is not None else None
        if problem:
            raise ValueError(f"{where}: {key} must be {problem}, got {value!r}")
        if key == "policy_kwargs":
            check_policy_kwargs(algo, value, hp.get("policy"), f"{where}: policy_kwargs")


def _widths(v: Any) -> bool:
    return isinstance(v, list) and all(isinstance(w, int) and not isinstance(w, bool) and w >= 1 for w in v)


def network_parameters(widths: list[int], inputs: int = _OBS_WIDTH, outputs: int = 2) -> int:
    """Weights and biases of an MLP ``inputs → widths… → outputs`` (a count, nothing allocated)."""
    sizes = [inputs, *widths, outputs]
    return sum((a + 1) * b for a, b in zip(sizes, sizes[1:], strict=False))


def check_policy_kwargs(algo: str, kwargs: dict[str, Any], policy: Any = None, where: str = "policy_kwargs") -> None:
    """``ValueError`` naming the first unknown key, bad ``net_arch`` / ``activation_fn`` or oversized network."""
    name = policy if isinstance(policy, str) else DEFAULT_POLICY.get(algo, "MlpPolicy")
    cls = getattr(algo_class(algo), "policy_aliases", {}).get(name)
    if cls is not None:
        allowed = sorted(p for p in inspect.signature(cls.__init__).parameters if p not in _POLICY_CLASS_ARGS)
        unknown = sorted(set(kwargs) - set(allowed))
        if unknown:
            raise ValueError(f"{where}: unknown or unsettable key(s) {unknown} for {algo} {name}; allowed keys are "
                             f"{allowed}")
    arch = kwargs.get("net_arch")
    nets: list[list[int]] = []
    if arch is not None:
        if isinstance(arch, dict) and arch and set(arch) <= {"pi", "vf", "qf"} and all(map(_widths, arch.values())):
            nets = list(arch.values())
        elif _widths(arch):
            nets = [arch]
        else:
            raise ValueError(f"{where}: net_arch must be a list of positive integer layer widths or a mapping of "
                             f"pi/vf/qf to such lists, got {arch!r:.100}")
    lstm = kwargs.get("lstm_hidden_size")
    if lstm is not None:
        if isinstance(lstm, bool) or not isinstance(lstm, int) or lstm < 1:
            raise ValueError(f"{where}: lstm_hidden_size must be a positive integer, got {lstm!r:.60}")
        nets.append([lstm] * 4)  # four gates of lstm_hidden_size² weights (an upper bound's order)
    for widths in nets:
        count = network_parameters(widths)
        if count > MAX_PARAMETERS:
            raise ValueError(f"{where}: net_arch {widths!r:.60} holds {count:,} weights per network, more than the "
                             f"{MAX_PARAMETERS:,} allowed ({count * 4 / 2**30:.1f} GiB of float32 before the "
                             f"optimizer's copies)")
    act = kwargs.get("activation_fn")
    if act is not None and act not in ACTIVATIONS:
        raise ValueError(f"{where}: activation_fn must be one of {', '.join(ACTIVATIONS)}, got {act!r:.60}")
    for key in ("log_std_init", "clip_mean"):
        problem = _number(-math.inf, math.inf)(kwargs[key]) if key in kwargs else None
        if problem:
            raise ValueError(f"{where}: {key} must be {problem}, got {kwargs[key]!r:.60}")
    if "n_critics" in kwargs:
        problem = _integer(1)(kwargs["n_critics"]) or (None if kwargs["n_critics"] <= 10 else "at most 10")
        if problem:
            raise ValueError(f"{where}: n_critics must be {problem}, got {kwargs['n_critics']!r:.60}")


def sb3_policy_kwargs(kwargs: dict[str, Any]) -> dict[str, Any]:
    """A checked ``policy_kwargs`` as SB3 takes it: ``activation_fn`` named becomes its torch.nn class."""
    out = dict(kwargs)
    if isinstance(out.get("activation_fn"), str):
        import torch.nn

        out["activation_fn"] = getattr(torch.nn, _ACTIVATION_CLASSES[out["activation_fn"]])
    return out


def load_hyperparams(algo: str, overrides: dict[str, Any]) -> dict[str, Any]:
    """The checked hyperparameters of ``algo`` for LeaderFollower-v0 with ``overrides`` applied."""
    path = FOLDER / f"{algo}.yml"
    if not path.is_file():
        raise ValueError(f"no hyperparameters for algorithm {algo!r} ({path} is missing)")
    data = load_yaml(path.read_text(), str(path))
    if not isinstance(data, dict) or not isinstance(data.get(ENV_ID), dict):
        raise ValueError(f"{path}: needs a mapping under {ENV_ID!r}")
    hp = dict(data[ENV_ID])
    check_hyperparams(algo, hp, str(path))
    check_hyperparams(algo, overrides, "--hyperparams")
    hp.update(overrides)
    return hp


def parse_override(text: str, flag: str = "--hyperparams") -> tuple[str, Any]:
    """``key=value`` with the value parsed as YAML (numbers, lists, mappings)."""
    key, sep, value = text.partition("=")
    if not sep or not key.strip():
        raise ValueError(f"{flag} override {text!r} must be key=value")
    return key.strip(), load_yaml(value, f"{flag} {key.strip()}")
