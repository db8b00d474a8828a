"""The residual rule, in one place: a learned correction added to a base controller's action.

    a = clip(a_base + β · clip(a_rl, −1, 1), −1, 1)

with a_base the base controller's normalized action, a_rl the policy's output and β the
``residual_scale`` (the largest correction, in normalized action units).  Training
(:mod:`agents.vec_env`) and evaluation (:mod:`agents.policy`) both call :func:`residual_action`,
so a residual policy is scored exactly as it was trained.
"""

from __future__ import annotations

import numpy as np


def residual_action(base: np.ndarray, correction: np.ndarray, scale: float) -> np.ndarray:
    """``clip(base + scale · clip(correction, −1, 1), −1, 1)``, elementwise on arrays ``(..., 2)``."""
    return np.clip(np.asarray(base, dtype=float) + scale * np.clip(np.asarray(correction, dtype=float), -1.0, 1.0),
                   -1.0, 1.0)
