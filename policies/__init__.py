"""The one policy registry: every ``--policy`` name built into a Controller (:mod:`policies.registry`).

Classical controllers (:mod:`controllers.classical`), the shipped and ``ALGO:PATH`` models
(:mod:`policies.catalog`, loaded by :mod:`agents.loading`), plug-ins and ``formation:NAME``.
"""

from policies.registry import available, make

__all__ = ["available", "make"]
