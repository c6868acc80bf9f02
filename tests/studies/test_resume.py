"""Studies that survive (issue 23): a killed Monte Carlo study resumes to the same bytes.

Every test compares a study that was interrupted (SIGKILL of the process at a random block,
a full disk, a corrupted block file, lost Dask workers) and then resumed with the files of
one that ran straight through: ``samples.csv`` and ``summary.json`` must be byte-identical,
and the resumed run must compute only the blocks that were missing.
"""

from __future__ import annotations

import errno
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from slfm_mujoco.cli import main
from slfm_mujoco.studies import montecarlo
from slfm_mujoco.studies.montecarlo import Study, Vary, rows_to_csv, run_study, summarize
from slfm_mujoco.studies.study_store import BLOCKS_DIR, STUDY_FILE, StudyStore

ARGS = [
    "montecarlo",
    "--plant",
    "integer",
    "--samples",
    "12",
    "--block",
    "1",
    "--seed",
    "5",
    "--set",
    "simulation.t_end=0.05",
    "--vary",
    "plant.k_s=normal(1,0.1)",
    "--vary",
    "proposed.c=uniform(0.8,1.2)",
    "--quiet",
]
"""12 blocks of one sample, 50 control steps each (about 0.05 s a block)."""
BLOCKS = 12
_CLI = "import sys; from slfm_mujoco.cli import main; sys.exit(main(sys.argv[1:]))"


def _files(out: Path) -> tuple[bytes, bytes]:
    return (out / "samples.csv").read_bytes(), (out / "summary.json").read_bytes()


@pytest.fixture(scope="module")
def straight_dir(tmp_path_factory) -> Path:
    """The study run without interruption, one worker."""
    out = tmp_path_factory.mktemp("straight") / "mc"
    assert main([*ARGS, "--workers", "1", "--out", str(out)]) == 0
    assert not (out / BLOCKS_DIR).exists()  # removed once the study is complete
    return out


@pytest.fixture(scope="module")
def straight(straight_dir) -> tuple[bytes, bytes]:
    """samples.csv and summary.json of the study run without interruption."""
    return _files(straight_dir)


def _block_files(out: Path) -> list[str]:
    blocks = out / BLOCKS_DIR
    return sorted(p.name for p in blocks.glob("*.csv")) if blocks.is_dir() else []


def _kill_at_block(out: Path, at: int, sig: int, workers: int = 2) -> list[str]:
    """Start the study in a process, send ``sig`` once ``at`` blocks are written."""
    proc = subprocess.Popen(
        [sys.executable, "-c", _CLI, *ARGS, "--workers", str(workers), "--out", str(out)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + 120
    try:
        while len(_block_files(out)) < at:
            assert proc.poll() is None, f"the study ended before block {at}: {proc.stderr.read()}"
            assert time.monotonic() < deadline, "no blocks written in 120 s"
            time.sleep(0.005)
        proc.send_signal(sig)
        proc.wait(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    return _block_files(out)


def _interrupt_at_block(out: Path, at: int, monkeypatch) -> list[str]:
    """Run the study in this process, interrupted (Ctrl-C) as block ``at`` begins."""
    real = montecarlo.run_block

    def interrupted(study, k):
        if k == at:
            raise KeyboardInterrupt
        return real(study, k)

    monkeypatch.setattr(montecarlo, "run_block", interrupted)
    assert main([*ARGS, "--workers", "1", "--out", str(out)]) == 130
    monkeypatch.setattr(montecarlo, "run_block", real)
    return _block_files(out)


def _count_blocks_run(monkeypatch) -> list[int]:
    """Record every block run in this process (resumes use one local worker)."""
    ran: list[int] = []
    real = montecarlo.run_block

    def counting(study, k):
        ran.append(k)
        return real(study, k)

    monkeypatch.setattr(montecarlo, "run_block", counting)
    return ran


@pytest.mark.parametrize(
    "sig",
    [
        signal.SIGKILL,
        pytest.param(signal.SIGTERM, marks=pytest.mark.slow),
        pytest.param(signal.SIGINT, marks=pytest.mark.slow),
    ],
)
def test_a_study_killed_at_a_random_block_resumes_to_the_same_bytes(
    tmp_path, straight, monkeypatch, sig
):
    at = random.Random().randrange(1, BLOCKS - 2)
    out = tmp_path / "mc"
    kept = _kill_at_block(out, at, sig)
    assert not (out / "samples.csv").exists(), "killed, yet the study was assembled"
    assert at <= len(kept) < BLOCKS, (at, kept)
    ran = _count_blocks_run(monkeypatch)
    assert main([*ARGS, "--workers", "1", "--out", str(out)]) == 0
    assert sorted(ran) == sorted(set(range(BLOCKS)) - {int(n[:6]) for n in kept}), (
        f"killed at block {at}: the resume must run exactly the missing blocks"
    )
    assert _files(out) == straight


@pytest.mark.slow
def test_resume_flag_alone_continues_the_recorded_study(tmp_path, straight, monkeypatch):
    out = tmp_path / "mc"
    assert len(_interrupt_at_block(out, 3, monkeypatch)) == 3
    assert main(["montecarlo", "--resume", "--quiet", "--workers", "1", "--out", str(out)]) == 0
    assert _files(out) == straight


@pytest.mark.parametrize(
    "change, differs",
    [
        (["--seed", "6"], "seed 5 there, 6 here"),
        (["--samples", "13"], "samples 12 there, 13 here"),
        (["--block", "2"], "block 1 there, 2 here"),
        (["--plant", "fractional"], "plant integer there, fractional here"),
        (["--scenario", "table2-tuned"], "scenario table1-tuned there, table2-tuned here"),
        (["--vary", "plant.k_s=normal(1,0.2)"], "vary plant.k_s=normal(1, 0.1), proposed.c="),
    ],
)
def test_a_changed_command_is_refused_naming_what_differs(straight_dir, capsys, change, differs):
    out = straight_dir
    before = {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()}
    capsys.readouterr()
    argv = list(ARGS)
    flag, value = change
    if flag in argv and flag != "--vary":
        argv[argv.index(flag) + 1] = value
    else:
        argv += change
    assert main([*argv, "--workers", "1", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "holds another study" in err[0] and differs in err[0], err
    assert {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()} == before


def test_an_edited_scenario_file_is_refused(tmp_path, capsys):
    scenario = tmp_path / "s.toml"
    scenario.write_text('extends = "table1-tuned"\n[simulation]\nt_end = 0.02\n')
    argv = [
        "montecarlo",
        "--plant",
        "integer",
        "--samples",
        "2",
        "--scenario",
        str(scenario),
        "--vary",
        "plant.k_s=normal(1,0.1)",
        "--quiet",
        "--workers",
        "1",
        "--out",
        str(tmp_path / "mc"),
    ]
    assert main(argv) == 0
    scenario.write_text('extends = "table1-tuned"\n[simulation]\nt_end = 0.03\n')
    capsys.readouterr()
    assert main(argv) == 2
    assert "the scenario's content changed" in capsys.readouterr().err


def test_a_corrupted_block_is_run_again(tmp_path, straight, monkeypatch):
    out = tmp_path / "mc"
    kept = _interrupt_at_block(out, 4, monkeypatch)
    victim = out / BLOCKS_DIR / kept[1]
    text = victim.read_text()
    victim.write_text(text.replace("0.", "1.", 1) if "0." in text else text + "x")
    ran = _count_blocks_run(monkeypatch)
    with pytest.warns(UserWarning, match=f"block file {kept[1]} is corrupt"):
        assert main([*ARGS, "--workers", "1", "--out", str(out)]) == 0
    assert int(kept[1][:6]) in ran
    assert _files(out) == straight


@pytest.mark.slow
def test_a_full_disk_keeps_the_finished_blocks_for_a_resume(
    tmp_path, straight, monkeypatch, capsys
):
    out = tmp_path / "mc"
    real_replace = os.replace
    calls = {"n": 0}

    def replace(src, dst):  # the 5th block file finds the disk full
        if str(dst).startswith(str(out / BLOCKS_DIR)):
            calls["n"] += 1
            if calls["n"] == 5:
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return real_replace(src, dst)

    monkeypatch.setattr(os, "replace", replace)
    assert main([*ARGS, "--workers", "1", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "No space left on device" in err[0], err
    assert len(_block_files(out)) == 4 and not list((out / BLOCKS_DIR).glob(".*"))
    monkeypatch.setattr(os, "replace", real_replace)
    assert main([*ARGS, "--workers", "1", "--out", str(out)]) == 0
    assert _files(out) == straight


def test_the_file_summary_is_the_in_memory_summary(tmp_path):
    # samples.csv parsed back gives the rows run_study holds: the same summary, to the bit.
    study = Study(
        "table1-tuned",
        samples=4,
        seed=2,
        plant="integer",
        block=3,
        overrides=(("simulation.t_end", 0.05),),
        vary=(Vary.parse("plant.k_s=abs:uniform(-1,3)"),),
    )
    result = run_study(study, workers=1)
    store = StudyStore(tmp_path, study)
    for k, rows in montecarlo.iter_blocks(study, workers=1):
        store.write_block(k, rows)
    store.write_samples()
    assert (tmp_path / "samples.csv").read_text() == rows_to_csv(result.rows)
    assert list(store.rows()) == result.rows
    assert summarize(study, store.rows()) == result.summary
    assert (tmp_path / STUDY_FILE).is_file()


# -- lost Dask workers -------------------------------------------------------------------


@pytest.fixture
def cluster():
    distributed = pytest.importorskip("distributed")
    with (
        distributed.LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
        ) as cluster,
        distributed.Client(cluster) as client,
    ):
        yield cluster, client


def _after_first_block(monkeypatch, action) -> None:
    """Call ``action()`` once the first block file is written."""
    real = StudyStore.write_block

    def write_block(self, k, rows):
        real(self, k, rows)
        if not getattr(write_block, "done", False):
            write_block.done = True
            action()

    monkeypatch.setattr(StudyStore, "write_block", write_block)


@pytest.mark.slow
def test_a_dask_worker_killed_mid_run_costs_nothing(tmp_path, straight, monkeypatch, cluster):
    cluster, client = cluster
    pids = client.run(os.getpid)  # worker address -> process id
    victim = sorted(pids.values())[0]
    _after_first_block(monkeypatch, lambda: os.kill(victim, signal.SIGKILL))
    out = tmp_path / "mc"
    assert main([*ARGS, "--dask", cluster.scheduler_address, "--out", str(out)]) == 0
    assert victim not in client.run(os.getpid).values()  # it was really gone
    assert _files(out) == straight


@pytest.mark.slow
def test_a_dask_study_without_workers_fails_in_bounded_time_and_resumes(
    tmp_path, straight, monkeypatch, cluster, capsys
):
    cluster, client = cluster
    monkeypatch.setattr(montecarlo, "WORKERLESS_TIMEOUT", 3.0)

    def every_worker_gone():
        cluster.scale(0)  # out of the cluster's spec too, or it would start new ones
        while client.nthreads():
            time.sleep(0.05)

    _after_first_block(monkeypatch, every_worker_gone)
    out = tmp_path / "mc"
    start = time.monotonic()
    assert main([*ARGS, "--dask", cluster.scheduler_address, "--out", str(out)]) == 2
    assert time.monotonic() - start < 60
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no Dask worker has been connected for 3 s" in err[0], err
    kept = _block_files(out)
    assert 1 <= len(kept) < BLOCKS
    monkeypatch.undo()
    assert main([*ARGS, "--workers", "1", "--out", str(out)]) == 0
    assert _files(out) == straight


def test_a_study_of_an_older_column_layout_is_run_again(tmp_path, straight, monkeypatch):
    """Blocks and a samples.csv with fewer metric columns (before issue 31's start-up
    columns) are not parsed as this layout: the study runs again, with a warning, to the
    same bytes."""
    out = tmp_path / "old"
    assert main([*ARGS, "--workers", "1", "--out", str(out)]) == 0
    samples = out / "samples.csv"
    lines = samples.read_text().splitlines(keepends=True)
    samples.write_text("".join(",".join(line.split(",")[:-2]) + "\n" for line in lines))
    with pytest.warns(UserWarning, match="another column layout"):
        assert main([*ARGS, "--workers", "1", "--out", str(out)]) == 0
    assert _files(out) == straight
