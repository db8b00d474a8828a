"""A policy trained by a multi-agent library, scored by ``lf-evaluate`` beside the built-in rows.

The MARL examples (``supersuit_ppo.py``, ``torchrl_mappo.py``, ``rllib_ppo.py``) end by writing their
actor networks to ``policy.pt`` with `save_policy`; the classes at the end of this file are
controllers (the plug-in path ``module:Class``) that load one and act with it::

    PYTHONPATH=examples lf-evaluate --policy marl_policy:SuperSuitPPO,nominal-fl --scenario paper

``policy.pt`` holds plain tensors (loaded with ``torch.load(weights_only=True)``): for each network a
list of layers ``("linear", W, b)`` / ``("tanh",)`` / ``("relu",)``, which agent uses which network,
the [`Interface`][envs.interface.Interface] the policy was trained with, an optional observation
normalization (SB3 ``VecNormalize``'s frozen mean and variance) and how the network's output becomes
the action in [-1, 1] (``clip`` or ``tanh``).  The controller applies the same
[`AgentInterface`][envs.interface.AgentInterface] as the env did in training, so the policy is scored as it
was trained.  A follower the policy was not trained for (a longer chain) uses the last follower's
network.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from controllers.base import ControlContext
from envs.interface import AgentInterface, Interface

#: The interface the examples train with (error features, accelerations, log reward: the README's
#: recommendation for generic clients).
LEARNABLE = {"observation": "tracking", "action": "accel", "reward": "log"}

FORMAT = "lf-marl-policy-v1"
ACTIVATIONS: dict[str, Callable[[np.ndarray], np.ndarray]] = {"tanh": np.tanh, "relu": lambda x: np.maximum(x, 0.0)}

#: Folder of the examples' runs (``<runs>/<example>/policy.pt``); ``LF_MARL_RUNS`` overrides it.
RUNS = Path(os.environ.get("LF_MARL_RUNS", "runs/marl"))


def torch_layers(*modules: Any) -> list[tuple[Any, ...]]:
    """The layers of torch modules, in order, as ``policy.pt`` stores them (Linear, Tanh, ReLU; containers walked).

    ``ValueError`` for any other module holding parameters or computing something (a LayerNorm).
    """
    import torch

    layers: list[tuple[Any, ...]] = []
    for module in modules:
        if isinstance(module, torch.nn.Linear):
            bias = module.bias if module.bias is not None else torch.zeros(module.out_features)
            weight = module.weight.detach().cpu().double().clone()
            layers.append(("linear", weight, bias.detach().cpu().double().clone()))
        elif isinstance(module, torch.nn.Tanh):
            layers.append(("tanh",))
        elif isinstance(module, torch.nn.ReLU):
            layers.append(("relu",))
        elif isinstance(module, torch.nn.Identity):
            continue
        elif len(list(module.children())):
            layers += torch_layers(*module.children())
        else:
            raise ValueError(f"cannot export {type(module).__name__}: only Linear, Tanh and ReLU layers are stored")
    return layers


def save_policy(path: str | os.PathLike[str], nets: dict[str, list[tuple[Any, ...]]], agents: dict[str, str],
                interface: Interface | dict[str, Any], output: str = "clip",
                obs_norm: dict[str, Any] | None = None, meta: dict[str, Any] | None = None) -> Path:
    """Write ``policy.pt``: networks (`torch_layers`), agent -> network, interface, output map, normalization.

    ``obs_norm``: ``{"mean": (F,), "var": (F,), "epsilon": float, "clip": float}`` applied as
    ``clip((x − mean) / sqrt(var + epsilon), ±clip)``; ``meta``: text worth keeping (client, budget).
    """
    import torch

    if output not in ("clip", "tanh"):
        raise ValueError(f"output must be 'clip' or 'tanh', got {output!r}")
    unknown = sorted(set(agents.values()) - set(nets))
    if unknown:
        raise ValueError(f"agents use networks {unknown} that are not in nets {sorted(nets)}")
    options = interface if isinstance(interface, dict) else {
        f: getattr(interface, f) for f in Interface.__dataclass_fields__}
    norm = None if obs_norm is None else {
        "mean": torch.as_tensor(np.asarray(obs_norm["mean"], dtype=float)),
        "var": torch.as_tensor(np.asarray(obs_norm["var"], dtype=float)),
        "epsilon": float(obs_norm.get("epsilon", 1e-8)), "clip": float(obs_norm.get("clip", 10.0))}
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    torch.save({"format": FORMAT, "nets": nets, "agents": dict(agents), "interface": dict(options),
                "output": output, "obs_norm": norm, "meta": {k: str(v) for k, v in (meta or {}).items()}}, path)
    return path


#: The keys of a ``policy.pt``.
_KEYS = ("format", "nets", "agents", "interface", "output", "obs_norm", "meta")


def _array(tensor: Any, what: str, path: Path, dims: int) -> np.ndarray:
    """The real, finite float64 array of ``tensor`` (``dims`` dimensions); ``ValueError`` naming ``what``."""
    import torch

    if not isinstance(tensor, torch.Tensor) or tensor.is_complex() or not tensor.is_floating_point():
        raise ValueError(f"{path}: {what} must be a real floating-point tensor")
    array = tensor.detach().cpu().double().numpy()
    if array.ndim != dims or 0 in array.shape or not np.isfinite(array).all():
        raise ValueError(f"{path}: {what} must be a non-empty {dims}-d array of finite values, got shape "
                         f"{array.shape}")
    return array


def _network(name: str, layers: Any, path: Path) -> list[tuple[Any, ...]]:
    """A network's layers as numpy, checked: known layers, shapes that chain, at least one linear layer."""
    if not isinstance(layers, (list, tuple)) or not layers:
        raise ValueError(f"{path}: network {name!r} must be a non-empty list of layers")
    out: list[tuple[Any, ...]] = []
    width = None
    for k, layer in enumerate(layers):
        kind = layer[0] if isinstance(layer, (list, tuple)) and layer else None
        if kind == "linear" and len(layer) == 3:
            w = _array(layer[1], f"network {name!r} layer {k} weight", path, 2)
            b = _array(layer[2], f"network {name!r} layer {k} bias", path, 1)
            if b.shape != (w.shape[0],) or (width is not None and w.shape[1] != width):
                raise ValueError(f"{path}: network {name!r} layer {k}: weight {w.shape} and bias {b.shape} do not "
                                 f"follow the previous width {width}")
            width = w.shape[0]
            out.append(("linear", w, b))
        elif kind in ACTIVATIONS and len(layer) == 1:
            out.append((kind,))
        else:
            raise ValueError(f"{path}: network {name!r} layer {k} is {str(kind)[:40]!r}; a layer is ('linear', W, b), "
                             f"{', '.join(repr((a,)) for a in ACTIVATIONS)}")
    if width is None or width < 2:
        raise ValueError(f"{path}: network {name!r} needs a linear layer and at least 2 outputs (the wheel actions)")
    return out


def load_policy(path: str | os.PathLike[str]) -> dict[str, Any]:
    """The contents of a ``policy.pt`` as numpy arrays; ``ValueError`` (one line) naming the file if it is not one.

    Only plain tensors are read (``torch.load(weights_only=True)``: a pickle of anything else is refused, never
    loaded); every key, layer, shape and value is checked (finite, real), ``output`` is ``clip`` or ``tanh``.
    """
    import torch

    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: no such policy file (train it first with one of the examples/ scripts)")
    try:
        data = torch.load(path, weights_only=True)
    except Exception as err:  # noqa: BLE001 - any unreadable file is the same one-line error
        first = next((line.strip() for line in str(err).splitlines() if line.strip()), "")
        raise ValueError(f"{path}: not a policy file of plain tensors ({type(err).__name__}: {first[:160]}); it "
                         f"is not loaded (a pickle of anything else could run code)") from None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise ValueError(f"{path}: not a {FORMAT} file")
    missing = [k for k in _KEYS if k not in data]
    if missing or set(data) - set(_KEYS):
        raise ValueError(f"{path}: a {FORMAT} file holds {list(_KEYS)}; missing {missing}, unknown "
                         f"{sorted(set(data) - set(_KEYS))}")
    if data["output"] not in ("clip", "tanh"):
        raise ValueError(f"{path}: output must be 'clip' or 'tanh', got {str(data['output'])[:40]!r}")
    if not isinstance(data["nets"], dict) or not data["nets"]:
        raise ValueError(f"{path}: nets must map network names to their layers")
    nets = {str(name): _network(str(name), layers, path) for name, layers in data["nets"].items()}
    agents = data["agents"]
    if not isinstance(agents, dict) or "leader" not in agents or not all(
            isinstance(a, str) and isinstance(n, str) and n in nets for a, n in agents.items()):
        raise ValueError(f"{path}: agents must map every robot (the leader included) to one of the networks "
                         f"{sorted(nets)}")
    if not isinstance(data["interface"], dict):
        raise ValueError(f"{path}: interface must be a mapping of Interface options")
    try:
        Interface(**data["interface"])
    except (TypeError, ValueError) as err:
        raise ValueError(f"{path}: interface: {err}") from None
    norm = data["obs_norm"]
    if norm is not None:
        if not isinstance(norm, dict) or set(norm) != {"mean", "var", "epsilon", "clip"}:
            raise ValueError(f"{path}: obs_norm must be null or hold mean, var, epsilon and clip")
        mean, var = _array(norm["mean"], "obs_norm.mean", path, 1), _array(norm["var"], "obs_norm.var", path, 1)
        scalars = [norm[k] for k in ("epsilon", "clip")]
        if mean.shape != var.shape or (var < 0).any() or not all(
                isinstance(v, (int, float)) and not isinstance(v, bool) and np.isfinite(v) and v >= 0 for v in scalars):
            raise ValueError(f"{path}: obs_norm: mean and var of one length, var >= 0, epsilon and clip finite >= 0")
        norm = {**norm, "mean": mean, "var": var}
    meta = data["meta"] if isinstance(data["meta"], dict) else {}
    return {**data, "nets": nets, "obs_norm": norm, "meta": {str(k): str(v) for k, v in meta.items()}}


def forward(layers: Sequence[tuple[Any, ...]], x: np.ndarray) -> np.ndarray:
    """The network's output for inputs ``x`` (..., F), float64."""
    for layer in layers:
        x = x @ layer[1].T + layer[2] if layer[0] == "linear" else ACTIVATIONS[layer[0]](x)
    return x


def robot_names(n: int) -> list[str]:
    """``leader``, ``follower_1`` … ``follower_{n-1}``: the env's agent names for a chain of n robots."""
    return ["leader"] + [f"follower_{i}" for i in range(1, n)]


class MarlPolicy:
    """Controller of a ``policy.pt`` (module docstring); subclasses name the file with ``path``.

    Args:
        context: control period, torque limit and nominal plant (the ``accel`` interface's An⁻¹).
        path: the policy file (default: the class's ``path``).
    """

    name = "marl"
    uses_ground_truth = False
    path: str | os.PathLike[str] = RUNS / "policy.pt"

    def __init__(self, context: ControlContext | None = None, path: str | os.PathLike[str] | None = None) -> None:
        self.context = context if context is not None else ControlContext()
        data = load_policy(path if path is not None else self.path)
        self.nets: dict[str, list[tuple[Any, ...]]] = data["nets"]
        self.agents: dict[str, str] = data["agents"]
        self.interface = Interface(**data["interface"])
        self.output: str = data["output"]
        self.obs_norm: dict[str, Any] | None = data["obs_norm"]
        self.meta: dict[str, str] = data["meta"]
        followers = [a for a in robot_names(len(self.agents)) if a in self.agents and a != "leader"]
        self._last_follower = self.agents[followers[-1]] if followers else self.agents["leader"]
        self.io: AgentInterface | None = None
        self._restart: np.ndarray | None = None
        self.estimate = None

    def reset(self, indices: Iterable[int] | None = None) -> None:
        """Restart the interface state of episodes ``indices`` (all if None)."""
        if indices is None:
            self.io, self._restart = None, None
        else:
            rows = np.asarray(list(indices), dtype=np.int64).reshape(-1)
            self._restart = rows if self._restart is None else np.union1d(self._restart, rows)

    def act(self, obs: np.ndarray, truth: np.ndarray | None = None) -> np.ndarray:
        """Normalized torques ``(B, n, 2)`` for observations ``(B, n, 8)``."""
        obs = np.asarray(obs, dtype=np.float32)
        B, n = obs.shape[:2]
        if self.io is None or self.io.previous.shape[:2] != (B, n):
            self.io = AgentInterface(self.interface, B, n, self.context.control_dt, self.context.torque_limit,
                                     self.context.nominal)
            self._restart = np.arange(B)
        starts = self._restart if self._restart is not None else None
        self._restart = None
        x = self.io.observe(obs, starts).astype(float)
        if self.obs_norm is not None:
            norm = self.obs_norm
            x = np.clip((x - norm["mean"]) / np.sqrt(norm["var"] + norm["epsilon"]), -norm["clip"], norm["clip"])
            x = x.astype(np.float32).astype(float)  # what the network saw in training (float32)
        u = np.empty((B, n, 2))
        for i, agent in enumerate(robot_names(n)):
            net = self.agents.get(agent, self._last_follower if i else self.agents["leader"])
            u[:, i] = forward(self.nets[net], x[:, i])[..., :2]
        u = np.tanh(u) if self.output == "tanh" else np.clip(u, -1.0, 1.0)
        return self.io.command(u)


class SuperSuitPPO(MarlPolicy):
    """SB3 PPO trained through SuperSuit, one network shared by every robot (``examples/supersuit_ppo.py``)."""

    name = "supersuit-ppo"
    path = RUNS / "supersuit_ppo" / "policy.pt"


class TorchRLMAPPO(MarlPolicy):
    """TorchRL MAPPO, a network for the leader and one for the followers (``examples/torchrl_mappo.py``)."""

    name = "torchrl-mappo"
    path = RUNS / "torchrl_mappo" / "policy.pt"


class RLlibPPO(MarlPolicy):
    """RLlib PPO, one policy per robot (``examples/rllib_ppo.py``)."""

    name = "rllib-ppo"
    path = RUNS / "rllib_ppo" / "policy.pt"
