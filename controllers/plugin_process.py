"""Plug-ins in a process of their own: one per built plug-in policy, called over a pipe, hard-killed at the limit.

A plug-in's code ([`controllers.plugins`][]) runs in a child process forked for each plug-in policy the
registry builds, so nothing it does reaches the run:

* a call that does not return within [`controllers.plugins.TIMEOUT_S`][] seconds (a C loop holding the
  GIL, a ``SIGALRM`` ignored or its timer cleared, a sleep) gets its process killed (``SIGKILL``) and raises
  [`PluginTimeout`][controllers.plugins.PluginTimeout]; the parent only waits on the pipe, it is never interrupted;
* ``os._exit``, a crash or a signal ending the process raises [`PluginExited`][]; ``sys.exit`` and
  ``KeyboardInterrupt`` raised in its code are its errors, never the run's end;
* ``os.chdir``, changed signal handlers, environment variables or module state stay in the child.

Either way the batch's episodes are scored failed with the reason ([`evaluation.rollout`][]) and the run
goes on; a later batch builds the policy again in a fresh process.  The child imports the plug-in itself
(``load``, run there), so even its import-time code runs out of the run's process.

Protocol: the parent sends ``pickle((method, args))`` (``act``, ``reset``, ``setattr``, ``call``); the child
answers with a JSON header and raw array bytes, which the parent reads without unpickling anything of the
plug-in's.  A reply to ``act`` carries the returned value (an array, None, a number or string, else only its
type's name) and the current ``estimate``; other replies carry the plug-in's attributes of plain values too
(``name``, ``uses_ground_truth``, ``fingerprint``, its options, …), which the proxy then answers from.  A call
costs a pipe round trip (about 0.1 ms), once per control step for the whole batch.

Where ``fork`` is unavailable (Windows, macOS' default aside), [`start`][] is not used and plug-ins run
in-process under [`controllers.plugins.Guarded`][].
"""

from __future__ import annotations

import atexit
import ctypes
import functools
import json
import multiprocessing
import multiprocessing.util
import os
import pickle
import signal
import weakref
from collections.abc import Callable
from typing import Any

import numpy as np

from controllers import plugins
from controllers.plugins import PluginError, PluginTimeout

__all__ = ["MAX_REPLY_BYTES", "PluginExited", "Worker", "available", "start"]

#: Largest array a plug-in may return from one call [bytes] (a batch's actions are B × n × 2 float64: 10 000
#: episodes of 100 robots are 16 MB).
MAX_REPLY_BYTES = 512 * 2**20
#: Largest reply header [bytes] (attributes: names and short values).
_MAX_HEADER = 4 * 2**20
#: Longest text value of an attribute passed back (a plug-in's ``name``, ``fingerprint``).
_MAX_TEXT = 10_000
#: Most items of a list or map attribute passed back (its gains, limits); a tuple comes back as a list.
_MAX_ITEMS = 1_000
#: Seconds the child waits for a request before checking that the run's process is still there.
_PARENT_CHECK_S = 1.0


class PluginExited(PluginError):
    """The plug-in's process ended (``os._exit``, a crash, a signal) while it was being called."""


def available() -> bool:
    """True where plug-ins can run in a forked worker process (Linux, the BSDs, macOS)."""
    return "fork" in multiprocessing.get_all_start_methods()


# --- the child's side -------------------------------------------------------------------------------------------

def _simple(value: Any, depth: int = 0) -> bool:
    """True for a value JSON carries as it is: None, a number, a short text, or small lists and maps of them."""
    if value is None or isinstance(value, (bool, int, float)):
        return True
    if isinstance(value, str):
        return len(value) <= _MAX_TEXT
    if depth >= 4:
        return False
    if isinstance(value, (list, tuple)):
        return len(value) <= _MAX_ITEMS and all(_simple(v, depth + 1) for v in value)
    if isinstance(value, dict):
        return len(value) <= _MAX_ITEMS and all(isinstance(k, str) and _simple(v, depth + 1) for k, v in value.items())
    return False


def _encode(value: Any) -> tuple[dict[str, Any], bytes | None]:
    """(description, raw bytes or None) of a value the plug-in returned or holds."""
    if _simple(value) and not isinstance(value, (list, tuple, dict)):  # a returned list is an array below
        return {"kind": "value", "value": value}, None
    try:
        array = np.asarray(value)
    except Exception:  # noqa: BLE001 - anything the plug-in made: only its type is passed back
        return {"kind": "opaque", "type": type(value).__name__}, None
    if array.dtype.kind not in "biufc":
        return {"kind": "opaque", "type": type(value).__name__}, None
    if array.nbytes > MAX_REPLY_BYTES:
        return {"kind": "too large", "shape": list(array.shape)}, None
    array = np.ascontiguousarray(array)
    return {"kind": "array", "dtype": array.dtype.str, "shape": list(array.shape)}, array.tobytes()


def _attributes(policy: Any) -> tuple[dict[str, Any], list[str]]:
    """The plug-in's public attributes of simple values, and its public methods' names."""
    values: dict[str, Any] = {}
    methods: list[str] = []
    for name in dir(policy):
        if name.startswith("_") or name == "estimate":
            continue
        try:
            value = getattr(policy, name)
        except Exception:  # noqa: BLE001 - a property of the plug-in's that raises: not offered
            continue
        if callable(value):
            methods.append(name)
        elif _simple(value):
            values[name] = value
    return values, methods


def _reply(conn: Any, header: dict[str, Any], payloads: list[bytes]) -> None:
    header["frames"] = len(payloads)
    conn.send_bytes(json.dumps(header).encode())
    for data in payloads:
        conn.send_bytes(data)


def _described(header: dict[str, Any], payloads: list[bytes], key: str, value: Any) -> None:
    description, data = _encode(value)
    if data is not None:
        description["frame"] = len(payloads)
        payloads.append(data)
    header[key] = description


def _die_with_parent() -> None:
    """Ask Linux to kill this process when the run's process ends (``PR_SET_PDEATHSIG``); elsewhere a no-op."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, int(signal.SIGKILL))  # PR_SET_PDEATHSIG = 1
    except (OSError, AttributeError):
        pass


def _build(label: str, load: Callable[[], Any], context: Any, options: dict[str, Any]) -> Any:
    """The plug-in built in the child; ``ValueError`` with the one-line message for the run otherwise."""
    try:
        obj = load()
    except ValueError:
        raise
    except BaseException as err:  # noqa: BLE001 - the user's import failing (or exiting) is their one-line error
        raise ValueError(f"policy {label!r}: cannot load it ({type(err).__name__}: {err})") from None
    if not callable(obj):
        raise ValueError(f"policy {label!r}: {obj!r} is neither a class nor a factory")
    plugins.refuse_standard_library(label, obj)
    try:
        policy = plugins.build(label, obj, context, **options)
    except ValueError:
        raise
    except BaseException as err:  # noqa: BLE001 - KeyboardInterrupt, … raised by its constructor
        raise ValueError(f"policy {label!r}: building it raised {type(err).__name__}: {err}") from None
    missing = [m for m in ("name", "uses_ground_truth", "estimate", "reset", "act") if not hasattr(policy, m)]
    if missing:
        raise ValueError(f"policy {label!r}: {type(policy).__name__} lacks {missing} of the Controller Protocol "
                         f"(controllers/base.py)")
    return policy


def _serve(conn: Any, other_end: Any, parent: int, label: str, load: Callable[[], Any], context: Any,
           options: dict[str, Any]) -> None:
    """The child's loop: build the plug-in, then answer calls until the pipe closes or the parent is gone."""
    other_end.close()
    _die_with_parent()
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the run's to handle; it kills this process
    plugins.TIMEOUT_S = 0.0  # the parent keeps the time; no SIGALRM here
    try:
        policy = _build(label, load, context, options)
    except ValueError as err:
        _reply(conn, {"refused": str(err)}, [])
        return
    values, methods = _attributes(policy)
    header: dict[str, Any] = {"ok": True, "attributes": values, "methods": methods}
    payloads: list[bytes] = []
    _described(header, payloads, "estimate", getattr(policy, "estimate", None))
    _reply(conn, header, payloads)
    while True:
        while not conn.poll(_PARENT_CHECK_S):
            if os.getppid() != parent:
                return
        try:
            method, args = pickle.loads(conn.recv_bytes())  # noqa: S301 - the run's own request
        except (EOFError, OSError):
            return
        header, payloads = {"ok": True}, []
        try:
            if method == "act":
                result = policy.act(*args)
            elif method == "reset":
                result = policy.reset(*args)
            elif method == "setattr":
                setattr(policy, *args)
                result = None
            else:
                name, positional, keywords = args
                result = getattr(policy, name)(*positional, **keywords)
            _described(header, payloads, "result", result)
        except SystemExit as err:
            header = {"exit": repr(err.code)}
        except BaseException as err:  # noqa: BLE001 - KeyboardInterrupt too: the plug-in's error, not the run's
            header = {"raised": type(err).__name__, "message": str(err)[:_MAX_TEXT]}
        try:
            estimate = getattr(policy, "estimate", None)
        except Exception:  # noqa: BLE001 - an estimate property that raises: none
            estimate = None
        _described(header, payloads, "estimate", estimate)
        if method != "act":
            header["attributes"], header["methods"] = _attributes(policy)
        _reply(conn, header, payloads)


# --- the run's side ---------------------------------------------------------------------------------------------

_LIVE: weakref.WeakSet[Worker] = weakref.WeakSet()


def _stop(process: Any, conn: Any, owner: int) -> None:
    """Kill a worker's process and close its pipe (a finalizer: at garbage collection and at exit).

    Nothing in another process: a worker forked later holds copies of the earlier workers' objects.
    """
    if os.getpid() != owner:
        return
    try:
        conn.close()
    except OSError:
        pass
    if process.is_alive():
        process.kill()
    process.join(5.0)


def _error_type(name: str) -> type[Exception]:
    """An exception type named as the plug-in's (``RuntimeError: late boom`` reads as it was raised)."""
    import builtins

    found = getattr(builtins, name, None) if name.isidentifier() else None
    if isinstance(found, type) and issubclass(found, Exception) and not issubclass(found, (SystemExit,)):
        return found
    label = name if name.isidentifier() and len(name) <= 80 else "PluginException"
    return type(label, (PluginError,), {})


class Worker:
    """A plug-in controller running in its own process, behind the [`controllers.base.Controller`][] Protocol.

    Args:
        label: the policy's name (in every message).
        load: returns the plug-in's class or factory; called in the child.
        context: the [`ControlContext`][controllers.base.ControlContext] it is built for; options: its keyword options.

    ``reset`` and ``act`` are the plug-in's, each within [`controllers.plugins.TIMEOUT_S`][]; other public
    methods are called through; attributes of plain values (numbers, text, small lists and maps of them) and
    ``estimate`` are the plug-in's as of its last call; setting one sets it in the child.  ``ValueError`` (one
    line) when it cannot be built.
    """

    _own = ("_label", "_process", "_conn", "_attributes", "_methods", "_stopped", "_finalizer", "__weakref__")

    def __init__(self, label: str, load: Callable[[], Any], context: Any, options: dict[str, Any]) -> None:
        fork = multiprocessing.get_context("fork")
        mine, theirs = fork.Pipe(duplex=True)
        process = fork.Process(target=_serve, args=(theirs, mine, os.getpid(), label, load, context, options),
                               name=f"plug-in {label}", daemon=False)
        set_ = functools.partial(object.__setattr__, self)
        set_("_label", label)
        set_("_attributes", {"estimate": None})
        set_("_methods", [])
        set_("_stopped", "")
        set_("_process", process)
        set_("_conn", mine)
        process.start()
        theirs.close()
        set_("_finalizer", weakref.finalize(self, _stop, process, mine, os.getpid()))
        _LIVE.add(self)
        try:
            header, _ = self._answer(f"policy {label!r}: building it")
        except PluginTimeout as err:
            raise ValueError(f"policy {label!r}: building it raised PluginTimeout: {err}") from None
        except PluginError as err:
            raise ValueError(f"policy {label!r}: building it failed: {err}") from None
        if "refused" in header:
            self.close()
            raise ValueError(str(header["refused"]))

    # the pipe

    def _kill(self, why: str) -> None:
        object.__setattr__(self, "_stopped", why)
        self._finalizer()

    def _receive(self, what: str) -> bytes:
        limit = plugins.TIMEOUT_S
        if not self._conn.poll(limit if limit > 0 else None):
            self._kill(f"killed: it did not return within {limit:g} s")
            raise PluginTimeout(f"{what} did not return within {limit:g} s (--plugin-timeout); its process was "
                                f"killed")
        try:
            return self._conn.recv_bytes(MAX_REPLY_BYTES + _MAX_HEADER)  # type: ignore[no-any-return]
        except (EOFError, OSError):
            self._process.join(5.0)
            code = self._process.exitcode
            status = f"killed by signal {-code}" if isinstance(code, int) and code < 0 else f"exit status {code}"
            self._kill(f"its process ended ({status})")
            raise PluginExited(f"{what}: the plug-in's process ended ({status}); its episodes are scored "
                               f"failed") from None

    def _answer(self, what: str) -> tuple[dict[str, Any], list[bytes]]:
        try:
            header = json.loads(self._receive(what))
        except (ValueError, RecursionError):
            self._kill("its reply was unreadable")
            raise PluginError(f"{what}: the plug-in's process sent an unreadable reply") from None
        if not isinstance(header, dict):
            self._kill("its reply was unreadable")
            raise PluginError(f"{what}: the plug-in's process sent an unreadable reply")
        frames = header.get("frames", 0)
        payloads = [self._receive(what) for _ in range(frames if isinstance(frames, int) else 0)]
        if isinstance(header.get("attributes"), dict):
            self._attributes.update(header["attributes"])
        if isinstance(header.get("methods"), list):
            object.__setattr__(self, "_methods", [m for m in header["methods"] if isinstance(m, str)])
        if "estimate" in header:
            self._attributes["estimate"] = self._decode(header["estimate"], payloads, what)
        return header, payloads

    def _decode(self, description: Any, payloads: list[bytes], what: str) -> Any:
        kind = description.get("kind") if isinstance(description, dict) else None
        if kind == "value":
            return description.get("value")
        if kind == "opaque":
            return _Opaque(str(description.get("type"))[:80])
        if kind == "too large":
            raise PluginError(f"{what} returned an array of shape {description.get('shape')!r:.80}, more than "
                              f"{MAX_REPLY_BYTES:,} bytes")
        try:
            dtype = np.dtype(description["dtype"])
            shape = tuple(int(s) for s in description["shape"])
            data = payloads[int(description["frame"])]
            if dtype.kind not in "biufc" or any(s < 0 for s in shape):
                raise ValueError(dtype)
            return np.frombuffer(data, dtype=dtype).reshape(shape).copy()
        except (KeyError, TypeError, ValueError, IndexError):
            self._kill("its reply was unreadable")
            raise PluginError(f"{what}: the plug-in's process sent an unreadable array") from None

    def _call(self, method: str, args: tuple[Any, ...], what: str) -> Any:
        if self._stopped:
            raise PluginError(f"{what}: the plug-in's process was stopped earlier ({self._stopped})")
        try:
            self._conn.send_bytes(pickle.dumps((method, args), protocol=pickle.HIGHEST_PROTOCOL))
        except (OSError, ValueError):
            self._receive(what)  # says how it ended
        header, payloads = self._answer(what)
        if "exit" in header:
            raise PluginError(f"{what} called sys.exit({header['exit']})"[:400])
        if "raised" in header:
            raise _error_type(str(header["raised"]))(str(header.get("message", "")))
        return self._decode(header.get("result"), payloads, what)

    # the Controller Protocol

    def reset(self, indices: Any = None) -> None:
        """The plug-in's ``reset(indices)``, in its process, timed."""
        self._call("reset", (indices,), f"policy {self._label!r}: reset()")

    def act(self, obs: np.ndarray, truth: np.ndarray | None = None) -> Any:
        """The plug-in's ``act(obs, truth)``, in its process, timed; what it returns is checked by the caller."""
        return self._call("act", (np.asarray(obs), truth), f"policy {self._label!r}: act()")

    def close(self) -> None:
        """Stop the plug-in's process (it is stopped anyway when this object is collected, and at exit)."""
        if not self._stopped:
            self._kill("closed")

    def __getattr__(self, attr: str) -> Any:
        if attr.startswith("__") or attr in Worker._own:
            raise AttributeError(attr)
        attributes = self.__dict__.get("_attributes", {})
        if attr in attributes:
            return attributes[attr]
        if attr in self.__dict__.get("_methods", ()):
            return functools.partial(self._method, attr)
        raise AttributeError(f"policy {self.__dict__.get('_label')!r} has no attribute {attr!r}")

    def _method(self, name: str, *args: Any, **kwargs: Any) -> Any:
        return self._call("call", (name, args, kwargs), f"policy {self._label!r}: {name}()")

    def __setattr__(self, attr: str, value: Any) -> None:
        if attr in Worker._own:
            object.__setattr__(self, attr, value)
            return
        self._call("setattr", (attr, value), f"policy {self._label!r}: setting {attr}")
        self._attributes[attr] = value

    def __reduce__(self) -> Any:
        raise TypeError(f"policy {self._label!r} runs in a process of its own and cannot be pickled; build it "
                        f"where it runs (policies.make)")

    def __repr__(self) -> str:
        return f"Worker({self._label!r}, pid {self._process.pid})"


class _Opaque:
    """What a plug-in returned that is neither an array nor a plain value: only its type's name came back."""

    def __init__(self, type_name: str) -> None:
        self.type_name = type_name

    def __repr__(self) -> str:
        return f"<{self.type_name}>"


def start(label: str, load: Callable[[], Any], context: Any, options: dict[str, Any]) -> Worker:
    """Plug-in ``label`` built in a new worker process ([`Worker`][]); ``ValueError`` if it cannot be built."""
    return Worker(label, load, context, options)


def stop_all() -> None:
    """Kill every live worker's process (the run is ending)."""
    for worker in list(_LIVE):
        worker.close()


# Registered after multiprocessing's own exit handler, so run before it: that one joins every child still
# alive, and would wait forever on a plug-in that hangs and ignores SIGTERM.
atexit.register(stop_all)
