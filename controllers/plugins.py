"""Plug-ins under guard: the user's code is timed, kept out of the standard library, and never exits the run.

A *plug-in* is a controller this project did not write: a ``package.module:Name`` spec or an entry
point of the group ``leader_follower.controllers`` ([`policies.registry`][]).  The registry runs each
plug-in policy it builds in a worker process of its own ([`controllers.plugin_process`][]), so that

* every call into its code (importing it, building it, ``reset``, ``act``) returns within
  [`TIMEOUT_S`][] seconds or its process is killed and [`PluginTimeout`][] raised
  (``lf-evaluate --plugin-timeout``); the built-in controllers and this project's trained models are
  never timed;
* ``sys.exit``, ``os._exit`` or ``os.chdir`` in its code are the plug-in's errors or its own business
  ([`PluginError`][]), never the end of the run or a change to it;
* a name from the Python standard library (``os:system``, ``sys:exit``, ``builtins:input``,
  ``code:interact``) is refused before anything is imported or called: none of it is a controller.

This module holds what both sides share: the limit, the errors, the standard-library check and
[`build`][].  Where processes cannot be forked (Windows), plug-ins run in-process behind [`Guarded`][],
timed by a ``SIGALRM`` timer ([`deadline`][]) armed in the main thread around each call: there a plug-in
that ignores the signal, clears the timer or holds the GIL in a C loop defeats the limit, and
``os._exit`` ends the run.
"""

from __future__ import annotations

import contextlib
import functools
import signal
import sys
import threading
from collections.abc import Callable, Iterator, Sequence
from typing import Any

import numpy as np

#: Seconds one call into a plug-in may take (0: no limit).  60 s is far above a controller's step (a
#: batch of 10 000 episodes takes milliseconds in numpy) and above a first call that compiles (numba,
#: torch: seconds), yet a plug-in that hangs costs a minute, not the run.  Set by ``--plugin-timeout``.
TIMEOUT_S = 60.0


class PluginError(RuntimeError):
    """A plug-in broke its contract at run time (it called ``sys.exit``, or timed out)."""


class PluginTimeout(PluginError, TimeoutError):
    """A call into a plug-in did not return within [`TIMEOUT_S`][] seconds."""


#: The longest limit accepted [s] (a day); a longer one would overflow the timers it is given to.
MAX_TIMEOUT_S = 86_400.0


def set_timeout(seconds: float) -> None:
    """Set [`TIMEOUT_S`][] (``--plugin-timeout``); ``ValueError`` unless a number in [0, [`MAX_TIMEOUT_S`][]]."""
    global TIMEOUT_S
    if not (isinstance(seconds, (int, float)) and np.isfinite(seconds) and 0 <= seconds <= MAX_TIMEOUT_S):
        raise ValueError(f"--plugin-timeout must be a number of seconds in [0, {MAX_TIMEOUT_S:g}] (0: no limit), "
                         f"got {seconds!r}")
    TIMEOUT_S = float(seconds)


def _can_time() -> bool:
    return (hasattr(signal, "SIGALRM") and threading.current_thread() is threading.main_thread()
            and signal.getitimer(signal.ITIMER_REAL)[0] == 0)  # a running timer is someone else's (or ours, nested)


class _Expired(BaseException):
    """Raised inside the plug-in's code when its time is up.

    Not an ``Exception``, so ``except Exception`` in the plug-in does not swallow it; [`deadline`][]
    turns it into [`PluginTimeout`][] at the boundary.
    """


@contextlib.contextmanager
def deadline(what: str, seconds: float | None = None) -> Iterator[None]:
    """Run the body within ``seconds`` (default [`TIMEOUT_S`][]), else raise [`PluginTimeout`][] naming ``what``.

    ``SystemExit`` raised in the body becomes [`PluginError`][]: a plug-in does not end the run.
    """
    limit = TIMEOUT_S if seconds is None else seconds
    armed = limit > 0 and _can_time()
    inside = [False]

    def expired(signum: int, frame: Any) -> None:
        if inside[0]:
            raise _Expired

    previous: Any = None
    try:
        if armed:
            previous = signal.signal(signal.SIGALRM, expired)
            # It fires again every max(limit, 1 s) until the call returns: a plug-in that catches the first
            # one (``except BaseException``) and goes on is interrupted again.
            signal.setitimer(signal.ITIMER_REAL, limit, max(limit, 1.0))
        inside[0] = True
        yield
    except _Expired:
        raise PluginTimeout(f"{what} did not return within {limit:g} s (--plugin-timeout)") from None
    except SystemExit as err:
        raise PluginError(f"{what} called sys.exit({err.code!r})") from None
    finally:
        inside[0] = False
        if armed:
            signal.setitimer(signal.ITIMER_REAL, 0)
            signal.signal(signal.SIGALRM, previous)


def standard_library(module: str) -> bool:
    """True if ``module`` (a dotted name) belongs to the Python standard library (or is ``builtins``)."""
    return module.partition(".")[0] in sys.stdlib_module_names


def refuse_standard_library(name: str, obj: Any = None, module: str | None = None, attr: str | None = None) -> None:
    """``ValueError`` if policy ``name`` points into the standard library (``module``, or where ``obj`` is from).

    ``attr``: what in ``module`` it names (an entry point's ``os:system`` is ``os.system``, whatever its name).
    """
    if isinstance(obj, functools.partial):
        obj = obj.func
    where = module if module is not None else str(getattr(obj, "__module__", None) or "")
    if where and standard_library(where):
        label = attr or getattr(obj, "__qualname__", None) or name.partition(":")[2] or name
        raise ValueError(f"policy {name!r}: {where}.{label} is part of Python's standard library, not a controller "
                         f"(expected package.module:ClassName of your own code)")


class Guarded:
    """A plug-in controller seen through the [`controllers.base.Controller`][] Protocol, every call timed.

    ``reset`` and ``act`` run under [`deadline`][]; attributes (``name``, ``estimate``,
    ``fingerprint``, ``observes_formation``, …) are the plug-in's own, read and set through.
    """

    _own = ("policy", "label")

    def __init__(self, label: str, policy: Any) -> None:
        object.__setattr__(self, "label", label)
        object.__setattr__(self, "policy", policy)

    def __getattr__(self, attr: str) -> Any:
        if attr in Guarded._own:  # not yet set (unpickling): never recurse
            raise AttributeError(attr)
        return getattr(self.policy, attr)

    def __setattr__(self, attr: str, value: Any) -> None:
        if attr in Guarded._own:
            object.__setattr__(self, attr, value)
        else:
            setattr(self.policy, attr, value)

    def reset(self, indices: Sequence[int] | np.ndarray | None = None) -> None:
        """The plug-in's ``reset(indices)``, timed."""
        with deadline(f"policy {self.label!r}: reset()"):
            self.policy.reset(indices)

    def act(self, obs: np.ndarray, truth: np.ndarray | None = None) -> np.ndarray:
        """The plug-in's ``act(obs, truth)``, timed; what it returns is checked by the caller."""
        with deadline(f"policy {self.label!r}: act()"):
            return self.policy.act(obs, truth)  # type: ignore[no-any-return]

    def __repr__(self) -> str:
        return f"Guarded({self.label!r}, {self.policy!r})"


def build(name: str, factory: Callable[..., Any], *args: Any, **options: Any) -> Any:
    """``factory(*args, **options)`` within [`deadline`][]; what it raises is ``ValueError`` naming ``name``.

    A ``TypeError`` is read as a wrong signature (the message says which one the registry calls).
    """
    try:
        with deadline(f"policy {name!r}: building it"):
            return factory(*args, **options)
    except TypeError as err:
        raise ValueError(f"policy {name!r}: cannot build it as factory(context, **options): {err}") from None
    except Exception as err:  # noqa: BLE001 - the user's constructor failing is their one-line error
        raise ValueError(f"policy {name!r}: building it raised {type(err).__name__}: {err}") from None


#: ``lf-evaluate``'s exit status when the run finished but a plug-in's process was killed at the time limit
#: or ended during it (its episodes are scored failed, every other row is written).
EXIT_PLUGIN_STOPPED = 3


def stopped_plugins(records: Sequence[dict[str, Any]]) -> list[str]:
    """One line per policy of ``records`` whose plug-in process was killed at the limit or ended, with the count."""
    found: dict[str, list[str]] = {}
    for record in records:
        reason = str(record.get("reason") or "")
        if record.get("failed") and ("PluginTimeout:" in reason or "PluginExited:" in reason):
            found.setdefault(str(record.get("policy")), []).append(reason)
    return [f"policy {name!r}: its plug-in process was stopped ({reasons[0].split(': ', 2)[-1]}); "
            f"{len(reasons)} episode(s) scored failed" for name, reasons in found.items()]
