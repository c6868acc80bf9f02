"""User-facing errors (one line, naming the parameter and the allowed range); interrupts.

The signal model (GUIDE.md "Interrupts"): :func:`handle_signals` installs one handler for
SIGINT and SIGTERM, once, and never swaps it. :func:`signals_held` only counts: while a
held block runs, the handler records a signal; otherwise it raises
:class:`KeyboardInterrupt` (SIGINT) or :class:`Terminated` (SIGTERM), and the end of the
outermost held block raises the first one recorded. While the command starts (nothing
written yet), once a signal has been raised (the process is cleaning up) and once the command
has finished (:func:`stop_at_once`), a signal outside a held block ends the process at once.
An interrupt that lands in code whose exceptions Python ignores (a weakref callback, a
``__del__``, the garbage collector's) is not lost: :func:`_on_unraisable` sends the signal
again, to be raised where the command runs.
"""

import atexit
import contextlib
import os
import signal
import sys
import threading
from collections.abc import Callable, Iterator


class SlfmError(ValueError):
    """A user mistake (bad parameter, missing file); the CLI prints it and exits 2."""


class ParameterError(SlfmError):
    """A parameter outside its allowed range."""


class Divergence(SlfmError):
    """A signal of a running computation became non-finite (NaN or inf).

    Not bad input: inside :func:`slfm_mujoco.sim.closed_loop.run_loop` it ends the run with
    status ``diverged``, a result written like any other; elsewhere it is one line.
    """


class Terminated(BaseException):
    """SIGTERM, raised in the main thread so that ``finally`` and ``with`` blocks run."""


SIGNALS = (signal.SIGINT, signal.SIGTERM)
"""The signals of the model; each ends a command with exit code 128 + its number."""
AS_SIGNALLED = -1
"""The code of :func:`stop_at_once` that ends the process with 128 + the signal's number."""


class _State:
    """The process-wide state the one handler reads (main thread only)."""

    installed = False
    """Whether :func:`handle_signals` registered :func:`_ignore_at_exit`."""
    held = 0
    """Depth of nested :func:`signals_held` blocks."""
    pending: list[int] = []
    """Signals that arrived while held, in order."""
    exit_code: int | None = None
    """Where a signal outside a held block ends the process at once, with this code
    (:data:`AS_SIGNALLED`: 128 + the signal's number); None where it raises."""
    last_words: list[Callable[[], None]] = []
    """Called just before a signal ends the process at once (:func:`before_ending_at_once`)."""
    redeliver: int | None = None
    """An interrupt to raise again when the alarm of :func:`_on_unraisable` rings."""


def delivered_signal() -> int | None:
    """The signal whose exception the handler raised in this command, if one was raised.

    The CLI reports an error that surfaces after it (a library's cleanup failing on the way
    out, e.g. numba interrupted while compiling) as that interrupt, not as a bug.
    """
    if _State.redeliver is not None:  # raised, ignored, and about to be raised again
        return _State.redeliver
    code = _State.exit_code
    return code - 128 if code is not None and code - 128 in SIGNALS else None


def handle_signals(at_once: int | None = None) -> None:
    """Install the handler of SIGINT and SIGTERM (once; no-op outside the main thread).

    Called by the CLI's ``main`` and by a program that embeds slfm and wants its writes held
    whole: :func:`signals_held` holds back only the signals that this handler receives.
    Resets the state of a previous command run in this process; ``at_once``: as
    :func:`stop_at_once`, set before the handler is (no moment where a signal raises).
    """
    if threading.current_thread() is not threading.main_thread():
        return
    _State.held, _State.pending, _State.exit_code = 0, [], at_once
    for signum in SIGNALS:
        if signal.getsignal(signum) is not _on_signal:
            signal.signal(signum, _on_signal)
    if not _State.installed:
        atexit.register(_ignore_at_exit)
        _State.installed = True
        _previous_unraisable[0] = sys.unraisablehook
        sys.unraisablehook = _on_unraisable


REDELIVERY_SECONDS = 0.02
"""Delay of an interrupt raised again by :func:`_on_unraisable` [s]."""
_previous_unraisable = [sys.unraisablehook]
"""The hook :func:`_on_unraisable` hands every other ignored exception to."""


def _on_unraisable(unraisable: "sys.UnraisableHookArgs") -> None:
    """An ignored exception; the handler's own interrupt is delivered again, unprinted.

    Python ignores (prints and drops) an exception raised in a weakref callback, a
    ``__del__`` or the garbage collector; a KeyboardInterrupt or Terminated raised there by
    the handler would leave the command running with the signal spent. It is sent again
    (the handler back in its raising state) by an alarm (SIGALRM, no thread), so it is
    raised in the command itself once the ignoring code has returned; nothing is printed.
    Once an interrupt is on its way, other ignored exceptions (a library's ``__del__``
    failing on the state the interrupt left, seen with llvmlite) are not printed either.
    """
    exc = unraisable.exc_value
    signum = (
        signal.SIGINT
        if isinstance(exc, KeyboardInterrupt)
        else signal.SIGTERM
        if isinstance(exc, Terminated)
        else None
    )
    if signum is not None and _State.exit_code == 128 + signum:
        _State.exit_code = None
        # Raised here it would be ignored again: an alarm raises it once this hook and the
        # ignoring code have returned (if it lands in ignoring code again, this runs again).
        _State.redeliver = signum
        signal.signal(signal.SIGALRM, _on_alarm)
        signal.setitimer(signal.ITIMER_REAL, REDELIVERY_SECONDS)
        return
    if delivered_signal() is not None:
        return  # a library's destructor failing while the interrupt unwinds it: not news
    _previous_unraisable[0](unraisable)


def _on_alarm(signum: int, frame: object) -> None:
    """The alarm of :func:`_on_unraisable`: the interrupt it holds, raised (or recorded)."""
    pending, _State.redeliver = _State.redeliver, None
    if pending is not None:
        _on_signal(pending, frame)


def _cancel_redelivery() -> None:
    """Stop a pending :func:`_on_unraisable` alarm: its interrupt has been raised or is moot."""
    if _State.redeliver is not None:
        _State.redeliver = None
        signal.setitimer(signal.ITIMER_REAL, 0.0)


def _ignore_at_exit() -> None:
    """The last exit handler (registered first): the signals ignored from here on.

    The interpreter's last steps restore the default action of a signal with a Python
    handler, which would kill the process by the signal instead of its exit code.
    """
    _cancel_redelivery()
    for signum in SIGNALS:
        signal.signal(signum, signal.SIG_IGN)


def stop_at_once(code: int | None) -> None:
    """From now on a signal outside a held block ends the process at once, with ``code``.

    For the start of a command (:data:`AS_SIGNALLED`: the imports, which nothing needs to
    undo, end at once rather than raise from inside an extension module's init) and for its
    end: the interpreter's shutdown (joining library threads) is not turned into a
    traceback by a late signal, nor held up by one. None: signals raise again.
    """
    _State.exit_code = code


def before_ending_at_once(hook: Callable[[], None]) -> None:
    """Call ``hook`` just before a signal ends the process at once (no ``finally`` runs then).

    ``hook`` must be quick; what it raises is ignored (workers.py kills its processes).
    """
    _State.last_words.append(hook)


def signals_are_held() -> bool:
    """Whether a :func:`signals_held` block is running."""
    return _State.held > 0


@contextlib.contextmanager
def signals_held() -> Iterator[None]:
    """Hold SIGINT and SIGTERM back for the block; one that arrives is raised when it ends.

    Only a depth counter changes (the handler stays installed); nested blocks are one block,
    raised at the end of the outermost. Outside the main thread: no-op (Python runs signal
    handlers in the main thread).
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    _State.held += 1
    try:
        yield
    finally:
        if _State.held == 1 and _State.pending:
            signum = _State.pending[0]
            _State.held = 0
            _State.pending = []
            _deliver(signum)
        _State.held = max(_State.held - 1, 0)


def _on_signal(signum: int, frame: object) -> None:
    if _State.held > 0:
        _State.pending.append(signum)
        return
    _deliver(signum)


def _deliver(signum: int) -> None:
    """Raise the signal's exception, or end the process at once if it is on its way out."""
    code = _State.exit_code
    if code is not None:
        for hook in _State.last_words:
            with contextlib.suppress(Exception):
                hook()
    if code == AS_SIGNALLED:
        with contextlib.suppress(OSError):
            os.write(
                2, b"slfm: interrupted\n" if signum == signal.SIGINT else b"slfm: terminated\n"
            )
        os._exit(128 + signum)
    if code is not None:
        with contextlib.suppress(OSError):
            os.write(2, b"slfm: signal while ending: stopped at once\n")
        os._exit(code)
    _State.exit_code = 128 + signum
    _cancel_redelivery()
    if signum == signal.SIGINT:
        raise KeyboardInterrupt
    raise Terminated
