"""Where and when a benchmark ran: the machine, the date and the commit, added to every results
JSON the benchmarks write (`stamp`), so that a figure read later says what produced it."""

from __future__ import annotations

import os
import platform
import subprocess
from datetime import datetime, timezone
from pathlib import Path


def _cpu_model() -> str:
    """The CPU's model name (Linux: /proc/cpuinfo), else what `platform` knows."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _commit() -> str | None:
    """The checkout's commit (``+dirty`` where tracked files differ from it), or None outside a git
    checkout (an installed wheel)."""
    here = Path(__file__).resolve().parent

    def git(*args: str) -> str | None:
        try:
            out = subprocess.run(["git", *args], cwd=here, capture_output=True, text=True, timeout=10)
        except (OSError, subprocess.SubprocessError):
            return None
        return out.stdout.strip() if out.returncode == 0 else None

    head = git("rev-parse", "HEAD")
    if not head:
        return None
    dirty = git("status", "--porcelain", "--untracked-files=no")
    return head + ("+dirty" if dirty else "")


def provenance() -> dict:
    """``machine`` (host, platform, CPU model, CPU count, Python), ``date`` (UTC, ISO 8601) and
    ``commit`` (see `_commit`)."""
    return {
        "machine": {"host": platform.node(), "platform": platform.platform(), "processor": _cpu_model(),
                    "cpus": os.cpu_count(), "python": platform.python_version()},
        "date": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "commit": _commit(),
    }


def stamp(result: dict) -> dict:
    """`result` with `provenance`'s three fields added (replacing a bench's own ``machine``)."""
    return {**result, **provenance()}
