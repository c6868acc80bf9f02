"""The standard streams of the ``slfm`` process, whatever state they were handed over in.

- A closed stdin, stdout or stderr (``<&- >&-``, as some job schedulers start a job) is
  pointed at /dev/null: Python would leave ``sys.stdout`` None, and the next file opened
  would take the descriptor, so that a child process (a worker, ffmpeg) wrote into it.
- stderr carries diagnostics only (progress bars, warnings, the one error line): once a
  write to it fails (its reader left, ``2>&1 | head -1``; a full disk), it goes to
  /dev/null and the command goes on, rather than dying with its work half done.
- stdout carries the results, printed once the files are written: a reader that left
  (``| head -1``) is not an error (exit 0); any other failure (a full disk,
  ``>/dev/full``) is, in one line.
"""

from __future__ import annotations

import os
import sys
from typing import Any, TextIO


def prepare() -> None:
    """Point closed standard streams at /dev/null; make a real stderr forgiving."""
    for fd, name, mode in ((0, "stdin", "r"), (1, "stdout", "w"), (2, "stderr", "w")):
        try:
            os.fstat(fd)
            continue
        except OSError:
            pass
        _to_devnull(fd)
        if getattr(sys, name) is None:
            setattr(sys, name, open(fd, mode, closefd=False))
    if sys.stderr is sys.__stderr__ and sys.stderr is not None:
        sys.stderr = _Diagnostics(sys.stderr)


def restore() -> None:
    """Undo :func:`prepare`'s stderr wrapper (for a program that calls ``main``)."""
    if isinstance(sys.stderr, _Diagnostics):
        sys.stderr = sys.__stderr__


def drop_stdout() -> None:
    """Point stdout at /dev/null so that the interpreter's last flush does not fail again."""
    try:
        _to_devnull(sys.stdout.fileno())
    except (OSError, ValueError, AttributeError):
        pass


def _to_devnull(fd: int) -> None:
    devnull = os.open(os.devnull, os.O_RDWR)
    if devnull != fd:
        os.dup2(devnull, fd)
        os.close(devnull)


class _Diagnostics:
    """A text stream that, once a write or flush fails, sends the rest to /dev/null."""

    def __init__(self, stream: TextIO) -> None:
        self._stream = stream

    def write(self, text: str) -> int:
        try:
            return self._stream.write(text)
        except OSError:
            self._lost()
            return len(text)

    def flush(self) -> None:
        try:
            self._stream.flush()
        except OSError:
            self._lost()

    def _lost(self) -> None:
        try:
            _to_devnull(self._stream.fileno())
        except (OSError, ValueError):
            pass
        self._stream = open(os.devnull, "w")

    def __getattr__(self, name: str) -> Any:
        return getattr(self._stream, name)
