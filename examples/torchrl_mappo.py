"""TorchRL MAPPO / IPPO: the leader and the followers as two groups, each with its actor and critic.

    python examples/torchrl_mappo.py --minutes 20                 # MAPPO (a critic over its group)
    python examples/torchrl_mappo.py --minutes 20 --critic local  # IPPO
    PYTHONPATH=examples lf-evaluate --policy marl_policy:TorchRLMAPPO,nominal-fl --scenario paper

TorchRL's ``PettingZooWrapper`` over the parallel env with the group map ``{"leader": ["leader"],
"followers": [...]}``; per group a ``MultiAgentMLP`` actor (parameters shared inside the group) giving
a ``TanhNormal`` over the two actions, a ``MultiAgentMLP`` critic (``centralised``: it sees every
observation of its group, MAPPO; ``local``: its own, IPPO) and a ``ClipPPOLoss`` with GAE on the
group's reward and done keys.  The env has the learnable interface (``LEARNABLE``, the README's
"MARL clients"), its infos stay minimal (TorchRL copies every info key into its tensordicts).
The actors' means are written to ``<out>/policy.pt`` (`marl_policy`; the action is tanh(mean)).
"""

from __future__ import annotations

import dataclasses
import sys
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))  # marl_policy, when run from elsewhere

from example_options import parse_options  # noqa: E402
from marl_policy import LEARNABLE, RUNS, save_policy, torch_layers  # noqa: E402


@dataclasses.dataclass
class Options:
    """Options of the example (each a command-line flag)."""

    minutes: float = 20.0
    """Wall-clock budget of the training [min]; it stops after the first batch past it."""
    frames: int = 20_000_000
    """At most this many env steps."""
    frames_per_batch: int = 6_000
    """Env steps per PPO batch."""
    epochs: int = 10
    """PPO epochs per batch."""
    minibatch: int = 500
    """Env steps per minibatch."""
    critic: str = "centralised"
    """``centralised`` (MAPPO: the critic sees its group's observations) or ``local`` (IPPO)."""
    scenario: str = "random"
    """``random`` (the training family, as ``train.py``) or a scenario name or file."""
    seed: int = 0
    """Seed of torch and of the env."""
    out: Path = RUNS / "torchrl_mappo"
    """Folder of ``policy.pt``."""


def parse(argv: list[str] | None = None) -> Options:
    """The options from the command line; ``--critic`` is ``centralised`` or ``local``."""
    return parse_options(Options, argv, __doc__.splitlines()[0], {"critic": ["centralised", "local"]})


def make_env(options: Options) -> Any:
    """The wrapped env: groups ``leader`` and ``followers``."""
    from torchrl.envs.libs.pettingzoo import PettingZooWrapper

    from envs.leader_follower import parallel_env

    scenario: Any = options.scenario
    if scenario == "random":
        from agents.training import training_spec
        from envs.randomize import RandomScenarios

        scenario = RandomScenarios(training_spec())
    base = parallel_env(scenario=scenario, interface=LEARNABLE, infos="minimal")
    followers = [a for a in base.possible_agents if a != "leader"]
    return PettingZooWrapper(base, group_map={"leader": ["leader"], "followers": followers}, seed=options.seed)


def agent_layers(mlp: Any, i: int) -> list[tuple[Any, ...]]:
    """The layers of agent i of a (non-centralised) ``MultiAgentMLP`` (its own slice when parameters are not shared)."""
    import torch

    layers: list[tuple[Any, ...]] = []
    for key, module in mlp._empty_net.named_children():
        if isinstance(module, torch.nn.Linear):  # the weights live in mlp.params, stacked over agents unless shared
            weight, bias = mlp.params[key]["weight"], mlp.params[key]["bias"]
            if not mlp.share_params:
                weight, bias = weight[i], bias[i]
            layers.append(("linear", weight.detach().double().clone(), bias.detach().double().clone()))
        else:
            layers += torch_layers(module)
    return layers


def train(options: Options) -> Path:
    """Train within the budget and write ``policy.pt``; returns its path."""
    import torch
    from tensordict.nn import NormalParamExtractor, TensorDictModule, TensorDictSequential
    from torchrl.collectors import Collector
    from torchrl.modules import MultiAgentMLP, ProbabilisticActor, TanhNormal
    from torchrl.objectives import ClipPPOLoss, ValueEstimators

    torch.manual_seed(options.seed)
    env = make_env(options)
    actors, losses, means = {}, {}, {}
    for group, agents in env.group_map.items():
        obs_dim = env.observation_spec[group, "observation"].shape[-1]
        net = MultiAgentMLP(n_agent_inputs=obs_dim, n_agent_outputs=2 * 2, n_agents=len(agents), centralised=False,
                            share_params=True, depth=2, num_cells=64, activation_class=torch.nn.Tanh)
        means[group] = net
        module = TensorDictModule(torch.nn.Sequential(net, NormalParamExtractor()),
                                  in_keys=[(group, "observation")], out_keys=[(group, "loc"), (group, "scale")])
        spec = env.full_action_spec_unbatched[group, "action"]
        actors[group] = ProbabilisticActor(module, in_keys=[(group, "loc"), (group, "scale")],
                                           out_keys=[(group, "action")], distribution_class=TanhNormal,
                                           distribution_kwargs={"low": spec.space.low, "high": spec.space.high},
                                           return_log_prob=True, log_prob_key=(group, "sample_log_prob"))
        critic = TensorDictModule(MultiAgentMLP(n_agent_inputs=obs_dim, n_agent_outputs=1, n_agents=len(agents),
                                                centralised=options.critic == "centralised", share_params=True,
                                                depth=2, num_cells=64, activation_class=torch.nn.Tanh),
                                  in_keys=[(group, "observation")], out_keys=[(group, "state_value")])
        loss = ClipPPOLoss(actors[group], critic, clip_epsilon=0.2, entropy_coeff=1e-3, normalize_advantage=True)
        loss.set_keys(reward=(group, "reward"), action=(group, "action"), sample_log_prob=(group, "sample_log_prob"),
                      value=(group, "state_value"), done=(group, "done"), terminated=(group, "terminated"))
        loss.make_value_estimator(ValueEstimators.GAE, gamma=0.98, lmbda=0.95)
        losses[group] = loss
    policy = TensorDictSequential(*actors.values())
    params = [p for loss in losses.values() for p in loss.parameters()]
    optim = torch.optim.Adam(params, lr=3e-4)
    collector = Collector(env, policy, frames_per_batch=options.frames_per_batch,
                                  total_frames=options.frames, device="cpu", auto_register_policy_transforms=False)
    start = time.monotonic()
    frames, reward = 0, float("nan")
    for data in collector:
        frames += data.numel()
        with torch.no_grad():
            for loss in losses.values():
                loss.value_estimator(data, params=loss.critic_network_params,
                                     target_params=loss.target_critic_network_params)
        flat = data.reshape(-1)
        for _ in range(options.epochs):
            for idx in torch.randperm(flat.numel()).split(options.minibatch):
                batch = flat[idx]
                total = sum(sum(v for k, v in loss(batch).items() if k.startswith("loss_")) for loss in losses.values())
                optim.zero_grad()
                total.backward()
                torch.nn.utils.clip_grad_norm_(params, 0.5)
                optim.step()
        reward = float(data["next", "leader", "reward"].mean())
        if time.monotonic() - start > 60.0 * options.minutes:
            break
    collector.shutdown()
    wall = time.monotonic() - start
    nets = {group: agent_layers(means[group], 0) for group in env.group_map}
    agents = {a: group for group, names in env.group_map.items() for a in names}
    path = save_policy(options.out / "policy.pt", nets, agents, LEARNABLE, output="tanh",
                       meta={"client": f"torchrl 0.14 PPO, {options.critic} critic", "steps": frames,
                             "wall_s": round(wall, 1), "scenario": options.scenario, "seed": options.seed})
    print(f"{frames} env steps in {wall:.0f} s ({frames / max(wall, 1e-9):.0f}/s), last batch's leader reward "
          f"{reward:.3f}; wrote {path}")
    return path


def main(argv: list[str] | None = None) -> int:
    """Parse, train, write."""
    train(parse(argv))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
