"""An asymmetric actor-critic for PPO / A2C: the critic reads the ground truth, the actor only measurements.

A standard sim-to-real device (Pinto et al., 2018, "Asymmetric actor critic for image-based robot learning"):
in simulation the value function may use what no real controller has (here the true lumped uncertainty, the
disturbance, the plant's parameters: [`envs.interface.PRIVILEGED`][] fields, interface option
``privileged``), which makes the advantages the actor learns from less noisy, while the policy itself acts on
the measured observation alone, so it stays a fair contestant.

[`AsymmetricActorCriticPolicy`][] is SB3's ``ActorCriticPolicy`` with separate feature extractors: the
critic's flattens the whole observation, the actor's ([`MaskedFlatten`][]) multiplies the ``hidden``
columns (after normalization) by zero.  The actor's output therefore cannot depend on them: an evaluation,
which has no ground truth, leaves those fields zero and acts exactly as the policy did in training
(``tests/test_asymmetric.py`` checks both).
"""

from __future__ import annotations

from typing import Any

import torch
from gymnasium import spaces
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor, get_flattened_obs_dim

__all__ = ["AsymmetricActorCriticPolicy", "MaskedFlatten"]


class MaskedFlatten(BaseFeaturesExtractor):
    """Flatten the observation and zero the columns ``hidden = (start, stop)`` (the actor's view)."""

    def __init__(self, observation_space: spaces.Space, hidden: tuple[int, int]) -> None:
        dim = get_flattened_obs_dim(observation_space)
        start, stop = (int(v) for v in hidden)
        if not 0 <= start <= stop <= dim:
            raise ValueError(f"hidden columns {start}:{stop} are not within the observation's {dim} fields")
        super().__init__(observation_space, dim)
        keep = torch.ones(dim)
        keep[start:stop] = 0.0
        self.register_buffer("keep", keep)
        self.keep: torch.Tensor
        self.hidden = (start, stop)

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        """(batch, dim) features: the observation with the hidden columns zero."""
        return torch.flatten(observations, start_dim=1) * self.keep


class AsymmetricActorCriticPolicy(ActorCriticPolicy):
    """``ActorCriticPolicy`` whose actor does not see the observation's ``hidden`` columns (module docstring).

    The other arguments are ``ActorCriticPolicy``'s; ``share_features_extractor`` is always False.

    Args:
        hidden: (start, stop) of the columns only the critic reads (the ``privileged`` fields).
    """

    def __init__(self, observation_space: spaces.Space, action_space: spaces.Space, lr_schedule: Any,
                 *args: Any, hidden: tuple[int, int] = (0, 0), **kwargs: Any) -> None:
        self.hidden = (int(hidden[0]), int(hidden[1]))
        kwargs["share_features_extractor"] = False
        super().__init__(observation_space, action_space, lr_schedule, *args, **kwargs)
        # the actor's extractor has no parameters (a buffer only): the optimizer built above is unchanged
        self.pi_features_extractor = MaskedFlatten(observation_space, self.hidden)
        self.features_extractor = self.pi_features_extractor

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data["hidden"] = self.hidden
        return data
