"""A run directory written as one unit: the one writer of ``simulate``, ``compare``, ``reproduce``.

``with RunDirectory(out) as stage:`` takes a lock beside ``out``, creates an empty
staging directory beside it, and yields its path; the caller writes the run there
(:func:`save_run`, :func:`save_compare`, figures). On a clean exit the staging directory
replaces ``out`` in one step, so a reader sees the old run or the new one, never a mix:

1. The lock ``.NAME.lock`` (``flock``) is taken first; a second writer of the same
   ``out`` is refused at once with a one-line error (it would otherwise finish with one
   run's trace and the other's metrics). Staging directories that a killed writer left
   (``.NAME.*.part``) are removed under the lock.
2. The new run is written in ``.NAME.PID.XXXX.part`` beside ``out`` (the same file system,
   so renames are atomic).
3. Commit: with SIGINT and SIGTERM held back, ``renameat2(RENAME_EXCHANGE)`` swaps the two
   directories atomically (Linux); elsewhere, ``out`` is renamed aside and the staging
   directory renamed into place (a reader may then see no ``out`` for an instant, never
   a mix). The old run is deleted.
4. On any exception, SIGINT or SIGTERM included, the staging directory is deleted and
   ``out`` is left as it was.

A directory is replaced only if it is a run directory (it holds :data:`MARKER`, or
``trace.npz``/``compare.json``/``report.md`` from before the marker) or is empty: ``--out
~`` must not delete a home directory.
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import errno
import fcntl
import os
import shutil
import tempfile
from pathlib import Path

from slfm_mujoco.errors import SlfmError, signals_held
from slfm_mujoco.sim.trace import METRICS_FILE, TRACE_FILE, write_json

MARKER = ".slfm-run"
"""File that marks a directory as written by :class:`RunDirectory`."""

RUN_FILES = (MARKER, TRACE_FILE, "compare.json", "report.md")
"""Any of these in a directory makes it a run directory (replaceable)."""
STUDY_STATE = ("study.json", "tune.db")
"""The state of a :class:`StudyDirectory` (a Monte Carlo study, a tuning database): a
:class:`RunDirectory` never replaces a directory that holds one."""

_RENAME_EXCHANGE = 2
_AT_FDCWD = -100


def check_out(out: str | Path) -> Path:
    """``out`` as a Path, or a one-line error if it cannot be a run directory."""
    if not isinstance(out, str | Path) or not str(out).strip():
        raise SlfmError(f"--out must be a directory path, got {str(out)!r}")
    path = Path(out).expanduser()
    if path.name in ("", ".", ".."):
        path = path.resolve()
    if path.parent == path:
        raise SlfmError(f"--out {str(out)!r} is a file system root; name a directory")
    if path.exists() and not path.is_dir():
        raise SlfmError(f"--out {str(out)!r} exists and is not a directory")
    ancestor = path.parent
    while not ancestor.exists():
        ancestor = ancestor.parent
    if not ancestor.is_dir() or not os.access(ancestor, os.W_OK | os.X_OK):
        raise SlfmError(
            f"cannot write to --out {str(out)!r}: {str(ancestor)!r} is "
            f"{'not a directory' if not ancestor.is_dir() else 'not writable'}"
        )
    if path.is_dir() and not is_replaceable(path):
        raise SlfmError(
            f"--out {str(out)!r} is a directory that holds something other than "
            f"a run (no {MARKER}); choose a new directory or empty it"
        )
    return path


def is_replaceable(path: Path) -> bool:
    """Whether the directory ``path`` is empty or a run directory."""
    try:
        return any((path / name).exists() for name in RUN_FILES) or not any(path.iterdir())
    except OSError:
        return False


class OutLock:
    """The ``flock`` on ``.NAME.lock`` beside ``out`` that its one writer holds."""

    def __init__(self, out: Path) -> None:
        self.out = out
        self.path = out.parent / f".{out.name}.lock"
        self.fd: int | None = None

    def acquire(self) -> None:
        """Take the lock, or a one-line error if another process holds it."""
        while True:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                os.close(fd)
                raise SlfmError(
                    f"another slfm run is writing --out {str(self.out)!r} (lock "
                    f"{self.path.name}); wait for it or choose another "
                    f"--out"
                ) from None
            # The holder before us may have unlinked the file it locked: lock the live one.
            try:
                same = os.path.samestat(os.fstat(fd), os.stat(self.path))
            except FileNotFoundError:
                same = False
            if same:
                self.fd = fd
                return
            os.close(fd)

    def release(self) -> None:
        """Remove the lock file and let it go (no-op if not held)."""
        if self.fd is not None:
            with contextlib.suppress(OSError):
                os.unlink(self.path)
            os.close(self.fd)
            self.fd = None


class RunDirectory:
    """Context manager: yields a staging directory, which replaces ``out`` on success."""

    def __init__(self, out: str | Path) -> None:
        self.out = check_out(out)
        self.stage: Path | None = None
        for name in STUDY_STATE:
            if (self.out / name).exists():
                raise SlfmError(
                    f"--out {str(out)!r} holds a study ({name}) that this run "
                    f"would replace; choose another --out"
                )
        self._lock = OutLock(self.out)

    @property
    def staging(self) -> Path:
        """The staging directory of the open run directory."""
        if self.stage is None:
            raise SlfmError(f"--out {str(self.out)!r} is not open for writing")
        return self.stage

    def final(self, path: str | Path) -> Path:
        """Where ``path`` inside the staging directory will be once committed."""
        return self.out / Path(path).relative_to(self.staging)

    def __enter__(self) -> Path:
        try:
            with signals_held():
                self._open()
            return self.staging
        except OSError as exc:
            self._cleanup()
            raise SlfmError(
                f"cannot write to --out {str(self.out)!r}: {exc.strerror or exc}"
            ) from None
        except BaseException:
            self._cleanup()
            raise

    def _open(self) -> None:
        """Lock, remove stale staging directories, create the (marked) staging directory."""
        self.out.parent.mkdir(parents=True, exist_ok=True)
        self._lock.acquire()
        for stale in self.out.parent.glob(f".{self.out.name}.*.part"):
            shutil.rmtree(stale, ignore_errors=True)
        self.stage = Path(
            tempfile.mkdtemp(
                prefix=f".{self.out.name}.{os.getpid()}.", suffix=".part", dir=self.out.parent
            )
        )
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(self.stage, 0o777 & ~umask)  # mkdtemp makes 0700; runs are ordinary
        (self.stage / MARKER).write_text("written by slfm as one unit (sim/run_dir.py)\n")

    def __del__(self) -> None:
        # Last resort: an interrupt at the very entry of __exit__ skips it; the lock and the
        # staging directory then go with this object.
        lock = getattr(self, "_lock", None)
        if (lock is not None and lock.fd is not None) or getattr(self, "stage", None):
            with contextlib.suppress(Exception):
                self._remove_stage_and_unlock()

    def __exit__(self, exc_type, exc, tb) -> None:
        with signals_held():
            stage = str(self.stage)
            try:
                if exc_type is None:
                    self._commit()
            finally:
                self._cleanup()
        if isinstance(exc, SlfmError) and stage in str(exc):  # name the file the user asked for
            raise SlfmError(str(exc).replace(stage, str(self.out))) from None

    def _commit(self) -> None:
        if not self.out.exists():
            try:
                os.rename(self.staging, self.out)
                return
            except OSError as exc:
                if exc.errno not in (errno.EEXIST, errno.ENOTEMPTY):
                    raise SlfmError(
                        f"cannot write to --out {str(self.out)!r}: {exc.strerror}"
                    ) from None
        if not (self.out.is_dir() and is_replaceable(self.out)):
            raise SlfmError(
                f"--out {str(self.out)!r} changed while the run was written; the run was not saved"
            )
        try:
            if not _exchange(self.staging, self.out):
                aside = Path(
                    tempfile.mkdtemp(
                        prefix=f".{self.out.name}.{os.getpid()}.",
                        suffix=".part",
                        dir=self.out.parent,
                    )
                )
                os.rename(self.out, aside / "old")
                os.rename(self.staging, self.out)
                self.stage = aside
        except OSError as exc:
            raise SlfmError(f"cannot write to --out {str(self.out)!r}: {exc.strerror}") from None
        # self.stage now holds the old run; _cleanup deletes it.

    def _cleanup(self) -> None:
        with signals_held():
            self._remove_stage_and_unlock()

    def _remove_stage_and_unlock(self) -> None:
        if self.stage is not None:
            shutil.rmtree(self.stage, ignore_errors=True)
            self.stage = None
        self._lock.release()


class StudyDirectory:
    """Context manager for a directory that a long job writes in place, file by file.

    For ``montecarlo`` and ``tune``, whose state (finished blocks, the trial database) must
    outlive a killed process, so the directory cannot be staged and swapped at the end.
    ``with StudyDirectory(out, STATE) as root:`` takes the lock beside ``out`` (as
    :class:`RunDirectory`), creates ``out`` with its :data:`MARKER` and yields it; each
    file is then written atomically on its own. A run directory without ``STATE`` (a
    finished run of another kind) is emptied first, as :class:`RunDirectory` would replace
    it. If the block fails before :meth:`keep` is called, a directory it created is removed.
    """

    def __init__(self, out: str | Path, state: str) -> None:
        self.out = check_out(out)
        self.state = state
        self._lock = OutLock(self.out)
        self._created = False
        self._kept = False

    def keep(self) -> None:
        """From now on the directory holds work worth keeping, even if the job fails."""
        self._kept = True

    def __enter__(self) -> Path:
        try:
            with signals_held():
                self.out.parent.mkdir(parents=True, exist_ok=True)
                self._lock.acquire()
                if self.out.is_dir() and not (self.out / self.state).exists():
                    for child in self.out.iterdir():  # check_out: a run directory or empty
                        if child.is_dir() and not child.is_symlink():
                            shutil.rmtree(child)
                        else:
                            child.unlink()
                self._created = not self.out.exists()
                self.out.mkdir(exist_ok=True)
                (self.out / MARKER).write_text(
                    "written by slfm, a file at a time (sim/run_dir.py StudyDirectory)\n"
                )
            return self.out
        except OSError as exc:
            self._lock.release()
            raise SlfmError(
                f"cannot write to --out {str(self.out)!r}: {exc.strerror or exc}"
            ) from None
        except BaseException:
            self._lock.release()
            raise

    def __exit__(self, exc_type, exc, tb) -> None:
        with signals_held():
            if exc_type is not None and self._created and not self._kept:
                shutil.rmtree(self.out, ignore_errors=True)
            self._lock.release()


def _exchange(a: Path, b: Path) -> bool:
    """Swap two directories atomically (Linux renameat2); False where unsupported."""
    libc_name = ctypes.util.find_library("c")
    libc = ctypes.CDLL(libc_name, use_errno=True) if libc_name else None
    fn = getattr(libc, "renameat2", None)
    if fn is None:
        return False
    rc = fn(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE)
    if rc == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.EINVAL, errno.ENOSYS, errno.ENOTSUP):
        return False
    raise OSError(err, os.strerror(err))


def save_run(run_dir: str | Path, result, full_trace: bool = False) -> dict:
    """Write a RunResult's ``trace.npz`` and ``metrics.json`` in ``run_dir``.

    ``run_dir`` is a staging directory of :class:`RunDirectory` or a folder inside one.
    The metrics are the run's own, computed from its trace in memory; ``full_trace`` picks
    the trace's format (:mod:`slfm_mujoco.sim.trace`: compact by default), which moves none.

    Returns:
        The metrics written.
    """
    run_dir = Path(run_dir)
    result.trace.save(run_dir, full=full_trace)
    write_json(run_dir / METRICS_FILE, result.metrics)
    return result.metrics


def write_run(out: str | Path, result, full_trace: bool = False) -> dict:
    """:func:`save_run` into ``out`` as one unit (:class:`RunDirectory`); the metrics."""
    with RunDirectory(out) as stage:
        return save_run(stage, result, full_trace)


__all__ = [
    "MARKER",
    "OutLock",
    "RunDirectory",
    "StudyDirectory",
    "check_out",
    "save_run",
    "write_run",
]
