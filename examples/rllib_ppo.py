"""RLlib PPO with one policy per robot (``policy_mapping_fn``: the agent's name is its policy's).

    python examples/rllib_ppo.py --minutes 20
    PYTHONPATH=examples lf-evaluate --policy marl_policy:RLlibPPO,nominal-fl --scenario paper

RLlib's ``ParallelPettingZooEnv`` over the parallel env with the learnable interface (``LEARNABLE``,
the README's "MARL clients") and minimal infos; RLlib's new API stack, a local env runner and learner
(no cluster: ``ray.init`` starts one on this machine).  Each robot's ``RLModule`` (an MLP encoder and
a Gaussian head, mean and log-std) is written to ``<out>/policy.pt`` (`marl_policy`: the action
is the mean, clipped to [-1, 1], as RLlib's deterministic action on the Box(-1, 1) action space).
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
    """Wall-clock budget of the training [min]; it stops after the first iteration past it."""
    iterations: int = 100_000
    """At most this many PPO iterations."""
    batch: int = 4_000
    """Robot-steps per iteration (``train_batch_size_per_learner``)."""
    minibatch: int = 500
    """Robot-steps per SGD minibatch."""
    epochs: int = 10
    """SGD epochs per iteration."""
    scenario: str = "random"
    """``random`` (the training family, as ``train.py``) or a scenario name or file."""
    seed: int = 0
    """Seed of RLlib (torch and the env)."""
    out: Path = RUNS / "rllib_ppo"
    """Folder of ``policy.pt``."""


def parse(argv: list[str] | None = None) -> Options:
    """The options from the command line."""
    return parse_options(Options, argv, __doc__.splitlines()[0])


def make_env(config: dict[str, Any]) -> Any:
    """The RLlib env of ``config`` (``scenario``: ``random`` or a name)."""
    from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv

    from envs.leader_follower import parallel_env

    scenario: Any = config.get("scenario", "random")
    if scenario == "random":
        from agents.training import training_spec
        from envs.randomize import RandomScenarios

        scenario = RandomScenarios(training_spec())
    return ParallelPettingZooEnv(parallel_env(scenario=scenario, interface=LEARNABLE, infos="minimal"))


def policy_mapping_fn(agent_id: str, episode: Any = None, **kwargs: Any) -> str:
    """One policy per robot: the policy of ``follower_1`` is ``follower_1``."""
    return agent_id


def train(options: Options) -> Path:
    """Train within the budget and write ``policy.pt``; returns its path."""
    import ray
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.rllib.core.rl_module.default_model_config import DefaultModelConfig
    from ray.tune.registry import register_env

    register_env("leader_follower", make_env)
    agents = make_env({"scenario": options.scenario}).possible_agents
    config = (PPOConfig()
              .environment("leader_follower", env_config={"scenario": options.scenario})
              .env_runners(num_env_runners=0, num_envs_per_env_runner=1)
              .learners(num_learners=0)
              .multi_agent(policies=set(agents), policy_mapping_fn=policy_mapping_fn)
              .rl_module(model_config=DefaultModelConfig(fcnet_hiddens=[64, 64], fcnet_activation="tanh",
                                                         vf_share_layers=False))
              .training(train_batch_size_per_learner=options.batch, minibatch_size=options.minibatch,
                        num_epochs=options.epochs, lr=3e-4, gamma=0.98, lambda_=0.95)
              .debugging(seed=options.seed))
    started = not ray.is_initialized()  # a Ray this script starts, it stops (a caller's Ray is left running)
    if started:
        ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        algo = config.build_algo()
        start, steps, it = time.monotonic(), 0, 0
        while it < options.iterations and time.monotonic() - start < 60.0 * options.minutes:
            result = algo.train()
            steps = int(result.get("num_env_steps_sampled_lifetime", result.get("env_runners", {})
                                   .get("num_env_steps_sampled_lifetime", steps)))
            it += 1
        wall = time.monotonic() - start
        nets = {}
        for agent in agents:
            module = algo.get_module(agent)
            nets[agent] = torch_layers(module.encoder.actor_encoder, module.pi)
        algo.stop()
    finally:
        if started:
            ray.shutdown()
    path = save_policy(options.out / "policy.pt", nets, {a: a for a in agents}, LEARNABLE, output="clip",
                       meta={"client": "ray[rllib] 2.61 PPO, a policy per robot", "iterations": it, "steps": steps,
                             "wall_s": round(wall, 1), "scenario": options.scenario, "seed": options.seed})
    print(f"{it} iterations, {steps} env steps in {wall:.0f} s; wrote {path}")
    return path


def main(argv: list[str] | None = None) -> int:
    """Parse, train, write."""
    train(parse(argv))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
