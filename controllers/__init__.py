"""Controllers behind one Protocol ([`controllers.base.Controller`][]) and their name table.

``controllers.make`` builds the classical controllers ([`controllers.classical`][]); every policy name,
learned ones and plug-ins included, is built by [`policies.make`][policies.registry.make].
"""

from controllers.base import ControlContext, Controller
from controllers.classical import available, make

__all__ = ["ControlContext", "Controller", "available", "make"]
