"""The one policy registry: every ``--policy`` name built into a Controller ([`policies.registry`][]).

Classical controllers ([`controllers.classical`][]), the shipped and ``ALGO:PATH`` models
([`policies.catalog`][], loaded by [`agents.loading`][]), plug-ins and ``formation:NAME``.
"""

from policies.registry import available, make

__all__ = ["available", "make"]
