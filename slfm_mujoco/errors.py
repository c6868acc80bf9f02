"""User-facing errors (one line, naming the parameter and the allowed range); interrupts.

:func:`signals_held` holds SIGINT and SIGTERM back while a step must run whole.
"""

import contextlib
import signal
import threading
from collections.abc import Iterator


class SlfmError(ValueError):
    """A user mistake (bad parameter, missing file); the CLI prints it and exits 2."""


class ParameterError(SlfmError):
    """A parameter outside its allowed range."""


class Divergence(SlfmError):
    """A signal of a running computation became non-finite (NaN or inf).

    Not bad input: inside :func:`slfm_mujoco.sim.closed_loop.run_loop` it ends the run with
    status ``diverged``, a result written like any other; elsewhere it is one line.
    """


_held = [0]


def signals_are_held() -> bool:
    """Whether a :func:`signals_held` block is running."""
    return _held[0] > 0


@contextlib.contextmanager
def signals_held() -> Iterator[None]:
    """Hold SIGINT and SIGTERM back for the block; one that arrives is raised when it ends.

    The Python-level handlers are swapped for one that only records the signal (a signal
    mask would not do: the kernel may hand the signal to another thread, and Python runs
    its handler in the main thread whatever the mask). Outside the main thread: no-op.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    pending: list[int] = []
    old = {
        s: signal.signal(s, lambda signum, frame: pending.append(signum))
        for s in (signal.SIGINT, signal.SIGTERM)
    }
    _held[0] += 1
    try:
        yield
    finally:
        _held[0] -= 1
        for s, handler in old.items():
            signal.signal(s, handler)
        if pending:
            signal.raise_signal(pending[0])
