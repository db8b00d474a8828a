"""A policy trained by a multi-agent library, scored by ``lf-evaluate`` beside the built-in rows.

The MARL examples (``supersuit_ppo.py``, ``torchrl_mappo.py``, ``rllib_ppo.py``) end by writing their
actor networks to ``policy.pt`` with :func:`save_policy`; the classes at the end of this file are
controllers (the plug-in path ``module:Class``) that load one and act with it::

    PYTHONPATH=examples lf-evaluate --policy marl_policy:SuperSuitPPO,nominal-fl --scenario paper

``policy.pt`` holds plain tensors (loaded with ``torch.load(weights_only=True)``): for each network a
list of layers ``("linear", W, b)`` / ``("tanh",)`` / ``("relu",)``, which agent uses which network,
the :class:`~envs.interface.Interface` the policy was trained with, an optional observation
normalization (SB3 ``VecNormalize``'s frozen mean and variance) and how the network's output becomes
the action in [-1, 1] (``clip`` or ``tanh``).  The controller applies the same
:class:`~envs.interface.AgentInterface` as the env did in training, so the policy is scored as it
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
    """Write ``policy.pt``: networks (:func:`torch_layers`), agent -> network, interface, output map, normalization.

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


def load_policy(path: str | os.PathLike[str]) -> dict[str, Any]:
    """The contents of a ``policy.pt`` as numpy arrays; ``ValueError`` naming the file if it is not one."""
    import torch

    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: no such policy file (train it first with one of the examples/ scripts)")
    try:
        data = torch.load(path, weights_only=True)
    except Exception as err:  # noqa: BLE001 - any unreadable file is the same one-line error
        raise ValueError(f"{path}: not a policy file ({type(err).__name__}: {err})") from None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise ValueError(f"{path}: not a {FORMAT} file")
    nets = {name: [(layer[0], *(t.numpy() for t in layer[1:])) for layer in layers]
            for name, layers in data["nets"].items()}
    for name, layers in nets.items():
        for layer in layers:
            if layer[0] not in ("linear", *ACTIVATIONS):
                raise ValueError(f"{path}: network {name!r} has an unknown layer {layer[0]!r}")
    norm = data["obs_norm"]
    if norm is not None:
        norm = {**norm, "mean": norm["mean"].numpy(), "var": norm["var"].numpy()}
    return {**data, "nets": nets, "obs_norm": norm}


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
