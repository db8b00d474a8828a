"""Controllers behind one Protocol (:class:`controllers.base.Controller`) and one registry."""

from controllers.base import ControlContext, Controller
from controllers.registry import available, make

__all__ = ["ControlContext", "Controller", "available", "make"]
