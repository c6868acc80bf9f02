"""The processes of a test, read from /proc (tests only; Linux).

The test session is made a *child subreaper* (``prctl(PR_SET_CHILD_SUBREAPER)``, set by
tests/conftest.py), so an orphan of any process the tests start is re-parented to the
session instead of to init: :func:`stray_children` then lists every survivor, and a
survivor that ended is a zombie of the session, reaped by :func:`reap`.
"""

from __future__ import annotations

import contextlib
import ctypes
import multiprocessing.resource_tracker
import os
import signal
import time
from pathlib import Path

_PR_SET_CHILD_SUBREAPER = 36


def become_subreaper() -> bool:
    """Make this process the reaper of its orphaned descendants; False where unsupported."""
    try:
        return ctypes.CDLL(None).prctl(_PR_SET_CHILD_SUBREAPER, 1, 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False


def _stat(pid: int) -> tuple[str, int] | None:
    """(state letter, ppid) of ``pid``, or None if it is gone."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    fields = text[text.rindex(")") + 2 :].split()
    return fields[0], int(fields[1])


def alive(pid: int) -> bool:
    """Whether ``pid`` runs (a zombie has ended)."""
    stat = _stat(pid)
    return stat is not None and stat[0] not in "ZX"


def children(pid: int) -> list[int]:
    """The live processes whose parent is ``pid``."""
    found = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            stat = _stat(int(entry))
            if stat is not None and stat[1] == pid and stat[0] not in "ZX":
                found.append(int(entry))
    return found


def descendants(pid: int) -> list[int]:
    """Every live process below ``pid``."""
    found, todo = [], [pid]
    while todo:
        below = children(todo.pop())
        found += below
        todo += below
    return found


def command(pid: int) -> str:
    """The command line of ``pid`` (empty once gone)."""
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode().strip()
    except OSError:
        return ""


def handles_sigterm(pid: int) -> bool:
    """Whether ``pid`` has a SIGTERM handler installed (slfm's ``main`` has begun)."""
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return False
    caught = next(line for line in status.splitlines() if line.startswith("SigCgt:"))
    return bool(int(caught.split()[1], 16) >> (signal.SIGTERM - 1) & 1)


def reap(pids: list[int]) -> None:
    """Collect those of ``pids`` that are zombies of this process (orphans re-parented here).

    Only orphans: reaping a child that a ``Popen`` owns would make its exit code read 0.
    """
    for pid in pids:
        with contextlib.suppress(ChildProcessError, OSError):
            os.waitpid(pid, os.WNOHANG)


def own_helpers() -> set[int]:
    """This process's own long-lived helpers: the multiprocessing resource tracker."""
    pid = getattr(multiprocessing.resource_tracker._resource_tracker, "_pid", None)  # noqa: SLF001
    return {pid} if pid else set()


def stray_children() -> list[int]:
    """Live children of this process but its own helpers."""
    return [p for p in children(os.getpid()) if p not in own_helpers()]


def wait_gone(pids: list[int], timeout: float, orphans: tuple[int, ...] = ()) -> float | None:
    """Seconds until every one of ``pids`` has ended, or None if one lives after ``timeout``.

    ``orphans``: those of them to reap once ended (not this process's own ``Popen``).
    """
    began = time.monotonic()
    while True:
        reap(list(orphans))
        if not any(alive(p) for p in pids):
            return time.monotonic() - began
        if time.monotonic() - began > timeout:
            return None
        time.sleep(0.01)
