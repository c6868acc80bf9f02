"""The compiler of the engine's kernels: numba's ``njit``, cached, or a one-line error.

Every compiled function of the package is decorated with :func:`njit` (numba's
``njit(cache=True, nogil=True)``; a kernel is compiled at its first call and cached on
disk, so later processes load it). ``NUMBA_DISABLE_JIT=1`` runs the very same functions as
plain Python, for debugging; ``tests/sim/test_compiled.py`` runs a scenario both ways.
Without a working numba, importing the package raises :class:`~slfm_mujoco.errors.SlfmError`
with the fix, which the CLI prints as one line.
"""

from __future__ import annotations

from slfm_mujoco.errors import SlfmError

try:
    import numba
except Exception as exc:  # missing, or broken (an llvmlite that does not load)  # noqa: BLE001
    raise SlfmError(
        f"the compiled engine needs numba, which failed to import ({exc}); "
        "install it with: pip install 'numba>=0.60'"
    ) from None


def njit(fn):
    """``numba.njit(cache=True, nogil=True)``: compiled at first call, cached on disk."""
    return numba.njit(cache=True, nogil=True)(fn)
