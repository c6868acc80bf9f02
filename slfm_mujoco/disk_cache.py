"""Arrays kept on disk across processes: a table computed once per machine, not per run.

A table that costs more than the run using it (the D^q y_d table of a fractional
controller: tens of thousands of Mittag-Leffler values, :meth:`~slfm_mujoco.control.
reference.Reference.caputo`) is stored under :func:`cache_dir` by a key: the SHA-256 of
everything the values depend on (:func:`digest`), the code's version of the table among
them, so that a changed input or formula is a new file, never a stale one.

- Location: ``$SLFM_CACHE_DIR`` if set, else ``$XDG_CACHE_HOME/slfm-mujoco``, else
  ``~/.cache/slfm-mujoco``; one folder per kind of table.
- ``SLFM_NO_CACHE=1`` neither reads nor writes it (every table is computed).
- Clearing it: delete the folder (``rm -rf ~/.cache/slfm-mujoco``); nothing else refers to
  it.
- A file is written whole or not at all (a temporary file in the same folder, then
  ``os.replace``); one that cannot be read back as the expected table (truncated, not a
  NumPy archive, another key, a bad CRC, the wrong shape) is ignored and recomputed; a
  folder that cannot be created or written is not an error (the table is computed and
  not kept).
"""

from __future__ import annotations

import hashlib
import logging
import os
import tempfile
import zipfile
from collections.abc import Callable
from pathlib import Path

import numpy as np

LOG = logging.getLogger("slfm_mujoco.disk_cache")
"""Why a cache file was ignored or not written (silent unless logging is configured)."""
LOG.addHandler(logging.NullHandler())

DIR_VARIABLE = "SLFM_CACHE_DIR"
"""Environment variable naming the cache folder."""
OFF_VARIABLE = "SLFM_NO_CACHE"
"""Environment variable that turns the disk cache off when set to anything but ``""``/``0``."""


def cache_dir() -> Path | None:
    """The cache folder (created on first write), or None when the cache is off."""
    if os.environ.get(OFF_VARIABLE, "") not in ("", "0"):
        return None
    explicit = os.environ.get(DIR_VARIABLE)
    if explicit:
        return Path(explicit)
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (Path(xdg) if xdg else Path.home() / ".cache") / "slfm-mujoco"


def digest(*parts: object, arrays: tuple[np.ndarray, ...] = ()) -> str:
    """SHA-256 (hex) of ``repr(parts)`` and of each array's dtype, shape and bytes.

    ``repr`` of floats round-trips, so two keys are equal only for equal numbers.
    """
    h = hashlib.sha256(repr(parts).encode())
    for a in arrays:
        a = np.ascontiguousarray(a)
        h.update(f"{a.dtype.str}{a.shape}".encode())
        h.update(a.tobytes())
    return h.hexdigest()


Shape = tuple[int | None, ...]
"""An array's expected shape; None matches any length along that axis."""


def _fits(shape: tuple[int, ...], expected: Shape) -> bool:
    return len(shape) == len(expected) and all(
        e is None or s == e for s, e in zip(shape, expected, strict=True)
    )


def cached_array(
    kind: str, key: str, shape: Shape, compute: Callable[[], np.ndarray]
) -> np.ndarray:
    """The float64 array of ``key`` from ``<cache_dir>/<kind>/``, else ``compute()`` (kept).

    Args:
        kind: The folder of this kind of table (a plain name).
        key: :func:`digest` of everything the values depend on.
        shape: The array's shape (None: any length on that axis): a file holding another
            is ignored.
        compute: Computes the values when no valid file exists.
    """
    folder = cache_dir()
    path = None if folder is None else folder / kind / f"{key}.npz"
    if path is not None:
        found = _read(path, key, shape)
        if found is not None:
            return found
    values = np.asarray(compute(), dtype=float)
    if path is not None and _fits(values.shape, shape):
        _write(path, key, values)
    return values


def _read(path: Path, key: str, shape: Shape) -> np.ndarray | None:
    try:
        with np.load(path, allow_pickle=False) as archive:
            stored_key, values = str(archive["key"]), archive["values"]
    except FileNotFoundError:
        return None
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as exc:
        LOG.warning("ignoring cache file %s (%s)", path, exc)
        return None
    if stored_key != key or not _fits(values.shape, shape) or values.dtype != np.float64:
        LOG.warning("ignoring cache file %s (another key, shape or type)", path)
        return None
    return values


def _write(path: Path, key: str, values: np.ndarray) -> None:
    tmp = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem[:16]}-", suffix=".tmp")
        with os.fdopen(fd, "wb") as f:
            np.savez(f, key=np.array(key), values=values)
        os.replace(tmp, path)
        tmp = None
    except OSError as exc:
        LOG.warning("not keeping %s (%s)", path, exc)
    finally:
        if tmp is not None:
            try:
                os.unlink(tmp)
            except OSError:
                pass
