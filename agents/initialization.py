"""Output-layer initialization: a residual policy starts as its base, not as a random perturbation of it.

[`zero_output`][] sets the last layer of the policy's action mean to zero (weights and bias),
so the deterministic action is exactly 0 for every observation: the residual's correction is
zero, and the residual policy's first evaluation equals its base bit for bit (a test checks it).
Exploration starts small: the Gaussian's log-std (PPO, RecurrentPPO: the state-independent
parameter; SAC, TQC, CrossQ: the log-std layer, zero weights and this bias) is set to ``log_std``.
TD3's target actor is copied from the zeroed actor.
"""

from __future__ import annotations

from typing import Any


def zero_output(model: Any, log_std: float | None = None) -> None:
    """Zero the action-mean output layer of an SB3 / sb3-contrib model in place (module docstring)."""
    import torch

    policy = model.policy
    with torch.no_grad():
        if hasattr(policy, "action_net"):  # PPO, RecurrentPPO: a Linear layer on the latent, log_std a parameter
            policy.action_net.weight.zero_()
            policy.action_net.bias.zero_()
            if log_std is not None:
                policy.log_std.fill_(log_std)
            return
        actor = policy.actor
        mu = actor.mu
        if isinstance(mu, torch.nn.Sequential):  # TD3: Sequential ending in Linear, Tanh
            last = [m for m in mu if isinstance(m, torch.nn.Linear)][-1]
            last.weight.zero_()
            last.bias.zero_()
            policy.actor_target.load_state_dict(actor.state_dict())
            return
        mu.weight.zero_()  # SAC, TQC, CrossQ: squashed Gaussian, tanh(0) = 0
        mu.bias.zero_()
        if log_std is not None and isinstance(getattr(actor, "log_std", None), torch.nn.Linear):
            actor.log_std.weight.zero_()
            actor.log_std.bias.fill_(log_std)
