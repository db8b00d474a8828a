"""SB3 PPO through SuperSuit (PettingZoo's tutorial recipe), one network shared by every robot.

    python examples/supersuit_ppo.py --minutes 20
    PYTHONPATH=examples lf-evaluate --policy marl_policy:SuperSuitPPO,nominal-fl --scenario paper

``pettingzoo_env_to_vec_env_v1`` makes each robot of the chain one slot of a vector env (parameter
sharing: one policy, each robot its own observation) and ``concat_vec_envs_v1`` stacks copies of the
chain.  The env is built with the learnable interface (``LEARNABLE``: error features, accelerations
through the nominal An⁻¹, the bounded log reward; docs/reinforcement-learning.md, *Multi-agent clients*,
says why), episodes
are drawn from the training family (``--scenario random``, never a held-out seed), and the time
limit reaches SB3 as ``TimeLimit.truncated``, so the cut-off at the end of an episode is bootstrapped.
Two things of SuperSuit's ``ConcatVecEnv`` are avoided: ``PPO(..., seed=)`` (it calls the vec
env's missing ``seed``; the copies are seeded through ``reset(seed=)`` instead) and ``get_attr``.
The policy is written to ``<out>/policy.pt`` (`marl_policy`).  Progress goes to stderr every
`EVERY_S` seconds (robot-steps, the budget used, the mean episode return), and the run ends with
the policy's score on the paper scenario, as ``train.py`` ends with its validation score.
"""

from __future__ import annotations

import dataclasses
import sys
import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))  # marl_policy, when run from elsewhere

from example_options import parse_options  # noqa: E402
from marl_policy import LEARNABLE, RUNS, MarlPolicy, save_policy, torch_layers  # noqa: E402

#: Seconds between two progress lines on stderr.
EVERY_S = 30.0


@dataclasses.dataclass
class Options:
    """Options of the example (each a command-line flag)."""

    minutes: float = 20.0
    """Wall-clock budget of the training [min]; it stops at the first rollout past it."""
    timesteps: int = 50_000_000
    """At most this many robot-steps (one per robot per control step)."""
    scenario: str = "random"
    """``random`` (the training family, as ``train.py``) or a scenario name or file."""
    n_envs: int = 8
    """Copies of the chain in the vector env (each gives one slot per robot)."""
    n_steps: int = 256
    """PPO's rollout length per slot."""
    seed: int = 0
    """Seed of torch and of the copies' RNGs (copy i gets seed + i)."""
    out: Path = RUNS / "supersuit_ppo"
    """Folder of ``policy.pt`` and ``model.zip``."""


def parse(argv: list[str] | None = None) -> Options:
    """The options from the command line (``--minutes 0.5 --out /tmp/x``)."""
    return parse_options(Options, argv, __doc__.splitlines()[0])


def scenario_source(name: str) -> Any:
    """The training family's sampler for ``random``, else the name or path (the env loads it)."""
    if name == "random":
        from agents.training import training_spec
        from envs.randomize import RandomScenarios

        return RandomScenarios(training_spec())
    return name


def make_vec_env(options: Options) -> tuple[Any, list[str]]:
    """The tutorial recipe: parallel env -> SuperSuit vec env of robots -> ``n_envs`` copies -> SB3 VecNormalize.

    Returns the vec env and the chain's agents (the vec env's slots are the copies' robots in this order).
    """
    import supersuit as ss
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    from envs.leader_follower import parallel_env

    chain = parallel_env(scenario=scenario_source(options.scenario), interface=LEARNABLE)
    env = ss.pettingzoo_env_to_vec_env_v1(chain)
    with warnings.catch_warnings():  # each SB3 wrapper asks the copies for a render_mode they lack, and uses None:
        # right here (nothing is rendered)
        warnings.filterwarnings("ignore", message="The `render_mode` attribute is not defined", category=UserWarning)
        venv = ss.concat_vec_envs_v1(env, options.n_envs, num_cpus=1, base_class="stable_baselines3")
        venv.venv.reset(seed=options.seed)  # copy i from seed + i; SB3's later resets continue these RNGs
        wrapped = VecNormalize(VecMonitor(venv), norm_obs=True, norm_reward=True, gamma=0.98)
    return wrapped, list(chain.possible_agents)


def train(options: Options) -> Path:
    """Train PPO within the budget, write ``policy.pt`` (and SB3's ``model.zip``); returns the policy file."""
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback

    class Budget(BaseCallback):
        """Stop the training once ``seconds`` of wall time have passed (mid-rollout: that rollout is not used).

        Every `EVERY_S` seconds a line on stderr: robot-steps, the budget used, the mean episode return.
        """

        def __init__(self, seconds: float) -> None:
            super().__init__()
            self.seconds, self.start = seconds, time.monotonic()
            self.printed = self.start

        def _on_step(self) -> bool:
            now = time.monotonic()
            if now - self.printed >= EVERY_S:
                self.printed = now
                returns = [e["r"] for e in self.model.ep_info_buffer or []]
                ret = f", mean episode return {np.mean(returns):.4g}" if returns else ""
                print(f"supersuit_ppo: {self.num_timesteps:,} robot-steps, {_clock(now - self.start)} of "
                      f"{_clock(self.seconds)} ({100 * (now - self.start) / self.seconds:.0f} %){ret}",
                      file=sys.stderr, flush=True)
            return now < self.start + self.seconds

    torch.manual_seed(options.seed)
    venv, agents = make_vec_env(options)
    batch = options.n_steps * venv.num_envs
    model = PPO("MlpPolicy", venv, n_steps=options.n_steps, batch_size=min(512, batch), n_epochs=10, gamma=0.98,
                gae_lambda=0.95, learning_rate=3e-4, clip_range=0.2, max_grad_norm=0.5,
                policy_kwargs={"net_arch": [64, 64], "log_std_init": -2.0}, device="cpu", verbose=0)
    start = time.monotonic()
    model.learn(options.timesteps, callback=Budget(60.0 * options.minutes))
    wall = time.monotonic() - start
    options.out.mkdir(parents=True, exist_ok=True)
    model.save(options.out / "model.zip")
    policy = model.policy
    layers = torch_layers(policy.mlp_extractor.policy_net, policy.action_net)
    rms = venv.obs_rms
    path = save_policy(options.out / "policy.pt", {"shared": layers}, dict.fromkeys(agents, "shared"), LEARNABLE,
                       output="clip", obs_norm={"mean": rms.mean, "var": rms.var, "epsilon": venv.epsilon,
                                                "clip": venv.clip_obs},
                       meta={"client": "supersuit 3.11 + sb3 PPO", "steps": model.num_timesteps,
                             "wall_s": round(wall, 1), "scenario": options.scenario, "seed": options.seed})
    print(f"{model.num_timesteps:,} robot-steps in {wall:.0f} s "
          f"({model.num_timesteps / max(wall, 1e-9):.0f}/s); wrote {path}")
    return path


def _clock(seconds: float) -> str:
    s = int(round(seconds))
    return f"{s // 60}:{s % 60:02d}"


def score_line(path: Path) -> str:
    """The trained policy's score on the paper scenario (the leaderboard's primary score), as one line."""
    from agents.validation import validation_score
    from controllers.base import ControlContext
    from envs.scenarios import load_scenario
    paper = load_scenario("paper")
    score, diverged = validation_score(MarlPolicy(ControlContext.from_scenario(paper), path=path), [paper])
    return (f"score on the paper scenario: {score:.4f} rad/s{' (diverged)' if diverged else ''}, lower is better; "
            f"beside nominal-fl: PYTHONPATH=examples lf-evaluate --policy marl_policy:SuperSuitPPO,nominal-fl "
            f"--scenario paper")


def main(argv: list[str] | None = None) -> int:
    """Parse, train, write, score."""
    print(score_line(train(parse(argv))))
    return 0


if __name__ == "__main__":
    np.set_printoptions(precision=4)
    raise SystemExit(main())
