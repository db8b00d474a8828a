"""What ``lf-evaluate`` checks of its policies by name before anything is simulated.

[`check_policies`][] resolves every name through [`policies.registry`][] and hands
[`evaluation.rollout.check_runnable`][] each one's task and, for a plug-in, its builder.
"""

from __future__ import annotations

from collections.abc import Sequence

from envs.scenarios import Scenario
from evaluation.rollout import check_runnable
from policies import registry


def check_policies(names: Sequence[str], scenarios: Sequence[Scenario]) -> None:
    """``ValueError`` naming the first of ``names`` that cannot run on ``scenarios`` ([`check_runnable`][])."""
    check_runnable(((name, registry.task(name), registry.builder(name) if registry.is_plugin(name) else None)
                    for name in map(registry.resolve, names)), scenarios)
