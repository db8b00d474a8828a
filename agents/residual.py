"""The residual rule, in one place: a learned correction added to a base controller's action.

    a = clip(a_base + β · clip(a_rl, −1, 1), −1, 1)

with a_base the base controller's normalized action, a_rl the policy's output and β the
``residual_scale`` (the largest correction, in normalized action units).  Training
([`agents.vec_env`][]) and evaluation ([`agents.policy`][]) both call [`residual_action`][],
so a residual policy is scored exactly as it was trained.

A *command-level* residual (``residual_level="command"``, the formation task) corrects the formation
layer's follower command instead: its base is ``formation:NAME`` or ``velocity:NAME``
([`controllers.formation.FormationController`][]) and [`command_correction`][] gives the
(v [m/s], ω [rad/s]) added to the law's, β·clip(a_rl, −1, 1)·[`COMMAND_SCALE`][controllers.formation.COMMAND_SCALE].
"""

from __future__ import annotations

import numpy as np

from controllers.formation import COMMAND_SCALE


def residual_action(base: np.ndarray, correction: np.ndarray, scale: float) -> np.ndarray:
    """``clip(base + scale · clip(correction, −1, 1), −1, 1)``, elementwise on arrays ``(..., 2)``."""
    return np.clip(np.asarray(base, dtype=float) + scale * np.clip(np.asarray(correction, dtype=float), -1.0, 1.0),
                   -1.0, 1.0)


RESIDUAL_LEVELS = ("torque", "command")


def command_correction(correction: np.ndarray, scale: float) -> np.ndarray:
    """``scale · clip(correction, −1, 1) · COMMAND_SCALE``: the (v [m/s], ω [rad/s]) a command-level residual adds."""
    return scale * np.clip(np.asarray(correction, dtype=float), -1.0, 1.0) * np.asarray(COMMAND_SCALE)


def set_command(base: object, robots: list[int], n: int, correction: np.ndarray, scale: float) -> None:
    """Give the formation layer ``base`` the correction of the learning ``robots`` (followers, indices ≥ 1) of ``n``."""
    values = command_correction(correction, scale)
    out = np.zeros(values.shape[:1] + (n - 1, 2))
    out[:, [r - 1 for r in robots]] = values
    base.correction = out  # type: ignore[attr-defined]
