"""What the tables' ``kind`` column says a policy is: learned or model-based, in one place.

A learned policy's kind starts with ``RL`` (trained on a reward, :func:`policies.catalog.kind_of`) or ``imitation``
(trained by supervision: ``nominal-fl+dagger``, scripts/distill_oracle.py); the figures dash them, the robustness
table marks where they leave their training range, the README's headline has a column for them.
"""

from __future__ import annotations

#: The prefixes of a learned policy's kind.
LEARNED_PREFIXES = ("RL", "imitation")


def is_learned(kind: str) -> bool:
    """True when ``kind`` is a learned policy's (RL or imitation)."""
    return kind.startswith(LEARNED_PREFIXES)
