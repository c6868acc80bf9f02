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
import sys
import warnings
from collections.abc import Sequence

from slfm_mujoco import __version__
from slfm_mujoco.cli import streams
from slfm_mujoco.errors import AS_SIGNALLED, SlfmError, Terminated, handle_signals, stop_at_once
from slfm_mujoco.sim.provenance import record_command

SUBCOMMAND_MODULES = (
    "slfm_mujoco.cli.simulate",
    "slfm_mujoco.cli.compare",
    "slfm_mujoco.cli.montecarlo",
    "slfm_mujoco.cli.validate",
    "slfm_mujoco.cli.frequencies",
    "slfm_mujoco.cli.plot",
    "slfm_mujoco.cli.render",
    "slfm_mujoco.cli.linearize",
    "slfm_mujoco.cli.identify",
    "slfm_mujoco.cli.reproduce",
    "slfm_mujoco.cli.scenarios",
    "slfm_mujoco.cli.tune",
    "slfm_mujoco.cli.train_rl",
    "slfm_mujoco.cli.study",
)
"""Modules that each add one subcommand, in the order ``slfm --help`` lists them."""


def build_parser() -> argparse.ArgumentParser:
    """The top-level parser with every subcommand registered."""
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
    for name in SUBCOMMAND_MODULES:
        importlib.import_module(name).add_subcommand(sub)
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
    # Matplotlib's own warnings are not the user's: an unwritable HOME or MPLCONFIGDIR, which
    # it replaces with a temporary directory, would add two lines to every command's stderr.
    logging.getLogger("matplotlib").setLevel(logging.ERROR)
    try:
        try:
            parser = build_parser()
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
