"""Help text a user reads: plain text, no notes meant for the developers, defaults stated."""

import argparse
import re
import subprocess
import sys
from pathlib import Path

import pytest

from slfm_mujoco.cli import build_parser

INTERNAL = re.compile(r"`|\(issue|issue \d|EQUATIONS\.md|STYLE\.md|TODO|FIXME|:func:|:class:")
"""Markup (RST backticks, roles) and internal references that a help text must not show."""


def _subparsers(parser: argparse.ArgumentParser, prefix: str = "slfm"):
    yield prefix, parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from _subparsers(sub, f"{prefix} {name}")


COMMANDS = dict(_subparsers(build_parser()))


@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_help_has_no_markup_or_internal_notes(command):
    text = COMMANDS[command].format_help()
    assert not INTERNAL.findall(text), f"{command} --help: {INTERNAL.findall(text)}"


@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_help_states_every_default(command):
    for action in COMMANDS[command]._actions:
        if action.help in (None, argparse.SUPPRESS) or action.default in (None, False, []):
            continue
        if isinstance(
            action, argparse._HelpAction | argparse._VersionAction | argparse._SubParsersAction
        ):
            continue
        assert "default" in action.help, f"{command} {action.option_strings}: no default"


def test_compare_help_names_the_scenario_it_runs():
    parser = COMMANDS["slfm compare"]
    assert parser.get_default("scenario") == "table2-tuned"
    assert "default table2-tuned" in " ".join(parser.format_help().split())


def test_every_option_has_help():
    for command, parser in COMMANDS.items():
        for action in parser._actions:
            assert action.help, f"{command} {action.option_strings or action.dest}: no help"


def test_docs_do_not_point_outside_the_repository():
    root = Path(__file__).resolve().parents[2]
    docs = [
        root / "README.md",
        root / "models" / "README.md",
        *(root / "slfm_mujoco").rglob("*.md"),
        *(root / "slfm_mujoco").rglob("*.py"),
    ]
    for path in docs:
        found = re.findall(r"EQUATIONS\.md|STYLE\.md|shared/paper|shared/notes", path.read_text())
        assert not found, f"{path.relative_to(root)} cites {found}"


def test_the_help_lines_of_the_stubs_are_the_subcommands_own():
    """``slfm --help`` lists each subcommand by the line its module registers (no drift)."""
    from slfm_mujoco.cli import SUBCOMMANDS, build_parser

    full = build_parser()._subparsers._group_actions[0]  # noqa: SLF001
    lines = {a.dest: a.help for a in full._choices_actions}  # noqa: SLF001
    assert lines == {name: line for name, (_, line) in SUBCOMMANDS.items()}
    stubs = build_parser(["--help"])._subparsers._group_actions[0]  # noqa: SLF001
    assert list(stubs.choices) == list(full.choices)


def test_help_version_and_a_mistyped_command_import_no_simulator():
    """They are answered from the subcommand table: no mujoco, numba or controller loaded."""
    code = (
        "import sys, contextlib, io\n"
        "from slfm_mujoco.cli import main\n"
        "for argv in (['--help'], ['--version'], ['simulat']):\n"
        "    with contextlib.suppress(SystemExit), contextlib.redirect_stdout(io.StringIO()):\n"
        "        with contextlib.redirect_stderr(io.StringIO()):\n"
        "            main(argv)\n"
        "print(sorted(m for m in ('mujoco', 'numba', 'scipy', 'matplotlib',\n"
        "    'slfm_mujoco.control', 'slfm_mujoco.sim.closed_loop') if m in sys.modules))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]", out.stdout + out.stderr
