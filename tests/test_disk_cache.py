"""The disk cache of tables: the same numbers as computing them, keyed, atomic, forgiving."""

from __future__ import annotations

import os

import numpy as np
import pytest

from slfm_mujoco import disk_cache
from slfm_mujoco.control import reference
from slfm_mujoco.control.reference import Reference
from slfm_mujoco.fractional import exact
from slfm_mujoco.fractional.exact import caputo_sine_series

GRID = 5e-4 * np.arange(2000)
PAPER = Reference((1.0, 1.0), (1.0, 2.0))


@pytest.fixture
def cache(tmp_path, monkeypatch):
    """An empty cache folder, the memory of D^q y_d tables emptied."""
    monkeypatch.setenv(disk_cache.DIR_VARIABLE, str(tmp_path / "cache"))
    monkeypatch.delenv(disk_cache.OFF_VARIABLE, raising=False)
    monkeypatch.setattr(reference, "_CAPUTO", {})
    return tmp_path / "cache"


def _files(folder):
    return sorted(p.name for p in folder.rglob("*") if p.is_file())


def _forget(monkeypatch):
    """As a new process: nothing in memory (what is on disk stays)."""
    monkeypatch.setattr(reference, "_CAPUTO", {})


def test_a_kept_table_is_the_computed_one_bit_for_bit(cache, monkeypatch):
    want = caputo_sine_series(GRID, 0.9, PAPER.amplitudes, PAPER.frequencies)
    first = PAPER.caputo(GRID, 0.9)
    assert len(_files(cache)) == 1
    _forget(monkeypatch)
    monkeypatch.setattr(exact, "caputo_sine_series", None)  # read, not computed
    second = PAPER.caputo(GRID, 0.9)
    assert first.tobytes() == second.tobytes() == want.tobytes()


@pytest.mark.parametrize(
    "ref, q, grid",
    [
        (Reference((1.0, 1.0), (1.0, 2.0)), 0.8, GRID),  # another order
        (Reference((1.0, 0.5), (1.0, 2.0)), 0.9, GRID),  # another amplitude
        (Reference((1.0, 1.0), (1.0, 3.0)), 0.9, GRID),  # another frequency
        (Reference((1.0, 1.0), (1.0, 2.0)), 0.9, 1e-3 * np.arange(2000)),  # another period
        (Reference((1.0, 1.0), (1.0, 2.0)), 0.9, 5e-4 * np.arange(3000)),  # another length
    ],
)
def test_every_input_is_in_the_key(cache, monkeypatch, ref, q, grid):
    PAPER.caputo(GRID, 0.9)
    _forget(monkeypatch)
    got = ref.caputo(grid, q)
    assert len(_files(cache)) == 2
    want = caputo_sine_series(grid, q, ref.amplitudes, ref.frequencies)
    assert got.tobytes() == want.tobytes()


def test_the_code_version_is_in_the_key(cache, monkeypatch):
    PAPER.caputo(GRID, 0.9)
    _forget(monkeypatch)
    monkeypatch.setattr(reference, "CAPUTO_TABLE_VERSION", reference.CAPUTO_TABLE_VERSION + 1)
    PAPER.caputo(GRID, 0.9)
    assert len(_files(cache)) == 2


@pytest.mark.parametrize(
    "damage",
    [
        lambda b: b[: len(b) // 2],  # cut short
        lambda b: b"not a numpy archive",
        lambda b: b[:-200] + bytes(200),  # the archive's end zeroed
        lambda b: b[:100] + bytes([b[100] ^ 0xFF]) + b[101:],  # one flipped byte (the CRC)
        lambda b: b"",
    ],
)
def test_a_damaged_file_is_ignored_recomputed_and_replaced(cache, monkeypatch, damage):
    want = PAPER.caputo(GRID, 0.9).copy()
    (path,) = cache.rglob("*.npz")
    intact = path.read_bytes()
    path.write_bytes(damage(intact))
    _forget(monkeypatch)
    assert PAPER.caputo(GRID, 0.9).tobytes() == want.tobytes()
    assert path.read_bytes() == intact  # written again, whole


def test_a_file_of_another_key_is_ignored(cache, monkeypatch):
    PAPER.caputo(GRID, 0.9)
    (path,) = cache.rglob("*.npz")
    other = Reference((2.0, 1.0), (1.0, 2.0))
    other.caputo(GRID, 0.9)
    (other_path,) = [p for p in cache.rglob("*.npz") if p != path]
    os.replace(other_path, path)  # right name, other contents
    _forget(monkeypatch)
    want = caputo_sine_series(GRID, 0.9, PAPER.amplitudes, PAPER.frequencies)
    assert PAPER.caputo(GRID, 0.9).tobytes() == want.tobytes()


def test_an_unwritable_folder_is_no_error(tmp_path, monkeypatch):
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    monkeypatch.setenv(disk_cache.DIR_VARIABLE, str(blocker / "cache"))  # under a file
    monkeypatch.setattr(reference, "_CAPUTO", {})
    want = caputo_sine_series(GRID, 0.9, PAPER.amplitudes, PAPER.frequencies)
    assert PAPER.caputo(GRID, 0.9).tobytes() == want.tobytes()
    assert _files(tmp_path) == ["a-file"]


def test_writes_leave_no_temporary_file_and_off_means_off(cache, monkeypatch):
    PAPER.caputo(GRID, 0.9)
    assert [n.endswith(".npz") for n in _files(cache)] == [True]
    _forget(monkeypatch)
    monkeypatch.setenv(disk_cache.OFF_VARIABLE, "1")
    assert disk_cache.cache_dir() is None
    PAPER.caputo(GRID, 0.8)
    assert len(_files(cache)) == 1


def test_default_location_follows_xdg(monkeypatch, tmp_path):
    monkeypatch.delenv(disk_cache.DIR_VARIABLE, raising=False)
    monkeypatch.delenv(disk_cache.OFF_VARIABLE, raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert disk_cache.cache_dir() == tmp_path / "slfm-mujoco"
    monkeypatch.delenv("XDG_CACHE_HOME")
    assert disk_cache.cache_dir() == disk_cache.Path.home() / ".cache" / "slfm-mujoco"
