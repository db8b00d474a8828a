"""What a controller declares to the tuning protocol: its tunable options and their ranges.

A controller class sets ``search_space = {option: Range(low, high, log)}``; the protocol
([`agents.gain_tuning`][]) samples every declared option, and nothing else, in its range (log-uniform where
``log``: gains that span decades).  Undeclared options keep their class defaults.  The range's top of the
gain that sets a law's linear feedback bandwidth is the bandwidth ceiling (30 rad/s, a twentieth of the
100 Hz sampling rate in rad/s: because this plant's differential-mode input gain grows fourfold when d
halves, 4 × 30 rad/s × Δ = 1.2 stays inside the sampled loop's limit of 2); an observer's bandwidth has
its own ceiling, set by the training family's measurement delay ([`OBSERVER_CEILING`][]).
"""

from __future__ import annotations

import dataclasses
import math

#: The linear feedback bandwidth ceiling [rad/s] (module docstring): the top of every bandwidth gain's range.
BANDWIDTH_CEILING = 30.0
#: The ceiling of an observer's bandwidth [rad/s] (ADRC's ω_o, DOB's l): a one-step estimate fed back through
#: D steps of measurement delay closes z^D(z − 1) + ωΔ = 0, stable for ωΔ < 2, 1, 0.618 at D = 0, 1, 2
#: (controllers/stability.py); the training family has D up to 2, so 0.6/Δ = 60 rad/s.
OBSERVER_CEILING = 60.0


@dataclasses.dataclass(frozen=True)
class Range:
    """A tunable option's interval [low, high] in the option's own unit; ``log``: sampled log-uniformly."""

    low: float
    high: float
    log: bool = False

    def __post_init__(self) -> None:
        if not (math.isfinite(self.low) and math.isfinite(self.high) and self.low < self.high):
            raise ValueError(f"a search range needs finite low < high, got [{self.low}, {self.high}]")
        if self.log and self.low <= 0:
            raise ValueError(f"a log-uniform range needs low > 0, got {self.low}")

    def contains(self, value: float) -> bool:
        """Whether ``value`` lies in [low, high]."""
        return self.low <= value <= self.high


#: A controller's declared search space: option name -> its range.
SearchSpace = dict[str, Range]
