"""Process-wide settings of the RL side, set by the command-line tools only."""

#: Set by ``lf-evaluate --allow-unverified-models``: load model files whose sha256 is missing or differs.
ALLOW_UNVERIFIED = False
