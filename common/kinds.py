"""What the tables' ``kind`` column says a policy is: learned or model-based, in one place.

A learned policy's kind starts with ``RL`` (trained on a reward, [`policies.catalog.kind_of`][]) or ``imitation``
(trained by supervision: ``nominal-fl+dagger``, experiments/distill_oracle.py); the figures dash them, the robustness
table marks where they leave their training range, the README's headline has a column for them.  A model whose
kept checkpoint is its untrained start (step 0) is not a learned row: a residual's is exactly its base, a plain
policy's its random initialization.  Its kind says [`UNTRAINED`][] and [`is_learned`][] is False for it (the
shipped catalog does not offer such a model at all: [`policies.catalog.shipped_entries`][]).
"""

from __future__ import annotations

#: The prefixes of a learned policy's kind.
LEARNED_PREFIXES = ("RL", "imitation")

#: What the kind of a model kept at its untrained start says (``meta.json`` ``kept.timesteps`` = 0).
UNTRAINED = "untrained: kept step 0"


def is_learned(kind: str) -> bool:
    """True when ``kind`` is a learned policy's (RL or imitation) and its kept model was trained."""
    return kind.startswith(LEARNED_PREFIXES) and UNTRAINED not in kind
