"""The deterministic action of a trained SB3 actor as a few numpy float32 operations.

``model.predict(obs, deterministic=True)`` costs about 0.5–0.8 ms a call whatever the batch (train-mode
switches over every module, ``obs_to_tensor``, a torch ``Distribution`` built and validated, numpy ↔ torch),
while the 64×64 actor itself is three small matrix products.  Evaluation calls it once per control step,
6 000 times an episode, so that overhead was most of a learned policy's evaluation time
(``benchmarks/bench_eval.py``).  [`NumpyActor`][] computes what ``predict`` returns for the actors it
recognizes, reading the layers' weights in place (numpy views of the torch parameters, so a model that
keeps training is always read as it is now):

* PPO / A2C (``ActorCriticPolicy``, diagonal Gaussian): ``clip(action_net(policy_net(x)), low, high)``;
* SAC / TQC (squashed Gaussian, gSDE or not): ``unscale(tanh(mu(latent_pi(x))))``;
* TD3 (``mu`` ending in tanh): ``unscale(mu(x))``,
* the asymmetric critic's actor ([`agents.asymmetric`][]): PPO's, its input's hidden columns zeroed first,

with ``unscale(a) = low + 0.5 (a + 1)(high − low)`` as in SB3, for a flat ``Box`` observation through
SB3's ``FlattenExtractor`` and hidden layers of ``Linear``, ``Tanh``, ``ReLU`` and ``Identity``.  The
arithmetic is float32 as torch's, in another summation order: actions agree with ``predict`` to float32
round-off (``tests/test_speed.py`` states the tolerance), not bit for bit.  Anything else (a recurrent
policy, another extractor or layer, CrossQ's batch renormalization) gives ``None`` from
[`numpy_actor`][], and the caller keeps ``predict``.
"""

from __future__ import annotations

import contextlib
import sys
from collections.abc import Iterator
from typing import Any

import numpy as np

#: Rows of a forward pass per torch intra-op thread.  Evaluation's batches (at most ``--chunk`` episodes × robots,
#: a few thousand rows of a 64×64 MLP) are microseconds of arithmetic: a second thread only adds its wake-up and,
#: on a busy 2-core machine, waits for a core (loading one shipped model took 0.30 s with torch's default 2 threads
#: against 0.035 s with one, ``predict`` 0.82 ms against 0.53 ms, measured here under load).
ROWS_PER_TORCH_THREAD = 16_384


def threads_for(rows: int) -> int:
    """Torch intra-op threads worth using for a small MLP's forward pass of ``rows`` rows (at least 1)."""
    return max(1, rows // ROWS_PER_TORCH_THREAD)


@contextlib.contextmanager
def torch_threads(threads: int) -> Iterator[None]:
    """Run the block with at most ``threads`` torch intra-op threads, restoring torch's setting after it.

    A no-op when torch is not imported (a test double of a model) or already uses no more.
    """
    torch = sys.modules.get("torch")
    before = torch.get_num_threads() if torch is not None else 0
    if torch is None or before <= threads:
        yield
        return
    torch.set_num_threads(threads)
    try:
        yield
    finally:
        torch.set_num_threads(before)

#: The hidden layers understood (torch module class names) and what each does to h (float32, in place).
_ACTIVATIONS = ("Tanh", "ReLU", "Identity")


class NumpyActor:
    """Deterministic actions ``(rows, action_dim)`` float32 of observations ``(rows, obs_dim)`` float32.

    Args:
        layers: ``("linear", W, b)`` (W ``(out, in)``, b ``(out,)``, float32, read at every call), ``("mask", m)``
            (the input times ``m`` (in,) float32) or
            ``(name,)`` with name one of `_ACTIVATIONS`, in order.
        low, high: the action space's bounds ``(action_dim,)`` float32.
        squash: True for actors whose output is in [−1, 1] and is mapped onto [low, high] (SAC, TD3);
            False for PPO's Gaussian mean, clipped to [low, high].
    """

    def __init__(self, layers: list[tuple[Any, ...]], low: np.ndarray, high: np.ndarray, squash: bool) -> None:
        self.layers = layers
        self.low = np.asarray(low, dtype=np.float32)
        self.high = np.asarray(high, dtype=np.float32)
        self.squash = squash

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """The action ``predict(x, deterministic=True)`` returns for ``x`` (rows, obs_dim) float32."""
        h = np.asarray(x, dtype=np.float32)
        for layer in self.layers:
            if layer[0] == "linear":
                h = h @ layer[1].T
                h += layer[2]
            elif layer[0] == "mask":
                h = h * layer[1]
            elif layer[0] == "Tanh":
                np.tanh(h, out=h)
            elif layer[0] == "ReLU":
                np.maximum(h, 0.0, out=h)
        if self.squash:
            return self.low + (0.5 * (h + 1.0) * (self.high - self.low))
        return np.minimum(np.maximum(h, self.low, out=h), self.high, out=h)  # np.clip's bits, without its wrapper


def _layers(modules: list[Any]) -> list[tuple[Any, ...]] | None:
    """The [`NumpyActor`][] layers of torch ``modules`` (Sequentials flattened), None for one it does not know."""
    import torch

    out: list[tuple[Any, ...]] = []
    for m in modules:
        if isinstance(m, torch.nn.Sequential):
            inner = _layers(list(m))
            if inner is None:
                return None
            out += inner
        elif type(m) is torch.nn.Linear:
            w, b = m.weight, m.bias
            if w.dtype != torch.float32 or w.device.type != "cpu" or b is None:
                return None
            out.append(("linear", w.detach().numpy(), b.detach().numpy()))  # views: the live weights
        elif type(m).__name__ in _ACTIVATIONS and type(m).__module__.startswith("torch.nn"):
            if type(m).__name__ != "Identity":
                out.append((type(m).__name__,))
        else:
            return None
    return out


def numpy_actor(model: Any) -> NumpyActor | None:
    """A [`NumpyActor`][] computing ``model.predict(obs, deterministic=True)``, or None if it is not one it knows."""
    try:
        import torch
        from gymnasium import spaces
        from stable_baselines3.common.distributions import DiagGaussianDistribution
        from stable_baselines3.common.policies import ActorCriticPolicy
        from stable_baselines3.common.torch_layers import FlattenExtractor
    except ImportError:
        return None
    policy = getattr(model, "policy", None)
    if not isinstance(policy, torch.nn.Module) or type(policy).__name__.startswith("RecurrentActorCritic"):
        return None
    space, obs_space = getattr(policy, "action_space", None), getattr(policy, "observation_space", None)
    if not (isinstance(space, spaces.Box) and isinstance(obs_space, spaces.Box) and len(obs_space.shape) == 1
            and space.dtype == np.float32):
        return None
    if isinstance(policy, ActorCriticPolicy):
        from agents.asymmetric import MaskedFlatten

        extractor = type(policy.pi_features_extractor)
        if (type(policy.action_dist) is not DiagGaussianDistribution or policy.squash_output
                or extractor not in (FlattenExtractor, MaskedFlatten)):
            return None
        layers = _layers([policy.mlp_extractor.policy_net, policy.action_net])
        if layers is not None and extractor is MaskedFlatten:  # the asymmetric critic's actor: hidden columns zero
            keep: Any = policy.pi_features_extractor.keep
            layers = [("mask", keep.detach().numpy()), *layers]
        squash = False
    else:
        actor = getattr(policy, "actor", None)
        if actor is None or type(getattr(actor, "features_extractor", None)) is not FlattenExtractor \
                or not getattr(policy, "squash_output", False):
            return None
        if isinstance(getattr(actor, "latent_pi", None), torch.nn.Module) and type(actor.mu) is torch.nn.Linear:
            layers = _layers([actor.latent_pi, actor.mu])  # SAC, TQC: the squashed Gaussian's mode
            layers = None if layers is None else [*layers, ("Tanh",)]
        elif isinstance(getattr(actor, "mu", None), torch.nn.Sequential) and type(actor.mu[-1]) is torch.nn.Tanh:
            layers = _layers([actor.mu])  # TD3
        else:
            return None
        squash = True
    if layers is None or not any(layer[0] == "linear" for layer in layers):
        return None
    return NumpyActor(layers, space.low, space.high, squash)
