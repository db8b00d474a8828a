"""Run a script and kill its process at a chosen point, the same point on any machine (tests only).

``python tests/kill_hook.py MODULE:ATTRIBUTE N SCRIPT [ARGS...]`` runs ``SCRIPT ARGS...`` in this
process as ``__main__`` after wrapping the function ``MODULE.ATTRIBUTE`` (``Class.method`` allowed): when
its ``N``-th call returns, the process ends at once with ``os._exit`` (status :data:`KILLED`), as a
SIGKILL would end it: no ``finally``, no ``atexit``, no flush.  ``--sigint`` first: instead the process
sends itself SIGINT at that moment (what Ctrl-C at a terminal sends) and goes on as its handler decides.
This is the serial counterpart of the
Ray tests' hooks (``harness.distributed.KILL_ONCE_ENV``, ``agents.sweep.KILL_ONCE_ENV``), which kill a
worker at a known point instead of after a sleep that a faster or slower machine reads differently.
"""

from __future__ import annotations

import functools
import importlib
import os
import runpy
import signal
import sys
from typing import Any

#: Exit status of a process this hook killed (128 + SIGKILL, what a shell reports for ``kill -9``).
KILLED = 137


def arm(target: str, calls: int, sigint: bool = False) -> None:
    """Wrap ``target`` ("module:Attr.attr") so that the process dies (or gets SIGINT) at its ``calls``-th return."""
    module_name, _, qualname = target.partition(":")
    *path, name = qualname.split(".")
    owner: Any = importlib.import_module(module_name)
    for part in path:
        owner = getattr(owner, part)
    original = getattr(owner, name)
    count = 0

    @functools.wraps(original)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        nonlocal count
        result = original(*args, **kwargs)
        count += 1
        if count == calls:
            if sigint:
                os.kill(os.getpid(), signal.SIGINT)  # delivered as KeyboardInterrupt at the next bytecode
                return result
            os._exit(KILLED)
        return result

    setattr(owner, name, wrapper)


if __name__ == "__main__":
    sigint = sys.argv[1:2] == ["--sigint"]
    target, calls, script, *args = sys.argv[2 if sigint else 1:]
    arm(target, int(calls), sigint)
    sys.argv = [script, *args]
    sys.path[0] = os.path.dirname(os.path.abspath(script))  # as ``python SCRIPT`` would have it
    runpy.run_path(script, run_name="__main__")
