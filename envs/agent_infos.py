"""The per-agent infos of the PettingZoo view: the same keys, shapes and dtypes at reset and at every step.

Generic multi-agent clients stack the infos into arrays: TorchRL's ``PettingZooWrapper``
builds its info spec from the reset's infos and fails on a key that appears later or on a
text value; RLlib and SuperSuit pass them through.  So every value here is a float32 NumPy
scalar (shape ``()``) or a float32 array of a fixed shape, for every agent:

===================== ======== ========================================================== =======
key                   shape    meaning [unit]                                             infos=
===================== ======== ========================================================== =======
``time``              ()       time of the observation [s]                                full
``omega``             (2,)     true wheel speeds (ωR, ωL) [rad/s]                         full
``pose``              (3,)     (x, y, θ) [m, m, rad]                                      full
``b``                 (2,)     true drift b(ω) of docs/model.md §1 [rad/s²]               full
``lumped``            (2,)     mean lumped uncertainty ω̇ − An·τ over the step [rad/s²]    full
``disturbance``       (2,)     the scenario's disturbance [rad/s²]                        full
``params``            (5,)     true (M, d, R, L, J) in [`PARAM_NAMES`][envs.params.PARAM_NAMES]   full
``target``            (2,)     what the robot must track (the reward's target) [rad/s]    full
``diverged``          ()       1.0 once the chain terminated by divergence, else 0.0      both
``TimeLimit.truncated`` ()     1.0 iff the last step taken truncated the episode          both
``formation``         (8,)     the robot's row of ``task_truth`` (formation task)         full
===================== ======== ========================================================== =======

``TimeLimit.truncated`` is the flag SB3 reads to bootstrap a cut-off episode.  A reset does
not clear it: SuperSuit's ``pettingzoo_env_to_vec_env_v1`` resets inside the final step and
merges the reset's infos over the final step's, so the reset after a truncated episode must
carry the 1.0 for SB3 to see it.  The reason of a divergence, as text, is the env's
``divergence_reason`` (and the evaluation's per-agent table and results.json).
A task with ground truth adds it under its info key ([`envs.tasks.Task.info_key`][envs.tasks.base.Task.info_key],
``formation``
above), the robot's row of the core's ``task_truth``.
``infos="minimal"`` keeps only ``diverged`` and ``TimeLimit.truncated`` (the ground truth is
the oracle's and the scorer's, which read the core directly, not these dicts).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from envs.core import _INFO_SLICES, LeaderFollowerCore
from envs.reference_kinds import short_repr

#: The values of the env's ``infos=`` option.
INFO_MODES = ("full", "minimal")

_TRUTH_KEYS = ("omega", "pose", "b", "lumped", "disturbance", "params", "target")
_ZERO, _ONE = np.float32(0.0), np.float32(1.0)


def check_info_mode(mode: Any) -> str:
    """``mode`` if it is one of [`INFO_MODES`][], else ``ValueError`` naming it."""
    if not isinstance(mode, str) or mode not in INFO_MODES:
        raise ValueError(f"infos must be one of {list(INFO_MODES)}, got {short_repr(mode)}")
    return mode


def info_shapes(core: LeaderFollowerCore, mode: str) -> dict[str, tuple[int, ...]]:
    """Key -> shape of every agent's info dict (all float32), in the dicts' order."""
    shapes: dict[str, tuple[int, ...]] = {}
    if mode == "full":
        shapes["time"] = ()
        row = np.zeros(core.truth.shape[-1])
        shapes.update({k: row[s].shape for k, s in zip(_TRUTH_KEYS, _INFO_SLICES, strict=True)})
    shapes["diverged"] = ()
    shapes["TimeLimit.truncated"] = ()
    key = core.task_def.info_key
    if mode == "full" and core.task_state is not None and key is not None:
        shapes[key] = (core.task_state.truth.shape[-1],)
    return shapes


def minimal_infos(diverged: bool, truncated: bool, agents: list[str]) -> dict[str, dict[str, Any]]:
    """The ``infos="minimal"`` dicts by agent name: ``diverged`` and ``TimeLimit.truncated`` as float32 0/1.

    Built in one comprehension: the single env's lean step (issue 21's ≤ 0.6 × a Pendulum-v1 step).
    """
    d, c = (_ONE if diverged else _ZERO), (_ONE if truncated else _ZERO)  # immutable numpy scalars, shared
    return {agent: {"diverged": d, "TimeLimit.truncated": c} for agent in agents}


def agent_infos(core: LeaderFollowerCore, mode: str, truncated: bool, agents: list[str]) -> dict[str, dict[str, Any]]:
    """The infos of episode 0 of ``core`` by agent name (``agents``: the robots' names in order), one fresh dict each.

    ``truncated`` is the value of ``TimeLimit.truncated`` (the env's last step's flag); ``mode="minimal"``:
    [`minimal_infos`][].
    """
    if mode == "minimal":
        return minimal_infos(core.status.item(0) != 0, truncated, agents)
    diverged = _ONE if core.status.item(0) else _ZERO  # numpy scalars are immutable: shared, not copied
    cut = _ONE if truncated else _ZERO
    t = np.float32(core.step_count.item(0) * core.control_dt)
    rows = core.truth[0].astype(np.float32)
    om, po, dr, lu, di, pa, ta = _INFO_SLICES
    infos = {agent: {"time": t, "omega": r[om], "pose": r[po], "b": r[dr], "lumped": r[lu], "disturbance": r[di],
                     "params": r[pa], "target": r[ta], "diverged": diverged, "TimeLimit.truncated": cut}
             for agent, r in zip(agents, rows, strict=True)}
    key = core.task_def.info_key
    if core.task_state is not None and key is not None:
        for info, row in zip(infos.values(), core.task_state.truth[0].astype(np.float32), strict=True):
            info[key] = row
    return infos
