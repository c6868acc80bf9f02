"""The ``slfm`` command line.

Each subcommand lives beside the code it drives and exposes ``add_subcommand(subparsers)``,
which registers its parser and sets ``func(args) -> int``. :func:`main` maps every outcome
to one line on stderr and an exit code: a user mistake
(:class:`~slfm_mujoco.errors.SlfmError`) exits 2; a failed check 1; an unexpected internal
error 1, with its type and a request to report it; SIGINT 130 and SIGTERM 143 (128 + the
signal), after the run directory being written is cleaned up
(:class:`~slfm_mujoco.sim.run_dir.RunDirectory`). argparse's own usage errors stay as
argparse prints them (exit 2).
"""

from __future__ import annotations

import argparse
import importlib
import logging
import os
import signal
import sys
import warnings
from collections.abc import Sequence

from slfm_mujoco import __version__
from slfm_mujoco.cli import streams
from slfm_mujoco.cli.mujoco_import import pin_glfw_library
from slfm_mujoco.errors import (
    AS_SIGNALLED,
    SlfmError,
    Terminated,
    delivered_signal,
    handle_signals,
    stop_at_once,
)
from slfm_mujoco.sim.provenance import record_command

SUBCOMMANDS = {
    "simulate": ("simulate", "run one controller on one plant"),
    "compare": ("compare", "run the controllers on one plant; table beside the paper's"),
    "montecarlo": ("montecarlo", "a Monte Carlo study over varied parameters"),
    "validate": ("validate", "check the MuJoCo plant against the exact model"),
    "beam-frequencies": ("frequencies", "natural frequencies of the beam plant vs N"),
    "plot": ("plot", "write the figures of saved runs as PNG; overlay several"),
    "render": ("render", "render saved runs to an MP4 or GIF video"),
    "linearize": ("linearize", "linearized plant and LQR loop in python-control"),
    "identify": ("identify", "fit plant parameters to a recording (mujoco.sysid)"),
    "reproduce": ("reproduce", "run everything; write OUT/report.md and report.html"),
    "scenarios": ("scenarios", "list the built-in scenarios with their descriptions"),
    "scenario": ("scenarios", "print a scenario with every default resolved"),
    "tune": ("tune", "tune a controller's gains (Optuna TPE, seeded)"),
    "train-rl": ("train_rl", "train the rl policy (PPO, extra rl)"),
    "study": (
        "study",
        "the findings studies (fair Table 2, steady state, order sweep, robustness, "
        "ablations), resumable",
    ),
}
"""Subcommand → (module of ``slfm_mujoco.cli`` that adds it, its line in ``slfm --help``), in
the order ``slfm --help`` lists them (a test keeps each line equal to the module's own)."""


def build_parser(argv: Sequence[str] | None = None) -> argparse.ArgumentParser:
    """The top-level parser; with ``argv``, only the subcommand it names in full.

    Every subcommand's module imports the simulator, which takes a second or more; with
    ``argv`` the others are registered by name and help line only, so ``slfm --help``,
    ``slfm --version`` and a mistyped command import none of it. Without, every one in full.
    """
    parser = argparse.ArgumentParser(
        prog="slfm",
        description="Simulation and fractional-order adaptive control of a single-link "
        "flexible manipulator on MuJoCo.",
    )
    parser.add_argument(
        "--version",
        action="version",
        version=f"%(prog)s {__version__}",
        help="print the version and exit",
    )
    sub = parser.add_subparsers(
        dest="command", required=True, metavar="COMMAND", help="slfm COMMAND --help for its options"
    )
    named = next((a for a in argv if not a.startswith("-")), None) if argv is not None else None
    wanted = SUBCOMMANDS[named][0] if named in SUBCOMMANDS else None
    for name, (module, line) in SUBCOMMANDS.items():
        if name in sub.choices:  # added with another of its module's subcommands
            continue
        if argv is None or module == wanted:
            importlib.import_module(f"slfm_mujoco.cli.{module}").add_subcommand(sub)
        else:
            sub.add_parser(name, help=line)
    return parser


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; return the exit code.

    0 ok, 1 a check failed or an internal error, 2 bad input, 130 SIGINT, 143 SIGTERM.
    The signal handler is installed from the first line here (:func:`handle_signals`);
    before it (the interpreter starting) the process dies of the signal with nothing
    written. When it returns, signals raise again (for a program that calls it).
    """
    code = _run(argv)
    stop_at_once(None)
    streams.restore()
    return code


def entry() -> int:
    """The ``slfm`` console script: :func:`main`, and a signal after it ends the process.

    While the interpreter shuts down (joining library threads), a late SIGINT or SIGTERM
    ends it at once with the command's exit code: it cannot turn a finished command into a
    traceback, change its exit code or hold it up.
    """
    return _run(None)


def _run(argv: Sequence[str] | None) -> int:
    """:func:`main` up to the exit code, which a signal after it keeps (:func:`stop_at_once`)."""
    # Until the imports are done (seconds on a loaded machine; nothing written yet) a signal
    # ends the command at once, where a raise could surface as an ImportError from an
    # extension's init.
    handle_signals(AS_SIGNALLED)
    streams.prepare()
    name = "slfm"
    # The package's BLAS calls are on matrices of at most a few dozen rows (expm, the
    # Riccati equations, the SOE fits), where OpenBLAS's worker threads only spin: they
    # took a core from the compiled runs of a batch. One BLAS thread, unless the user set
    # it (effective when numpy is not loaded yet, as in the console script).
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    # MuJoCo's import would start a child python (pyGLFW's version probe) that a Ctrl-C of
    # the process group makes print a traceback (cli/mujoco_import.py).
    pin_glfw_library()
    # Matplotlib's own warnings are not the user's: an unwritable HOME or MPLCONFIGDIR, which
    # it replaces with a temporary directory, would add two lines to every command's stderr.
    logging.getLogger("matplotlib").setLevel(logging.ERROR)
    try:
        try:
            parser = build_parser(sys.argv[1:] if argv is None else argv)
        except (ImportError, RuntimeError, OSError) as exc:  # e.g. MUJOCO_GL=bogus
            return _fail(
                f"slfm: error: cannot load the simulator in this environment: {_one_line(exc)}", 2
            )
        stop_at_once(None)
        args = parser.parse_args(argv)
        record_command(["slfm", *(sys.argv[1:] if argv is None else argv)])
        name = f"slfm {args.command}"
        warnings.formatwarning = lambda message, *_, **__: f"{name}: warning: {message}\n"
        code = int(args.func(args))
        sys.stdout.flush()
        stop_at_once(code)
        return code
    except SlfmError as exc:
        return _fail(f"{name}: error: {_one_line(exc)}", 2)
    except KeyboardInterrupt:
        return _fail(f"{name}: interrupted", 130)
    except Terminated:
        return _fail(f"{name}: terminated", 143)
    except BrokenPipeError:  # e.g. `slfm simulate | head`: the reader left; not an error
        streams.drop_stdout()
        stop_at_once(0)
        return 0
    except OSError as exc:  # e.g. stdout on a full disk (>/dev/full)
        streams.drop_stdout()
        return _fail(f"{name}: error: {exc.strerror or _one_line(exc)}", 2)
    except MemoryError:
        return _fail(
            f"{name}: error: out of memory (shorten simulation.t_end or raise simulation.dt)", 2
        )
    except Exception as exc:  # noqa: BLE001 - the one place that turns a bug into one line
        signum = delivered_signal()
        if signum is not None:  # a library's cleanup failed on the way out of the interrupt
            word = "interrupted" if signum == signal.SIGINT else "terminated"
            return _fail(f"{name}: {word}", 128 + signum)
        return _fail(
            f"{name}: internal error: {type(exc).__name__}: {_one_line(exc)} "
            f"(a bug; please report it with the command line)",
            1,
        )


def _fail(line: str, code: int) -> int:
    """Print ``line`` on stderr (where stderr still works); return ``code``."""
    stop_at_once(code)
    try:
        print(line, file=sys.stderr, flush=True)
    except OSError:
        pass
    return code


if __name__ == "__main__":
    sys.exit(entry())
