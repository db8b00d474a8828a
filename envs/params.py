"""Plant parameters of one differential-drive robot (docs/model.md §2, the paper's Table 1).

Primary parameters
------------------
M  mass [kg]; d  distance from the wheel axle to the centre of mass [m];
R  wheel radius [m]; L  centre to wheel, half the axle [m]; J  inertia about the vertical axis [kg·m²].

Lumped parameters (docs/model.md §2, with ℓ = 2L the distance between the wheels)
--------------------------------------------------------------------------
X  = R (M d² + J) / (4 ℓ²),  m1 = M R / 4 + X,  m2 = M R / 4 − X,  V = M d R² / (4 ℓ²).
Only ℓ = 2L reproduces the paper's Table 1 (docs/model.md §2).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

import numpy as np
from numba.extending import register_jitable

#: Order of the primary parameters in every packed array ``(..., 5)`` of this project.
PARAM_NAMES: tuple[str, ...] = ("M", "d", "R", "L", "J")


@register_jitable
def lumped_params(M: Any, d: Any, R: Any, L: Any, J: Any) -> tuple[Any, Any, Any]:
    """Return ``(m1, m2, V)`` of docs/model.md §2 from the primary parameters.

    Works elementwise on floats and numpy arrays, and inside numba kernels (the one place
    these equations are written).  Units: m1, m2 in kg·m, V in kg·m.
    """
    ell = 2.0 * L
    X = R * (M * d * d + J) / (4.0 * ell * ell)
    m1 = M * R / 4.0 + X
    m2 = M * R / 4.0 - X
    V = M * d * R * R / (4.0 * ell * ell)
    return m1, m2, V


@dataclasses.dataclass(frozen=True)
class PlantParams:
    """Physical parameters of one robot, or of many (arrays broadcastable over robots).

    Validated on construction: every value finite and positive.
    """

    M: Any = 2.2
    """Mass [kg]."""
    d: Any = 0.04
    """Distance from the wheel axle to the centre of mass [m]."""
    R: Any = 0.03
    """Wheel radius [m]."""
    L: Any = 0.0975
    """Distance from the centre to each wheel, half the axle length [m]."""
    J: Any = 4.1e-6
    """Moment of inertia about the vertical axis [kg·m²]."""

    def __post_init__(self) -> None:
        for name in PARAM_NAMES:
            try:
                value = np.asarray(getattr(self, name), dtype=float)
            except (TypeError, ValueError, OverflowError):
                raise ValueError(f"PlantParams.{name} must be a finite number or array, got "
                                 f"{type(getattr(self, name)).__name__}") from None
            if not np.all(np.isfinite(value)):
                raise ValueError(f"PlantParams.{name} must be finite, got {getattr(self, name)!r}")
            if not np.all(value > 0):
                raise ValueError(f"PlantParams.{name} must be positive, got {getattr(self, name)!r}")

    @classmethod
    def paper_nominal(cls) -> PlantParams:
        """Table 1, nominal column: the only parameters the controllers know."""
        return cls()

    @classmethod
    def paper_variation(cls) -> PlantParams:
        """Table 1, variation column: the mass doubled (M = 4.4 kg)."""
        return cls(M=4.4)

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any], base: PlantParams | None = None) -> PlantParams:
        """Build from a mapping of primary parameters; missing keys come from ``base``.

        Unknown keys raise ``ValueError`` naming them.
        """
        unknown = sorted(set(values) - set(PARAM_NAMES))
        if unknown:
            raise ValueError(f"unknown plant parameter(s) {unknown}; expected a subset of {list(PARAM_NAMES)}")
        base = base if base is not None else cls()
        out = {}
        for k, v in values.items():
            try:
                out[k] = float(v)
            except (TypeError, ValueError):
                raise ValueError(f"plant parameter {k} must be a number, got {v!r}") from None
            except OverflowError:  # an integer of more than 308 digits
                raise ValueError(f"plant parameter {k} must be finite, got an integer of {len(str(v)):,} digits") \
                    from None
        return dataclasses.replace(base, **out)

    def as_array(self) -> np.ndarray:
        """Packed parameters shaped ``(..., 5)`` in [`PARAM_NAMES`][] order, float64."""
        return np.stack(np.broadcast_arrays(*(np.asarray(getattr(self, n), dtype=float) for n in PARAM_NAMES)), axis=-1)

    def as_dict(self) -> dict[str, float]:
        """Primary parameters as plain floats (scalar parameters only)."""
        return {n: float(getattr(self, n)) for n in PARAM_NAMES}

    @property
    def m1(self) -> Any:
        """Lumped inertia m1 = M R / 4 + X [kg·m]."""
        return lumped_params(self.M, self.d, self.R, self.L, self.J)[0]

    @property
    def m2(self) -> Any:
        """Lumped inertia m2 = M R / 4 − X [kg·m]."""
        return lumped_params(self.M, self.d, self.R, self.L, self.J)[1]

    @property
    def V(self) -> Any:
        """Coriolis coefficient V = M d R² / (4 ℓ²) [kg·m]."""
        return lumped_params(self.M, self.d, self.R, self.L, self.J)[2]
