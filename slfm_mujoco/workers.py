"""Worker processes: a local pool whose workers leave the signals to their parent and die with it.

The one pool of ``--workers`` (Monte Carlo blocks, studies, robust tuning) and of
``reproduce``'s stages. Each worker is spawned (a forked one would inherit the ``--out``
lock and, if the parent is killed, hold it) with SIGINT and SIGTERM blocked, so a Ctrl-C
of the terminal's process group during its start raises nothing there; its initializer
ignores SIGINT (the parent handles it and stops the pool), restores SIGTERM's default
(a worker holds nothing to clean up: it writes nothing outside its parent's staging
directory), restores SIGPIPE's default (a worker whose result pipe broke has lost its
parent, who closed it on the way out: it ends silently instead of printing a
``BrokenPipeError`` traceback onto the terminal after the command ended) and asks the
kernel to SIGKILL it when its parent dies, however the parent died
(``prctl(PR_SET_PDEATHSIG)``; elsewhere than Linux, a thread that watches the parent's
pid). A pool left by an exception (an interrupt included) is killed at once,
not waited for: its running tasks could take minutes; and a signal that ends the parent at
once (errors.py) first kills every worker it started, one still starting included.
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import ctypes
import multiprocessing
import multiprocessing.context
import os
import signal
import sys
import threading
import time
import weakref
from collections.abc import Iterator

from slfm_mujoco.errors import before_ending_at_once, signals_held

_PR_SET_PDEATHSIG = 1
WATCH_PERIOD = 0.5
"""How often a worker without ``prctl`` checks that its parent lives [s]."""


_STARTED: weakref.WeakSet[_Process] = weakref.WeakSet()
"""The workers started by this process (those still referenced)."""


class _Process(multiprocessing.context.SpawnProcess):
    """A spawned process that starts with SIGINT and SIGTERM blocked (the mask is inherited)."""

    def start(self) -> None:
        old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})
        try:
            super().start()
            _STARTED.add(self)
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, old)


def _kill_started() -> None:
    """SIGKILL every started worker not yet reaped (this process is ending at once).

    One still starting has not asked to die with its parent yet.
    """
    for process in list(_STARTED):
        popen = getattr(process, "_popen", None)
        if popen is not None and popen.returncode is None:
            with contextlib.suppress(OSError):
                os.kill(popen.pid, signal.SIGKILL)


before_ending_at_once(_kill_started)


class _Context(multiprocessing.context.SpawnContext):
    Process = _Process


def _init(parent: int) -> None:
    """Worker initializer: SIGINT ignored, SIGTERM, SIGPIPE default, killed when ``parent`` dies.

    A worker shows no progress bar: tqdm's lock is made a thread lock, not its default
    multiprocessing semaphore, which a killed worker would leave for the resource tracker
    to report ("leaked semaphore objects") on the stderr of every interrupted command.
    """
    from tqdm import tqdm

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.signal(signal.SIGPIPE, signal.SIG_DFL)
    tqdm.set_lock(threading.RLock())
    if not _die_with_parent():
        threading.Thread(target=_watch, args=(parent,), daemon=True).start()
    if os.getppid() != parent:  # the parent died before the request was made
        os.kill(os.getpid(), signal.SIGKILL)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT, signal.SIGTERM})


def _die_with_parent() -> bool:
    """Ask Linux to SIGKILL this process when its parent dies; False where unsupported."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        return libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False


def _watch(parent: int) -> None:
    while os.getppid() == parent:
        time.sleep(WATCH_PERIOD)
    os.kill(os.getpid(), signal.SIGKILL)


@contextlib.contextmanager
def process_pool(workers: int) -> Iterator[concurrent.futures.ProcessPoolExecutor]:
    """A pool of ``workers`` processes; shut down when the block ends, killed if it raises."""
    pool = concurrent.futures.ProcessPoolExecutor(
        max_workers=workers, mp_context=_Context(), initializer=_init, initargs=(os.getpid(),)
    )
    try:
        yield pool
    except BaseException:
        kill(pool)
        raise
    pool.shutdown(wait=True)


def kill(pool: concurrent.futures.ProcessPoolExecutor) -> None:
    """SIGKILL every worker of ``pool`` and reap it; queued tasks are cancelled.

    Held whole (:func:`signals_held`): a second signal cannot leave a worker writing into
    a staging directory that is about to be removed.
    """
    with signals_held():
        processes = list((getattr(pool, "_processes", None) or {}).values())
        for process in processes:
            with contextlib.suppress(OSError, ValueError):
                process.kill()
        for process in processes:
            with contextlib.suppress(OSError, ValueError, AssertionError):
                process.join()
        pool.shutdown(wait=False, cancel_futures=True)
