"""The compiler of the engine's kernels: numba's ``njit``, cached, loaded when first needed.

Every compiled function of the package is decorated with :func:`njit` (numba's
``njit(cache=True, nogil=True)``; a kernel is compiled at its first call and cached on
disk, so later processes load it). ``NUMBA_DISABLE_JIT=1`` runs the very same functions as
plain Python, for debugging; ``tests/sim/test_compiled.py`` runs a scenario both ways.

Importing numba takes half a second (seconds on a loaded machine), which a command that
only checks its input, lists the scenarios or prints its help should not wait for. So
until :func:`load` runs, :func:`njit` returns a :class:`Kernel`, which holds the Python
function; :func:`load` (called by the engine's module as it is imported, or by the first
call of a kernel) imports numba, makes each kernel's dispatcher and puts it in place of its
:class:`Kernel` in every loaded module (and in the classes they define), so a compiled
function that calls another finds a dispatcher. After :func:`load`, :func:`njit` returns
dispatchers directly. Without a working numba, :func:`load` raises
:class:`~slfm_mujoco.errors.SlfmError` with the fix, which the CLI prints as one line.
"""

from __future__ import annotations

import functools
import sys
from types import ModuleType
from typing import Any

from slfm_mujoco.errors import SlfmError

_numba: ModuleType | None = None
_pending: list[Kernel] = []


class Kernel:
    """A compiled function before numba is loaded: its first call loads it (:func:`load`)."""

    def __init__(self, fn) -> None:
        functools.update_wrapper(self, fn)
        self.py_func = fn
        self.dispatcher: Any = None

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        """Call the dispatcher (numba loaded first if it is not yet)."""
        if self.dispatcher is None:
            load()
        return self.dispatcher(*args, **kwargs)


def njit(fn):
    """``numba.njit(cache=True, nogil=True)``: compiled at first call, cached on disk."""
    if _numba is not None:
        return _numba.njit(cache=True, nogil=True)(fn)
    kernel = Kernel(fn)
    _pending.append(kernel)
    return kernel


def load() -> ModuleType:
    """Import numba (once) and replace every :class:`Kernel` by its dispatcher; numba."""
    global _numba
    if _numba is not None:
        return _numba
    try:
        import numba
    except Exception as exc:  # missing, or broken (an llvmlite that does not load)  # noqa: BLE001
        raise SlfmError(
            f"the compiled engine needs numba, which failed to import ({exc}); "
            "install it with: pip install 'numba>=0.60'"
        ) from None
    _numba = numba
    for kernel in _pending:
        kernel.dispatcher = numba.njit(cache=True, nogil=True)(kernel.py_func)
    _pending.clear()
    for module in list(sys.modules.values()):
        _swap(getattr(module, "__dict__", None), getattr(module, "__name__", None))
    return numba


def _swap(namespace: dict | None, module: str | None) -> None:
    """Put each Kernel's dispatcher in its place in ``namespace`` and in its classes."""
    if not isinstance(namespace, dict):
        return
    for name, value in list(namespace.items()):
        if isinstance(value, Kernel):
            namespace[name] = value.dispatcher
        elif isinstance(value, type) and module is not None and value.__module__ == module:
            for attr, member in list(vars(value).items()):
                if isinstance(member, Kernel):
                    setattr(value, attr, member.dispatcher)
