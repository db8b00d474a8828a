"""What a benchmark's numbers were measured on, recorded in its results file beside them.

`describe_machine` names the machine (CPU model, cores, memory, OS, Python, platform);
`provenance` adds where the numbers came from (the command, the commit, the date);
`write_results` writes a benchmark's JSON with both, atomically.  The benchmarks import this
module as ``machine`` (they run as scripts, so ``benchmarks/`` is on ``sys.path``).

Linux is read from ``/proc/cpuinfo``, ``/proc/meminfo`` and ``/etc/os-release``; elsewhere a value that
cannot be read is ``"unknown"``, never a guess.
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

UNKNOWN = "unknown"

#: The keys of `describe_machine`, in the order they are written.
MACHINE_KEYS = ("cpu_model", "cpus", "memory_gib", "os", "python", "platform")

ROOT = Path(__file__).resolve().parents[1]


def _read(path: str) -> str:
    try:
        return Path(path).read_text(errors="replace")
    except OSError:
        return ""


def cpu_model(cpuinfo: str | None = None) -> str:
    """The CPU's model name from ``/proc/cpuinfo`` (or the text given), else the platform's processor string."""
    text = _read("/proc/cpuinfo") if cpuinfo is None else cpuinfo
    for line in text.splitlines():
        key, _, value = line.partition(":")
        if key.strip() in ("model name", "Model", "Hardware") and value.strip():
            return value.strip()
    return platform.processor() or UNKNOWN


def memory_gib(meminfo: str | None = None) -> float | str:
    """Total memory [GiB, one decimal] from ``/proc/meminfo`` (or the text given), else ``"unknown"``."""
    text = _read("/proc/meminfo") if meminfo is None else meminfo
    for line in text.splitlines():
        if line.startswith("MemTotal:"):
            fields = line.split()
            if len(fields) >= 2 and fields[1].isdigit():
                unit = fields[2].lower() if len(fields) > 2 else "kb"
                scale = {"kb": 1024, "mb": 1024**2, "gb": 1024**3}.get(unit, 1024)
                return round(int(fields[1]) * scale / 1024**3, 1)
    return UNKNOWN


def os_name() -> str:
    """The OS's pretty name (``/etc/os-release``), else ``system release`` from `platform`."""
    try:
        release = platform.freedesktop_os_release()
        name = release.get("PRETTY_NAME") or release.get("NAME")
        if name:
            return name
    except OSError:
        pass
    return f"{platform.system()} {platform.release()}".strip() or UNKNOWN


def describe_machine() -> dict[str, Any]:
    """The machine this process runs on: `MACHINE_KEYS` (``cpus`` is ``os.cpu_count()``)."""
    return {"cpu_model": cpu_model(), "cpus": os.cpu_count() or UNKNOWN, "memory_gib": memory_gib(),
            "os": os_name(), "python": platform.python_version(), "platform": platform.platform()}


def _commit() -> str:
    """The checkout's commit (``+dirty`` with uncommitted changes), or ``"unknown"`` outside a git checkout."""
    try:
        head = subprocess.run(["git", "rev-parse", "--short=12", "HEAD"], cwd=ROOT, capture_output=True,
                              text=True, timeout=10, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=ROOT,
                               capture_output=True, text=True, timeout=10, check=True).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return UNKNOWN
    return f"{head}+dirty" if dirty else head


def provenance(argv: list[str] | None = None) -> dict[str, Any]:
    """Where a run's numbers come from: ``machine`` (`describe_machine`), ``command``, ``commit``, ``date``."""
    args = sys.argv if argv is None else argv
    return {"machine": describe_machine(), "command": " ".join(["python", *args]), "commit": _commit(),
            "date": time.strftime("%Y-%m-%d")}


def write_results(path: Path, results: dict[str, Any], indent: int = 2) -> dict[str, Any]:
    """Write ``results`` with `provenance` added (its keys win) to ``path`` as JSON, atomically; returns it."""
    record = {**results, **provenance()}
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(record, indent=indent) + "\n")
    tmp.replace(path)
    return record
