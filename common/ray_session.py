"""Ray for a block: ``with ray_session(address) as ray`` (Ray is imported here only, when asked for).

``address`` is ``local`` (a Ray started for the block and stopped after it, no dashboard), ``auto`` (the
cluster this machine is part of) or ``ray://HOST:PORT``; if Ray is already initialized in this process
(a test, a notebook) that instance is used.  A ``HOST:PORT`` or ``ray://HOST:PORT`` address is first
tried with a plain TCP connection of at most [`CONNECT_TIMEOUT_S`][] seconds, so an address where
nothing listens fails at once with one line (Ray itself retries such an address for minutes).
"""

from __future__ import annotations

import contextlib
import socket
from collections.abc import Iterator
from typing import Any

#: Seconds the reachability check of a ``HOST:PORT`` address waits for a TCP connection.
CONNECT_TIMEOUT_S = 5.0


def check_reachable(address: str, flag: str = "--ray", timeout: float = CONNECT_TIMEOUT_S) -> None:
    """``ValueError`` (one line naming ``flag``) unless ``address``, if ``[ray://]HOST:PORT``, accepts a connection.

    ``local`` and ``auto`` are left to Ray (nothing to connect to yet / found from this machine's session).
    """
    if address in ("local", "auto"):
        return
    host, sep, port = address.removeprefix("ray://").rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ValueError(f"{flag} {address}: expected local, auto, HOST:PORT or ray://HOST:PORT")
    try:
        with socket.create_connection((host.strip("[]"), int(port)), timeout=timeout):
            pass
    except OSError as err:
        raise ValueError(f"{flag} {address}: no Ray cluster answers there within {timeout:g} s "
                         f"({err.strerror or type(err).__name__})") from None


@contextlib.contextmanager
def ray_session(address: str, flag: str = "--ray") -> Iterator[Any]:
    """The ``ray`` module, initialized at ``address`` for the block (and shut down after it) unless it already was.

    A missing Ray or an unreachable cluster is a one-line ``ValueError`` naming ``flag``.
    """
    try:
        import ray
    except ImportError:
        raise ValueError(f"{flag} needs Ray: pip install -c constraints.txt -e \".[ray]\"") from None
    started = not ray.is_initialized()
    if started:
        check_reachable(address, flag)
        try:
            ray.init(address=address, include_dashboard=False, log_to_driver=False)
        except (ConnectionError, RuntimeError, ValueError) as err:
            raise ValueError(f"{flag} {address}: cannot start or reach Ray ({err})") from None
    try:
        yield ray
    finally:
        if started:
            ray.shutdown()
