"""Provenance of a run: what produced it, so a metrics.json or a report can be traced back.

:func:`provenance` returns the package version, the git commit of the source tree when it
is a git checkout (``None`` for an installed wheel), the versions of Python, MuJoCo and
numpy, the command line, and the random seeds of the scenario (every ``seed`` key of its
tables; the built-in scenarios use no random numbers, so that is usually empty).
"""

from __future__ import annotations

import functools
import platform
import shlex
import subprocess
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

_COMMAND: str | None = None


def record_command(argv: Sequence[str] | str) -> None:
    """Remember the command line of this process.

    ``argv`` is ``["slfm", ARGS...]``, or one shell-quoted string (what a worker is handed).
    """
    global _COMMAND
    _COMMAND = argv if isinstance(argv, str) else shlex.join(str(a) for a in argv)


def command_line() -> str:
    """The recorded command line, else this process's ``sys.argv``, shell-quoted."""
    return _COMMAND if _COMMAND is not None else shlex.join(sys.argv)


@functools.cache
def git_commit() -> str | None:
    """Commit of the source tree this package is imported from (``+dirty`` if modified)."""
    root = Path(__file__).resolve().parents[2]
    if not (root / ".git").exists():
        return None
    try:
        sha = subprocess.run(
            ["git", "-C", str(root), "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            timeout=5,
            check=True,
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            timeout=5,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None
    return f"{sha}+dirty" if dirty else sha


@functools.cache
def _versions() -> dict[str, str]:
    import mujoco
    import numpy

    from slfm_mujoco import __version__

    return {
        "slfm_mujoco": __version__,
        "python": platform.python_version(),
        "mujoco": mujoco.__version__,
        "numpy": numpy.__version__,
    }


def seeds(tables: Mapping[str, Any]) -> dict[str, Any]:
    """Every ``seed`` key of the scenario tables, by dotted path (``rig.seed``)."""
    found: dict[str, Any] = {}
    for key, value in tables.items():
        if isinstance(value, Mapping):
            found.update({f"{key}.{k}": v for k, v in seeds(value).items()})
        elif key == "seed" or key.endswith("_seed"):
            found[key] = value
    return found


def provenance(scenario_tables: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The provenance block of a metrics.json or a report (JSON-serializable)."""
    return {
        **_versions(),
        "git_commit": git_commit(),
        "command": command_line(),
        "seeds": seeds(scenario_tables or {}),
    }


__all__ = ["command_line", "git_commit", "provenance", "record_command", "seeds"]
