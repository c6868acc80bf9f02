"""Hostile-input harness (issue 10): every subcommand, hundreds of careless or hostile inputs.

Each case runs ``slfm`` through :func:`slfm_mujoco.cli.main` in this process (as the
console script does) and must end one of two ways:

- **error**: exit 2 and exactly one line on stderr, ``slfm CMD: error: ...`` (argparse's
  own usage errors, exit 2 with its usage text, also count here), and the target of
  ``--out`` not created;
- **result**: exit 0 (or 1 for a failed check of ``validate``) with what the command
  promises written (a run's ``trace.npz`` and ``metrics.json``, with its status).

Never a traceback, never an "internal error", never a hang (each case has
:data:`CASE_SECONDS`), never a ``.part`` file or lock left behind, and a case marked
*nonsense* (wrong types, non-finite numbers, unknown names, options that do not apply)
must be an error: accepting it silently is a failure. ``python tests/test_hostile.py``
runs every case and prints the counts (``python tests/test_hostile.py render``: the cases
whose name holds "render"); the default test run takes every third input case and every
other environment, ``-m slow`` all.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import shlex
import signal
import subprocess
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest

from slfm_mujoco.cli import main

CASE_SECONDS = 120
"""A case that runs longer is a hang (generous: the machine may be loaded) [s]."""

SHORT = ["--set", "simulation.t_end=0.02", "--quiet"]
"""Keeps every accepted simulate/compare run to 20 control steps."""


@dataclass
class Case:
    """One command line; ``nonsense``: it must be refused (exit 2)."""

    name: str
    argv: list[str]
    nonsense: bool = True
    files: dict[str, bytes | str] = field(default_factory=dict)
    """Files to create in the case's directory first (relative path → content)."""
    env: dict[str, str] = field(default_factory=dict)
    out: str | None = "out"
    """The case's output path (relative), checked to be absent after an error."""
    file_limit: int | None = None
    """Largest file the case may write [bytes] (``RLIMIT_FSIZE``, in a fresh process): a
    full disk, as each write past it fails with EFBIG."""
    shell: str | None = None
    """A bash line around the command, ``{slfm}`` standing for it (closed streams, a pipe
    whose reader leaves, ``ulimit -f``); the exit code is the command's."""
    expect: tuple[str, ...] = ()
    """Files a result must hold in ``out``, beyond those of a ``simulate`` run."""


# -- values -----------------------------------------------------------------------------

WRONG_TYPE = ['"abc"', '"0.5"', "true", "false", "[1, 2]", "{a = 1}", '""']
NON_FINITE = ["nan", "inf", "-inf"]
EXTREME = ["1e308", "-1e308", "1e-300", "0", "-1", "1e30"]

SCALAR_KEYS = [
    "plant.j_eq",
    "plant.b_eq",
    "plant.j_l",
    "plant.k_s",
    "plant.link_length",
    "plant.k_t",
    "plant.q",
    "model.k_s",
    "model.j_l",
    "simulation.t_end",
    "simulation.dt",
    "simulation.control_period",
    "simulation.memory_budget_gib",
    "simulation.step_budget",
    "constraints.frequency",
    "proposed.q",
    "proposed.varpi",
]
VECTOR_KEYS = {
    "initial.x0": 4,
    "constraints.mean": 4,
    "constraints.amplitude": 4,
    "disturbance.amplitudes": 4,
    "disturbance.frequencies": 4,
    "proposed.c": 4,
    "reference.amplitudes": 2,
    "reference.frequencies": 2,
}


def _set_cases() -> list[Case]:
    cases = []
    for key in SCALAR_KEYS:
        for v in WRONG_TYPE + NON_FINITE:
            cases.append(
                Case(
                    f"simulate {key}={v}",
                    [
                        "simulate",
                        "--plant",
                        "integer",
                        *SHORT,
                        "--set",
                        f"{key}={v}",
                        "--out",
                        "out",
                    ],
                )
            )
        for v in EXTREME:
            cases.append(
                Case(
                    f"simulate {key}={v}",
                    [
                        "simulate",
                        "--plant",
                        "integer",
                        *SHORT,
                        "--set",
                        f"{key}={v}",
                        "--out",
                        "out",
                    ],
                    nonsense=False,
                )
            )
    for key, n in VECTOR_KEYS.items():
        bad = [
            f"[{', '.join(['1'] * (n - 1))}]",
            f"[{', '.join(['1'] * (n + 1))}]",
            f'[{", ".join(["1"] * (n - 1))}, "a"]',
            f"[{', '.join(['1'] * (n - 1))}, true]",
            f"[{', '.join(['1'] * (n - 1))}, nan]",
            "[]",
            '"abc"',
            "[[1, 2]]",
        ]
        for v in bad:
            cases.append(
                Case(
                    f"simulate {key}={v}",
                    [
                        "simulate",
                        "--plant",
                        "integer",
                        *SHORT,
                        "--set",
                        f"{key}={v}",
                        "--out",
                        "out",
                    ],
                )
            )
        for v in ("1e308", "-1e308", "1e-300"):
            vec = f"[{', '.join([v] * n)}]"
            cases.append(
                Case(
                    f"simulate {key}={vec}",
                    [
                        "simulate",
                        "--plant",
                        "integer",
                        *SHORT,
                        "--set",
                        f"{key}={vec}",
                        "--out",
                        "out",
                    ],
                    nonsense=False,
                )
            )
    for key in (
        "simulaton.t_end",
        "plant.ks",
        "proposd.c",
        "nope",
        "plant",
        "plant.k_s.x",
        ".k_s",
        "plant.",
        "name.x",
        "paper",
    ):
        cases.append(
            Case(
                f"simulate unknown {key}",
                ["simulate", "--plant", "integer", *SHORT, "--set", f"{key}=1", "--out", "out"],
            )
        )
    for raw in ("k_s", "=1", "plant.k_s", "plant.k_s==1"):
        cases.append(
            Case(
                f"simulate --set {raw}",
                ["simulate", "--plant", "integer", *SHORT, "--set", raw, "--out", "out"],
            )
        )
    for key, v in (
        ("plant.disturbance", '"false"'),
        ("plant.disturbance", "no"),
        ("plant.disturbance", "2"),
        ("plant.disturbance", "1"),
        ("simulation.integrator", "bogus"),
        ("simulation.method", "slow"),
        ("reference.amplitudes", "[5, 5]"),
        ("reference.frequencies", "[1e4, 1]"),
        ("proposed.form", "bogus"),
        ("simulation.control_period", "0.00015"),
        ("simulation.t_end", "0.0001"),
        ("simulation.t_end", "5e4"),
        ("simulation.dt", "1e-12"),
        ("simulation.control_period", "1e308"),
        ("simulation.memory_budget_gib", "1e-9"),
    ):
        cases.append(
            Case(
                f"simulate {key}={v}",
                ["simulate", "--plant", "integer", *SHORT, "--set", f"{key}={v}", "--out", "out"],
            )
        )
    # Runs that fail are results (a diverged status in metrics.json), or refused in one line.
    for key, v in (
        ("proposed.c", "[1e308, 1e308, 1e308, 1e308]"),
        ("proposed.Lambda0", "1e300"),
        ("proposed.W0", "1e300"),
        ("plant.k_s", "1e300"),
        ("plant.j_l", "1e-300"),
        ("plant.b_eq", "1e300"),
    ):
        for plant in ("integer", "fractional"):
            cases.append(
                Case(
                    f"simulate {plant} {key}={v}",
                    ["simulate", "--plant", plant, *SHORT, "--set", f"{key}={v}", "--out", "out"],
                    nonsense=False,
                )
            )
    return cases


OUTPUT_SCALAR_KEYS = {
    # the gains of the designs on the beam's y = θ + λ x3 (BEAM.md §11-12) and, for each,
    # values outside its range: λ in [0, 1), κ >= 0, the rest > 0
    "proposed_y.lam": ("1", "2", "-0.1"),
    "proposed_y.kappa": ("-1",),
    "dsc_y.lam": ("1", "-0.5"),
    "dsc_y.kappa": ("-1",),
    "dsc_y.filter_tau": ("0", "-1"),
    "smc_y.lam": ("1.5",),
    "smc_y.kappa": ("-3",),
    "smc_y.pole": ("0",),
    "smc_y.k": ("-1",),
    "smc_y.boundary": ("0",),
    "lqr_y.lam": ("1",),
    "lqr_y.torque_weight": ("0", "-1"),
}
OUTPUT_VECTOR_KEYS = {"dsc_y.c": 2, "lqr_y.weights": 4}


def _output_cases() -> list[Case]:
    """Bad gains of proposed_y, dsc_y, smc_y, lqr_y on table1-beam, and a bad alias output."""
    cases = []
    for key, out_of_range in OUTPUT_SCALAR_KEYS.items():
        controller = key.split(".")[0]
        sim = [
            "simulate",
            "--scenario",
            "table1-beam",
            "--plant",
            "beam",
            "--segments",
            "3",
            "--controller",
            controller,
            *SHORT,
        ]
        for v in (*WRONG_TYPE, *NON_FINITE, *out_of_range):
            cases.append(
                Case(
                    f"simulate table1-beam {key}={v}", [*sim, "--set", f"{key}={v}", "--out", "out"]
                )
            )
    for key, n in OUTPUT_VECTOR_KEYS.items():
        sim = [
            "simulate",
            "--scenario",
            "table1-beam",
            "--plant",
            "beam",
            "--segments",
            "3",
            "--controller",
            key.split(".")[0],
            *SHORT,
        ]
        for v in (
            f"[{', '.join(['1'] * (n - 1))}]",
            f"[{', '.join(['1'] * (n - 1))}, 0]",
            f"[{', '.join(['1'] * (n - 1))}, -1]",
            f"[{', '.join(['1'] * (n - 1))}, nan]",
            f"[{', '.join(['1'] * (n - 1))}, true]",
            '"abc"',
            "[]",
        ):
            cases.append(
                Case(
                    f"simulate table1-beam {key}={v}", [*sim, "--set", f"{key}={v}", "--out", "out"]
                )
            )
    cases.append(
        Case(
            "simulate table1-beam proposed.output=bogus",
            [
                "simulate",
                "--scenario",
                "table1-beam",
                "--plant",
                "beam",
                *SHORT,
                "--set",
                "proposed.output=bogus",
                "--out",
                "out",
            ],
        )
    )
    return cases


def _option_cases() -> list[Case]:
    sim = ["simulate", "--plant", "integer", *SHORT]
    cases = [
        Case("simulate --out ''", [*sim, "--out", ""], out=None),
        Case("simulate --out /", [*sim, "--out", "/"], out=None),
        Case("simulate --out file", [*sim, "--out", "f.txt"], files={"f.txt": "mine"}, out=None),
        Case(
            "simulate --out foreign dir", [*sim, "--out", "d"], files={"d/notes.txt": "x"}, out=None
        ),
        Case("simulate --segments without beam", [*sim, "--segments", "5", "--out", "out"]),
        Case(
            "simulate --form with smc",
            [*sim, "--controller", "smc", "--form", "printed", "--out", "out"],
        ),
        Case(
            "simulate --form with dsc",
            [*sim, "--controller", "dsc", "--form", "corrected", "--out", "out"],
        ),
        Case(
            "simulate beam --segments 0",
            ["simulate", "--plant", "beam", *SHORT, "--segments", "0", "--out", "out"],
        ),
        Case(
            "simulate beam --segments -3",
            ["simulate", "--plant", "beam", *SHORT, "--segments", "-3", "--out", "out"],
        ),
        Case(
            "simulate beam --segments 100000",
            ["simulate", "--plant", "beam", *SHORT, "--segments", "100000", "--out", "out"],
        ),
        Case("simulate beam --segments x", ["simulate", "--plant", "beam", "--segments", "x"]),
        Case("simulate --plant nope", ["simulate", "--plant", "nope"]),
        Case("simulate --controller nope", ["simulate", "--controller", "nope"]),
        Case("simulate --scenario nope", [*sim, "--scenario", "nope", "--out", "out"]),
        Case(
            "simulate --scenario missing.toml", [*sim, "--scenario", "missing.toml", "--out", "out"]
        ),
        Case(
            "simulate --scenario dir.toml",
            [*sim, "--scenario", "dir.toml", "--out", "out"],
            files={"dir.toml/x": ""},
        ),
        Case("simulate ok integer", [*sim, "--out", "out"], nonsense=False),
        Case("simulate ok smc", [*sim, "--controller", "smc", "--out", "out"], nonsense=False),
        Case(
            "simulate ok dsc json",
            [*sim, "--controller", "dsc", "--json", "--out", "out"],
            nonsense=False,
        ),
        Case(
            "simulate ok fractional",
            ["simulate", "--plant", "fractional", *SHORT, "--out", "out"],
            nonsense=False,
        ),
        Case("simulate ok mujoco", ["simulate", *SHORT, "--out", "out"], nonsense=False),
        Case(
            "simulate ok beam",
            ["simulate", "--plant", "beam", "--segments", "3", *SHORT, "--out", "out"],
            nonsense=False,
        ),
        Case(
            "compare --segments without beam",
            ["compare", "--plant", "integer", *SHORT, "--segments", "4", "--out", "out"],
        ),
        Case("compare --out ''", ["compare", "--plant", "integer", *SHORT, "--out", ""], out=None),
        Case(
            "compare bad set",
            ["compare", "--plant", "integer", *SHORT, "--set", "dsc.c=abc", "--out", "out"],
        ),
        Case(
            "compare unknown table",
            ["compare", "--plant", "integer", *SHORT, "--set", "smcc.k=1", "--out", "out"],
        ),
        Case(
            "compare ok", ["compare", "--plant", "integer", *SHORT, "--out", "out"], nonsense=False
        ),
        Case("reproduce --out ''", ["reproduce", "--out", "", "--quick"], out=None),
        Case("reproduce --jobs 0", ["reproduce", "--out", "out", "--jobs", "0"]),
        Case("reproduce --jobs -2", ["reproduce", "--out", "out", "--jobs", "-2"]),
        Case("reproduce --jobs 10000", ["reproduce", "--out", "out", "--jobs", "10000"]),
        Case("reproduce bad set", ["reproduce", "--out", "out", "--set", "plant.k_s=abc"]),
        Case("reproduce unknown set", ["reproduce", "--out", "out", "--set", "simulaton.dt=1"]),
        Case("reproduce nan set", ["reproduce", "--out", "out", "--set", "simulation.t_end=nan"]),
        Case(
            "reproduce huge set", ["reproduce", "--out", "out", "--set", "simulation.t_end=1e308"]
        ),
        Case(
            "reproduce --out file", ["reproduce", "--out", "f.txt"], files={"f.txt": "x"}, out=None
        ),
        Case("no command", [], out=None),
        Case("bogus command", ["bogus"], out=None),
    ]
    for value in ("1e9", "1e-10", "0", "-1", "nan", "inf", "abc", "1e308"):
        cases.append(
            Case(f"validate --duration {value}", ["validate", "--duration", value], out=None)
        )
    for value in ("10", "1e-12", "0", "-1", "nan", "inf", "abc", "1e308"):
        cases.append(
            Case(
                f"validate --timestep {value}",
                ["validate", "--timestep", value, "--duration", "0.1"],
                out=None,
            )
        )
    for item in (
        "k_s=abc",
        "nope=1",
        "k_s=1e308",
        "j_l=1e-300",
        "k_s=nan",
        "k_s=-1",
        "k_s=[1,2]",
        "q=0.5",
        "k_s",
        "link_length=1e308",
        "b_eq=1e308",
    ):
        cases.append(
            Case(
                f"validate --set {item}", ["validate", "--duration", "0.1", "--set", item], out=None
            )
        )
    cases += [
        Case("validate --model missing", ["validate", "--model", "missing.xml"], out=None),
        Case(
            "validate --model garbage",
            ["validate", "--model", "g.xml"],
            files={"g.xml": "<mujoco><worldbody><body>"},
            out=None,
        ),
        Case(
            "validate --model binary",
            ["validate", "--model", "b.xml"],
            files={"b.xml": b"\x00\xff\xfe" * 50},
            out=None,
        ),
        Case("validate --model dir", ["validate", "--model", "d"], files={"d/x": ""}, out=None),
        Case("validate --integrator bogus", ["validate", "--integrator", "bogus"], out=None),
        Case("validate ok", ["validate", "--duration", "0.2"], nonsense=False, out=None),
    ]
    for seg in ("0", "-1", "65", "100000", "x", "1.5"):
        cases.append(
            Case(
                f"beam-frequencies --segments {seg}",
                ["beam-frequencies", "--segments", seg],
                out=None,
            )
        )
    cases.append(
        Case(
            "beam-frequencies --segments 1",
            ["beam-frequencies", "--segments", "1"],
            nonsense=False,
            out=None,
        )
    )
    for modes in ("0", "5", "-1", "100", "x"):
        cases.append(
            Case(
                f"beam-frequencies --modes {modes}",
                ["beam-frequencies", "--segments", "5", "--modes", modes],
                out=None,
            )
        )
    for item in (
        "link_length=1e308",
        "link_length=1e-300",
        "k_s=abc",
        "nope=1",
        "k_s=nan",
        "j_l=0",
        "k_s=-5",
        "j_l=1e308",
        "b_eq=1e308",
    ):
        cases.append(
            Case(
                f"beam-frequencies --set {item}",
                ["beam-frequencies", "--segments", "5", "--set", item],
                out=None,
            )
        )
    mc = [
        "montecarlo",
        "--samples",
        "2",
        "--workers",
        "1",
        "--quiet",
        "--set",
        "simulation.t_end=0.02",
        "--plant",
        "integer",
    ]
    for args in (
        ["--samples", "0"],
        ["--samples", "-1"],
        ["--samples", "10000000000"],
        ["--samples", "x"],
        ["--seed", "-1"],
        ["--seed", "1e3"],
        ["--workers", "0"],
        ["--workers", "100000"],
        ["--vary", "plant.kk=normal(1,0.1)"],
        ["--vary", "plant.k_s=gauss(1,0.1)"],
        ["--vary", "plant.k_s=normal(1,-0.1)"],
        ["--vary", "plant.k_s=uniform(2,1)"],
        ["--vary", "plant.k_s=normal(nan,0.1)"],
        ["--vary", "plant.k_s=normal(1e308,1)"],
        ["--vary", "plant.k_s"],
        ["--vary", "=normal(1,1)"],
        ["--vary", "plant.k_s=("],
        ["--grid", "plant.k_s=1:2"],
        ["--grid", "plant.k_s=1:2:0"],
        ["--grid", "plant.k_s=1:2:1000000000"],
        ["--grid", "plant.k_s=a:b:3"],
        ["--grid", "plant.k_s=nan:1:3"],
        ["--grid", "simulaton.dt=1:2:2"],
        [
            "--grid",
            "plant.k_s=1:2:2",
            "--grid",
            "plant.j_l=0.03:0.04:2",
            "--grid",
            "plant.b_eq=1:2:2",
        ],
        ["--set", "plant.k_s=abc"],
        ["--set", "nope.x=1"],
        ["--scenario", "nope"],
        ["--dask", "tcp://127.0.0.1:9"],
        ["--dask", "not an address"],
    ):
        cases.append(Case(f"montecarlo {' '.join(args)}", [*mc, *args, "--out", "out"]))
    cases += [
        Case("montecarlo --out ''", [*mc, "--out", ""], out=None),
        Case("montecarlo --out file", [*mc, "--out", "f"], files={"f": "x"}, out=None),
        Case(
            "montecarlo ok",
            [*mc, "--vary", "plant.k_s=normal(1,0.05)", "--out", "out"],
            nonsense=False,
        ),
    ]
    tune = [
        "tune",
        "--controller",
        "smc",
        "--scenario",
        "table1-tuned",
        "--plant",
        "integer",
        "--trials",
        "2",
        "--quiet",
        "--set",
        "simulation.t_end=0.02",
    ]
    for args in (
        ["--trials", "0"],
        ["--trials", "-3"],
        ["--trials", "10000000000"],
        ["--controller", "nope"],
        ["--scenario", "nope"],
        ["--param", "k=1"],
        ["--param", "nope=1:2"],
        ["--param", "k=2:1"],
        ["--param", "k=a:b"],
        ["--param", "k=nan:1"],
        ["--param", "k=-1:1:log"],
        ["--param", "k=1:2:lin"],
        ["--u-max", "0"],
        ["--u-max", "-1"],
        ["--u-max", "nan"],
        ["--robust", "-1"],
        ["--robust", "100000000"],
        ["--robust-stat", "x"],
        ["--workers", "0"],
        ["--set", "smc.k=abc"],
        ["--set", "smcc.k=1"],
        ["--vary", "plant.k_s=gauss(1,1)"],
        ["--seed", "-5"],
        ["--limit", "rmse=0"],
        ["--limit", "rmse=-1"],
        ["--limit", "rmse=nan"],
        ["--limit", "rmse=inf"],
        ["--limit", "rmse"],
        ["--limit", "=1"],
        ["--limit", "tip=0.1"],
        ["--limit", "rmse=abc"],
        ["--set", "proposed.filter_step=bogus"],
        ["--set", "proposed.filter_step=1"],
        ["--set", "rig.velocity=observer", "--set", "rig.observer_torque=0"],
        ["--set", "rig.observer_accel=-1"],
        ["--set", "rig.observer_torque=nan"],
    ):
        cases.append(Case(f"tune {' '.join(args)}", [*tune, *args, "--out", "out"]))
    for args in (
        ["table3"],
        ["fair-table2", "--budget", "huge"],
        ["order-sweep", "--workers", "0"],
        ["fair-table2", "--workers", "-2"],
        ["order-sweep", "--workers", "1", "--dask", "tcp://127.0.0.1:1"],
    ):
        cases.append(Case(f"study {' '.join(args)}", ["study", *args, "--quiet", "--out", "out"]))
    cases += [
        Case("tune --out ''", [*tune, "--out", ""], out=None),
        Case("tune ok", [*tune, "--out", "out"], nonsense=False),
        Case(
            "tune ok limit observer",
            [
                *tune,
                "--limit",
                "rmse=1",
                "--set",
                "rig.velocity=observer",
                "--set",
                "rig.encoder_counts=4096",
                "--set",
                "rig.observer_accel=0",
                "--out",
                "out",
            ],
            nonsense=False,
        ),
    ]
    for args in (
        ["--set", "plant.k_s=abc"],
        ["--set", "plant.k_s=1e308"],
        ["--set", "nope=1"],
        ["--scenario", "nope"],
        ["--loop", "bogus"],
        ["--bode", ""],
        ["--bode", "b.xyz"],
        ["--bode", "d"],
    ):
        cases.append(
            Case(f"linearize {' '.join(args)}", ["linearize", *args], files={"d/x": ""}, out=None)
        )
    cases += [
        Case("linearize ok", ["linearize", "--loop", "none"], nonsense=False, out=None),
        Case("linearize ok bode", ["linearize", "--bode", "b.png"], nonsense=False, out=None),
    ]
    for args in (
        ["show", "nope"],
        ["show", "missing.toml"],
        ["show", "table1", "--set", "plant.k_s=abc"],
        ["show", "table1", "--set", "simulaton.dt=1"],
        ["show", "table1", "--set", "plant.k_s=nan"],
        ["bogus"],
        [],
    ):
        cases.append(Case(f"scenario {' '.join(args)}", ["scenario", *args], out=None))
    cases += [
        Case("scenario show ok", ["scenario", "show", "table1-tuned"], nonsense=False, out=None),
        Case("scenarios ok", ["scenarios"], nonsense=False, out=None),
        Case("scenarios extra", ["scenarios", "x"], out=None),
    ]
    cases += [
        Case("beam-frequencies --match bogus", ["beam-frequencies", "--match", "x"], out=None),
        Case(
            "beam-frequencies ok",
            ["beam-frequencies", "--segments", "3", "5"],
            nonsense=False,
            out=None,
        ),
    ]
    return cases


# -- scenario files ---------------------------------------------------------------------

_BASE = 'extends = "table1-tuned"\n[simulation]\nt_end = 0.02\n'


def _scenario_cases() -> list[Case]:
    files = {
        "self": 'extends = "self.toml"\n',
        "cycle": 'extends = "cycle_b.toml"\n',
        "extends-int": "extends = 42\n",
        "extends-list": 'extends = ["table1"]\n',
        "extends-empty": 'extends = ""\n',
        "extends-missing": 'extends = "nowhere.toml"\n',
        "extends-unknown": 'extends = "tabel1"\n',
        "typo-table": _BASE + "[simulaton]\nt_end = 1\n",
        "typo-proposed": _BASE + "[proposd]\nc = [1, 1, 1, 1]\n",
        "typo-key": _BASE + "[plant]\nks = 3\n",
        "x0-string": _BASE + '[initial]\nx0 = "abc"\n',
        "t_end-string": 'extends = "table1-tuned"\n[simulation]\nt_end = "0.5"\n',
        "x0-str-entry": _BASE + '[initial]\nx0 = [0, "a", 0, 0]\n',
        "x0-bool-entry": _BASE + "[initial]\nx0 = [0, true, 0, 0]\n",
        "x0-short": _BASE + "[initial]\nx0 = [0, 0, 0]\n",
        "x0-outside": _BASE + "[initial]\nx0 = [100, 0, 0, 0]\n",
        "dist-string": _BASE + '[plant]\ndisturbance = "false"\n',
        "dist-no": _BASE + '[plant]\ndisturbance = "no"\n',
        "dist-int": _BASE + "[plant]\ndisturbance = 2\n",
        "ref-outside": _BASE + "[reference]\namplitudes = [5, 5]\n",
        "ref-nyquist": _BASE + "[reference]\nfrequencies = [4000, 1]\n",
        "t_end-huge": 'extends = "table1-tuned"\n[simulation]\nt_end = 1e308\n',
        "t_end-5e4": 'extends = "table1-tuned"\n[simulation]\nt_end = 5e4\n',
        "dt-tiny": _BASE + "[simulation]\ndt = 1e-12\n",
        "period-huge": _BASE + "[simulation]\ncontrol_period = 1e308\n",
        "plant-huge": _BASE + "[plant]\nk_s = 1e308\n",
        "plant-tiny": _BASE + "[plant]\nj_l = 1e-300\n",
        "plant-table-scalar": _BASE.replace(
            "[simulation]\nt_end = 0.02\n", "plant = 3\n[simulation]\nt_end = 0.02\n"
        ),
        "syntax": "[plant\nk_s = 1\n",
        "binary": b"\x00\x01\x02\xff",
        "empty": "",
        "top-unknown": _BASE.replace("extends", "colour = 3\nextends"),
        "name-int": _BASE.replace("extends", "name = 5\nextends"),
        "q-string": _BASE + '[plant]\nq = "half"\n',
        "q-above": _BASE + "[plant]\nq = 1.0000001\n",
        "proposed-q-word": _BASE + '[proposed]\nq = "plants"\n',
        "proposed-c-len": _BASE + "[proposed]\nc = [1, 2]\n",
        "integrator": _BASE + '[simulation]\nintegrator = "euler2"\n',
        "period-not-multiple": _BASE + "[simulation]\ncontrol_period = 0.00015\n",
        "constraint-amp-over-mean": _BASE + "[constraints]\namplitude = [5, 5, 5, 5]\n",
        "disturbance-table-len": _BASE + "[disturbance]\namplitudes = [1, 1]\n",
        "nested-extra": _BASE + "[simulation.extra]\na = 1\n",
    }
    cases = []
    for name, text in files.items():
        extra = {"cycle_b.toml": 'extends = "cycle.toml"\n'} if name == "cycle" else {}
        cases.append(
            Case(
                f"scenario {name}",
                [
                    "simulate",
                    "--plant",
                    "integer",
                    "--quiet",
                    "--scenario",
                    f"{name}.toml",
                    "--out",
                    "out",
                ],
                files={f"{name}.toml": text, **extra},
            )
        )
        if name in ("typo-table", "dist-string", "ref-outside", "cycle", "syntax"):
            cases.append(
                Case(
                    f"compare scenario {name}",
                    [
                        "compare",
                        "--plant",
                        "integer",
                        "--quiet",
                        "--scenario",
                        f"{name}.toml",
                        "--out",
                        "out",
                    ],
                    files={f"{name}.toml": text, **extra},
                )
            )
    cases += [
        Case(
            "scenario relative extends",
            [
                "simulate",
                "--plant",
                "integer",
                "--quiet",
                "--scenario",
                "sub/child.toml",
                "--out",
                "out",
            ],
            files={"sub/child.toml": 'extends = "parent.toml"\n', "sub/parent.toml": _BASE},
            nonsense=False,
        ),
        Case(
            "scenario ok",
            ["simulate", "--plant", "integer", "--quiet", "--scenario", "ok.toml", "--out", "out"],
            files={"ok.toml": _BASE},
            nonsense=False,
        ),
    ]
    return cases


# -- saved runs -------------------------------------------------------------------------


def _npz(**arrays) -> bytes:
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


def _good_arrays(n: int = 40) -> dict:
    t = np.arange(n) * 1e-3
    meta = {
        "scenario": "table1-tuned",
        "plant": "integer",
        "controller": "proposed",
        "status": "ok",
        "control_period": 1e-3,
    }
    return {
        "t": t,
        "x": np.zeros((4, n)),
        "y_d": np.zeros(n),
        "u": np.zeros(n),
        "kc": np.ones((4, n)),
        "qpos": np.zeros((2, n)),
        "meta": np.array(json.dumps(meta)),
    }


def _trace_files() -> dict[str, bytes]:
    good = _good_arrays()
    bad: dict[str, dict] = {
        "no-t": {k: v for k, v in good.items() if k != "t"},
        "no-meta": {k: v for k, v in good.items() if k != "meta"},
        "t-2d": {**good, "t": good["t"][None, :]},
        "x-3-rows": {**good, "x": np.zeros((3, 40))},
        "x-short": {**good, "x": np.zeros((4, 39))},
        "u-long": {**good, "u": np.zeros(41)},
        "kc-wrong": {**good, "kc": np.ones(40)},
        "qpos-1d": {**good, "qpos": np.zeros(40)},
        "x-nan": {**good, "x": np.full((4, 40), np.nan)},
        "u-inf": {**good, "u": np.full(40, np.inf)},
        "t-reversed": {**good, "t": good["t"][::-1].copy()},
        "t-repeated": {**good, "t": np.zeros(40)},
        "t-nan": {**good, "t": np.full(40, np.nan)},
        "empty-run": {k: (v[..., :0] if k != "meta" else v) for k, v in good.items()},
        "meta-list": {**good, "meta": np.array("[1, 2]")},
        "meta-number": {**good, "meta": np.array("3")},
        "meta-badjson": {**good, "meta": np.array("{not json")},
        "meta-array": {**good, "meta": np.zeros(3)},
        "t-strings": {**good, "t": np.array(["a"] * 40)},
        "x-complex": {**good, "x": np.zeros((4, 40), complex)},
        "internals-wrong": {**good, "ctrl/S": np.zeros((4, 7))},
        "internals-nan": {**good, "ctrl/S": np.full((4, 40), np.nan)},
        "meta-plant-wrong": {**good, "meta": np.array(json.dumps({"plant": 5, "params": 3}))},
        "meta-params-bad": {
            **good,
            "meta": np.array(json.dumps({"plant": "mujoco", "params": {"k_s": "abc"}})),
        },
    }
    files = {name: _npz(**arrays) for name, arrays in bad.items()}
    whole = _npz(**good)
    files["truncated"] = whole[: len(whole) // 2]
    files["empty-file"] = b""
    files["garbage"] = b"PK\x03\x04" + b"\x00" * 100
    files["text"] = b"hello"
    return files


def _saved_run_cases() -> list[Case]:
    cases = []
    for name, content in _trace_files().items():
        files = {f"run/{name}/trace.npz": content}
        # A run stopped before its first sample is a result: plot draws the stopped figure.
        cases.append(
            Case(
                f"plot {name}",
                ["plot", f"run/{name}", "--out", "out"],
                files=files,
                nonsense=name != "empty-run",
            )
        )
        cases.append(
            Case(
                f"render {name}",
                ["render", f"run/{name}", "--out", "out.mp4"],
                files=files,
                out="out.mp4",
            )
        )
        cases.append(
            Case(
                f"plot --html {name}",
                ["plot", f"run/{name}", "--html"],
                files=files,
                nonsense=name != "empty-run",
                out=None,
            )
        )
    cases += [
        Case("plot missing dir", ["plot", "nowhere", "--out", "out"]),
        Case("plot empty dir", ["plot", "e", "--out", "out"], files={"e/.keep": ""}),
        Case("plot trace is dir", ["plot", "r", "--out", "out"], files={"r/trace.npz/x": ""}),
        Case("plot --dpi 0", ["plot", "r", "--dpi", "0"], files={"r/.keep": ""}, out=None),
        Case("plot --dpi 10000", ["plot", "r", "--dpi", "10000"], files={"r/.keep": ""}, out=None),
        Case("render missing dir", ["render", "nowhere", "--out", "o.mp4"], out="o.mp4"),
    ]
    good = {"run/g/trace.npz": _npz(**_good_arrays())}
    for opt, value in (
        ("--fps", "0"),
        ("--fps", "0.001"),
        ("--fps", "-1"),
        ("--fps", "nan"),
        ("--fps", "1e9"),
        ("--width", "0"),
        ("--width", "-5"),
        ("--width", "100000"),
        ("--height", "0"),
        ("--height", "100000"),
        ("--quality", "-1"),
        ("--quality", "11"),
        ("--quality", "nan"),
        ("--start", "nan"),
        ("--end", "-1"),
        ("--start", "1e308"),
        ("--camera", "bogus"),
        ("--samples", "-1"),
        ("--samples", "100000"),
    ):
        cases.append(
            Case(
                f"render {opt} {value}",
                ["render", "run/g", "--out", "o.mp4", opt, value],
                files=good,
                out="o.mp4",
            )
        )
    cases += [
        Case("render --out .txt", ["render", "run/g", "--out", "o.txt"], files=good, out="o.txt"),
        Case("render --out ''", ["render", "run/g", "--out", ""], files=good, out=None),
        Case(
            "render --out dir",
            ["render", "run/g", "--out", "d.mp4"],
            files={**good, "d.mp4/x": ""},
            out=None,
        ),
        Case(
            "render start > end",
            ["render", "run/g", "--out", "o.mp4", "--start", "0.03", "--end", "0.01"],
            files=good,
            out="o.mp4",
        ),
        Case(
            "render MUJOCO_GL=bogus",
            ["render", "run/g", "--out", "o.mp4"],
            files=good,
            env={"MUJOCO_GL": "bogus"},
            out="o.mp4",
        ),
        Case("plot ok", ["plot", "run/g", "--out", "out"], files=good, nonsense=False),
        Case(
            "plot --html ok",
            ["plot", "run/g", "--html", "--out", "run/g/f"],
            files=good,
            nonsense=False,
            out=None,
        ),
        Case(
            "plot --html two runs", ["plot", "run/g", "run/g", "--html", "--out", "out"], files=good
        ),
        Case("plot --html --out outside", ["plot", "run/g", "--html", "--out", "out"], files=good),
        Case(
            "plot --html junk video",
            ["plot", "run/g", "--html", "--dpi", "20"],
            files={**good, "run/g/arm.mp4": b"junk"},
            out=None,
        ),
        Case(
            "plot --html video is dir",
            ["plot", "run/g", "--html", "--dpi", "20"],
            files={**good, "run/g/arm.mp4/x": ""},
            nonsense=False,
            out=None,
        ),
    ]
    return cases


def good_recording(n: int = 40) -> str:
    """A CSV recording of n rows at 500 Hz (t, u, theta, alpha), small and plausible."""
    rows = [
        f"{k * 0.002:.3f},{(-1) ** (k // 5):g},{0.001 * k:g},{0.0001 * (k % 7):g}" for k in range(n)
    ]
    return "t,u,theta,alpha\n" + "\n".join(rows) + "\n"


BAD_RECORDINGS = {
    "empty file": "",
    "no header": good_recording().split("\n", 1)[1],
    "missing column": good_recording().replace("alpha", "gauge", 1),
    "repeated column": good_recording()
    .replace("t,u,theta,alpha", "t,u,theta,alpha,theta", 1)
    .replace("\n", ",0\n")
    .replace("alpha,theta,0", "alpha,theta"),
    "ragged row": good_recording().replace("0.010,", "0.010,1,", 1),
    "not a number": good_recording().replace("0.010,", "0.010s,", 1),
    "NaN": good_recording().replace("0.010,-1,", "0.010,nan,", 1),
    "inf": good_recording().replace("0.010,-1,0.005,", "0.010,-1,inf,", 1),
    "time backwards": good_recording().replace("0.010,", "0.001,", 1),
    "repeated time": good_recording().replace("0.012,", "0.010,", 1),
    "too few rows": good_recording(5),
    "alpha in degrees": good_recording().replace(",0.0003\n", ",17.2\n", 1),
    "theta in counts": good_recording().replace(",0.003,", ",2048,", 1),
    "t in milliseconds": "t,u,theta,alpha\n"
    + "\n".join(f"{2 * k},1,0,0" for k in range(40))
    + "\n",
    "u in millivolts": good_recording().replace("0.010,-1,", "0.010,-1500,", 1),
    "binary": b"\x89PNG\r\n\x1a\n\x00\xff\xfe",
}
"""Recordings ``slfm identify`` must refuse with one line naming the row (issue 22)."""


def _identify_cases() -> list[Case]:
    fit = ["--fit", "plant.k_s"]
    cases = [
        Case(
            f"identify {name}",
            ["identify", "rec.csv", *fit, "--out", "out"],
            files={"rec.csv": content},
        )
        for name, content in BAD_RECORDINGS.items()
    ]
    good = {"rec.csv": good_recording()}
    for opts in (
        ["--fit", "plant.bogus"],
        ["--fit", "rig.delay"],
        ["--fit", "plant.link_length"],
        ["--fit", "plant.k_s", "--fit", "plant.k_s"],
        ["--fit", "rig.motor_gain", "--scenario", "table1-rig"],
        [*fit, "--window", "5:1"],
        [*fit, "--window", "0:100"],
        [*fit, "--window", "nan:1"],
        [*fit, "--window", "1"],
        [*fit, "--validate=-1:0.01"],
        [*fit, "--max-iters", "0"],
        [*fit, "--scenario", "table1"],
        [*fit, "--set", "plant.k_s=-1"],
        [*fit, "--window", "0:0.004"],
        [*fit, "--window", "0.01:0.02", "--validate", "0:0.03"],
    ):
        cases.append(
            Case(
                f"identify {' '.join(opts)}",
                ["identify", "rec.csv", *opts, "--out", "out"],
                files=good,
            )
        )
    cases += [
        Case("identify missing file", ["identify", "nowhere.csv", *fit, "--out", "out"]),
        Case(
            "identify dir without trace",
            ["identify", "d", *fit, "--out", "out"],
            files={"d/.keep": ""},
        ),
        Case("identify no --fit", ["identify", "rec.csv", "--out", "out"], files=good),
        Case(
            "identify --out is a file",
            ["identify", "rec.csv", *fit, "--out", "f"],
            files={**good, "f": "x"},
            out=None,
        ),
        Case(
            "identify --out is the recording",
            ["identify", "r", *fit, "--out", "r"],
            files={"r/.slfm-run": "x", "r/trace.npz": _npz(**_good_arrays())},
            out=None,
        ),
        Case(
            "identify --out holds the recording",
            ["identify", "o/r", *fit, "--out", "o"],
            files={"o/.slfm-run": "x", "o/r/trace.npz": _npz(**_good_arrays())},
            out=None,
        ),
        Case(
            "identify ok",
            ["identify", "rec.csv", *fit, "--out", "out", "--max-iters", "2"],
            files=good,
            nonsense=False,
        ),
    ]
    return cases


# -- long jobs: studies on disk, trial databases (issue 23) ------------------------------

MC = [
    "montecarlo",
    "--samples",
    "2",
    "--block",
    "1",
    "--workers",
    "1",
    "--quiet",
    "--set",
    "simulation.t_end=0.02",
    "--plant",
    "integer",
    "--vary",
    "plant.k_s=normal(1,0.05)",
]
TUNE = [
    "tune",
    "--controller",
    "smc",
    "--scenario",
    "table1-tuned",
    "--plant",
    "integer",
    "--trials",
    "2",
    "--quiet",
    "--set",
    "simulation.t_end=0.02",
]


def _study_files(seed: int = 0, blocks: dict[str, str] | None = None) -> dict[str, str]:
    """A study directory ``out`` begun by ``MC`` with ``--seed seed`` (nothing finished)."""
    from slfm_mujoco.studies.montecarlo import Study, Vary
    from slfm_mujoco.studies.study_store import study_identity

    study = Study(
        "table1-tuned",
        samples=2,
        seed=seed,
        block=1,
        plant="integer",
        overrides=(("simulation.t_end", 0.02),),
        vary=(Vary.parse("plant.k_s=normal(1,0.05)"),),
    )
    files = {"out/.slfm-run": "", "out/study.json": json.dumps(study_identity(study))}
    return {**files, **{f"out/blocks/{k}": v for k, v in (blocks or {}).items()}}


def _long_job_cases() -> list[Case]:
    cases = []
    for args in (
        ["--block", "0"],
        ["--block", "-1"],
        ["--block", "x"],
        ["--block", "1.5"],
        ["--block", "100000000000"],
        ["--resume"],
        ["--resume", "--out", "nowhere"],
        ["--resume", "--out", "/proc/slfm-study"],
    ):
        out = args[args.index("--out") + 1] if "--out" in args else "out"
        cases.append(
            Case(
                f"montecarlo {' '.join(args)}",
                [*MC, *args] if "--out" in args else [*MC, *args, "--out", "out"],
                out=out,
            )
        )
    cases += [
        Case("montecarlo --out read-only fs", [*MC, "--out", "/proc/slfm-study"], out=None),
        Case("montecarlo --out under a file", [*MC, "--out", "f/out"], files={"f": "x"}, out=None),
        Case("montecarlo full disk", [*MC, "--out", "out"], file_limit=1500, out=None),
        Case(
            "montecarlo study.json garbage",
            [*MC, "--out", "out"],
            out=None,
            files={"out/.slfm-run": "", "out/study.json": "{not json"},
        ),
        Case(
            "montecarlo study.json binary",
            [*MC, "--out", "out"],
            out=None,
            files={"out/.slfm-run": "", "out/study.json": b"\xff\xfe\x00"},
        ),
        Case(
            "montecarlo study.json list",
            [*MC, "--out", "out"],
            out=None,
            files={"out/.slfm-run": "", "out/study.json": "[1, 2]"},
        ),
        Case(
            "montecarlo study.json wrong fields",
            [*MC, "--out", "out"],
            out=None,
            files={"out/.slfm-run": "", "out/study.json": '{"scenario": 5, "vary": 3}'},
        ),
        Case(
            "montecarlo --resume study.json wrong fields",
            [*MC[:1], "--resume", "--out", "out"],
            out=None,
            files={"out/.slfm-run": "", "out/study.json": '{"vary": [[1]]}'},
        ),
        Case(
            "montecarlo changed seed",
            [*MC, "--seed", "0", "--out", "out"],
            out=None,
            files=_study_files(seed=3),
        ),
        Case(
            "montecarlo changed samples",
            [*MC, "--samples", "3", "--out", "out"],
            out=None,
            files=_study_files(),
        ),
        Case(
            "montecarlo changed vary",
            [*MC, "--vary", "plant.k_s=normal(1,0.2)", "--out", "out"],
            out=None,
            files=_study_files(),
        ),
        Case(
            "montecarlo resume ok",
            [*MC, "--out", "out"],
            out=None,
            nonsense=False,
            files=_study_files(),
        ),
        Case(
            "montecarlo --resume alone ok",
            ["montecarlo", "--resume", "--quiet", "--workers", "1", "--out", "out"],
            out=None,
            nonsense=False,
            files=_study_files(),
        ),
    ]
    for name, text in (
        ("garbage", "garbage"),
        ("empty", ""),
        ("binary", "\udcff"),
        ("bad hash", "# slfm block 0 samples 0..0 sha256 " + "0" * 64 + "\n1,2\n"),
        ("other block", "# slfm block 1 samples 1..1 sha256 " + "0" * 64 + "\n"),
    ):
        blocks = (
            {"000000.csv": text.encode("utf-8", "surrogateescape")}
            if name == "binary"
            else {"000000.csv": text}
        )
        # A corrupt block file is reported and run again: a result, like a resume.
        cases.append(
            Case(
                f"montecarlo corrupted block {name}",
                [*MC, "--out", "out"],
                out=None,
                nonsense=False,
                files=_study_files(blocks=blocks),
            )
        )
    cases += [
        Case(
            "simulate --out a study",
            ["simulate", "--plant", "integer", *SHORT, "--out", "out"],
            out=None,
            files=_study_files(),
        ),
        Case(
            "compare --out a tuning study",
            ["compare", "--plant", "integer", *SHORT, "--out", "out"],
            out=None,
            files={"out/.slfm-run": "", "out/tune.db": ""},
        ),
    ]
    cases.append(
        Case(
            "montecarlo block dir is a file",
            [*MC, "--out", "out"],
            out=None,
            files={**_study_files(), "out/blocks": "x"},
        )
    )
    for url in (
        "",
        "x",
        "nosuchdb://x",
        "sqlite:////proc/slfm/t.db",
        "postgresql://user:secret@127.0.0.1:9/db",
        "mysql://a@b/c",
        "sqlite:///d.db",
    ):
        cases.append(
            Case(
                f"tune --storage {url!r}",
                [*TUNE, "--storage", url, "--out", "out"],
                files={"d.db/x": ""},
            )
        )
    cases += [
        Case("tune --study-name ''", [*TUNE, "--study-name", "", "--out", "out"]),
        Case("tune --study-name huge", [*TUNE, "--study-name", "n" * 1000, "--out", "out"]),
        Case("tune --out read-only fs", [*TUNE, "--out", "/proc/slfm-tune"], out=None),
        Case(
            "tune tune.db garbage",
            [*TUNE, "--out", "out"],
            out=None,
            files={"out/.slfm-run": "", "out/tune.db": "garbage"},
        ),
        Case(
            "tune tune.db is a dir",
            [*TUNE, "--out", "out"],
            out=None,
            files={"out/.slfm-run": "", "out/tune.db/x": ""},
        ),
        Case("tune full disk", [*TUNE, "--out", "out"], file_limit=20000, out=None),
        Case(
            "tune ok --storage",
            [*TUNE, "--storage", "sqlite:///s.db", "--study-name", "a", "--out", "out"],
            nonsense=False,
        ),
    ]
    return cases


ENV_OPTIONS = [
    {"scenario": 5},
    {"scenario": "nope"},
    {"plant": "nope"},
    {"segments": -1},
    {"plant": "beam", "segments": 0},
    {"plant": "beam", "segments": 10**6},
    {"torque_limit": float("nan")},
    {"torque_limit": -1},
    {"torque_limit": "abc"},
    {"measurement_noise": "abc"},
    {"measurement_noise": [1, 2]},
    {"measurement_noise": float("inf")},
    {"measurement_noise": [[1, 2], [3, 4]]},
    {"measurement_noise": -1},
    {"error_scale": 0},
    {"error_scale": "x"},
    {"torque_weight": -1},
    {"torque_weight": float("nan")},
    {"render_mode": "human"},
    {"width": "abc"},
    {"height": 1.5},
    {"width": True},
    {"rig": {"nope": 1}},
    {"rig": 5},
    {"rig": {"torque_limit": -1}},
    {"overrides": {"plant.k_s": "abc"}},
    {"overrides": 3},
    {"overrides": {"simulation.t_end": float("inf")}},
    {"bogus": 1},
]
"""Options of the Gymnasium environment that must be refused in one line (issue 23)."""


@pytest.mark.parametrize("options", ENV_OPTIONS, ids=[str(o) for o in ENV_OPTIONS])
def test_bad_environment_options_are_one_line_errors(options):
    pytest.importorskip("gymnasium")
    from slfm_mujoco.errors import SlfmError
    from slfm_mujoco.interop.gym_env import SlfmEnv

    with pytest.raises(SlfmError) as info:
        SlfmEnv(**{"plant": "integer", **options})
    assert len(str(info.value).splitlines()) == 1


def _mpc_rl_cases() -> list[Case]:
    """Issue 35: ``train-rl``'s options (refused before any training starts, so the cases
    hold with or without the extra ``rl``), and the ``mpc`` and ``rl`` gains."""
    cases = [
        Case(f"train-rl {' '.join(args)}", ["train-rl", *args])
        for args in (
            ["--timesteps", "0", "--out", "out"],
            ["--timesteps", "-5", "--out", "out"],
            ["--timesteps", "many", "--out", "out"],
            ["--timesteps", "1e12", "--out", "out"],
            ["--timesteps", "1000000000", "--out", "out"],
            ["--timesteps", "10", "--seed", "-1", "--out", "out"],
            ["--timesteps", "10", "--seed", "x", "--out", "out"],
        )
    ]
    cases.append(Case("train-rl without --out", ["train-rl", "--timesteps", "10"], out=None))
    for controller, setting in (
        ("mpc", "mpc.horizon=0"),
        ("mpc", "mpc.horizon=1e9"),
        ("mpc", "mpc.torque_weight=-1"),
        ("mpc", "mpc.slack_weight=nan"),
        ("mpc", "mpc.max_iter=0"),
        ("rl", "rl.policy=missing.npz"),
        ("rl", "rl.policy="),
        ("rl", "rl.policy=/dev/null"),
    ):
        argv = ["simulate", "--scenario", "table1-rig", "--controller", controller]
        cases.append(
            Case(f"{controller} {setting}", [*argv, "--set", setting, *SHORT, "--out", "out"])
        )
    for controller in ("mpc", "rl"):
        argv = ["simulate", "--scenario", "table1-rig", "--controller", controller, *SHORT]
        cases.append(Case(f"{controller} ok", [*argv, "--out", "out"], nonsense=False))
    return cases


def _environment_cases() -> list[Case]:
    """A hostile environment (issue 32): closed streams, full disks, unwritable places."""
    sim = ["simulate", "--plant", "integer", "--set", "simulation.t_end=0.02", "--out", "out"]
    mc = [*MC[:5], "--workers", "2", *MC[7:]]  # two worker processes, with their own TMPDIR
    mc_files = ("summary.json", "samples.csv", "figures/")
    unwritable = {"HOME": "/proc/slfm-home", "MPLCONFIGDIR": "/proc/slfm-mpl"}
    return [
        Case("simulate stdin and stdout closed", sim, False, shell="{slfm} <&- >&-"),
        Case(
            "simulate table1-tuned stdin and stdout closed",
            ["simulate", "--scenario", "table1-tuned", "--quiet", "--out", "out"],
            False,
            shell="{slfm} <&- >&-",
        ),
        Case("simulate every stream closed", sim, False, shell="{slfm} <&- >&- 2>&-"),
        Case("simulate stdout to a closed pipe", sim, False, shell="{slfm} | head -1"),
        Case(
            "scenario show to a closed pipe",
            ["scenario", "show", "table1-tuned"],
            False,
            out=None,
            shell="{slfm} | head -1",
        ),
        Case(
            "montecarlo progress to a closed pipe",
            [*MC, "--out", "out"],
            False,
            shell="{slfm} 2>&1 >/dev/null | head -c 10 >/dev/null",
            expect=mc_files,
        ),
        Case("simulate ulimit -f", sim, shell="ulimit -f 8; {slfm}"),
        Case("montecarlo ulimit -f", [*MC, "--out", "out"], out=None, shell="ulimit -f 1; {slfm}"),
        Case("simulate --out under read-only /sys", [*sim[:-1], "/sys/slfm-run"], out=None),
        Case(
            "montecarlo HOME and MPLCONFIGDIR unwritable",
            [*MC, "--out", "out"],
            False,
            env=unwritable,
            expect=mc_files,
        ),
        Case(
            "montecarlo TMPDIR missing",
            [*mc, "--out", "out"],
            False,
            env={"TMPDIR": "/nonexistent/slfm-tmp"},
            expect=mc_files,
        ),
        Case(
            "simulate HOME, MPLCONFIGDIR unwritable and TMPDIR missing",
            sim,
            False,
            env={**unwritable, "TMPDIR": "/nonexistent/slfm-tmp"},
        ),
    ]


def _input_cases() -> list[Case]:
    """The cases of careless or hostile command lines and files."""
    return (
        _set_cases()
        + _output_cases()
        + _option_cases()
        + _scenario_cases()
        + _saved_run_cases()
        + _identify_cases()
        + _long_job_cases()
        + _mpc_rl_cases()
    )


def all_cases() -> list[Case]:
    """Every case of the harness."""
    return _input_cases() + _environment_cases()


# -- running ----------------------------------------------------------------------------


class _Hang(BaseException):
    pass


def _on_alarm(signum, frame):
    raise _Hang


@dataclass
class Outcome:
    """What one case did: ``kind`` is error, result, traceback, hang, silent or broken."""

    case: Case
    kind: str
    code: int | None
    stderr: str
    detail: str = ""


def _leftovers(root: Path) -> list[str]:
    return [
        str(p.relative_to(root)) for p in root.rglob("*") if p.name.endswith((".part", ".lock"))
    ]


def run_case(case: Case, root: Path) -> Outcome:
    """Run one case in the empty directory ``root``; classify what happened."""
    for rel, content in case.files.items():
        path = root / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        if rel.endswith("/x") or rel.endswith("/.keep"):
            path.write_text("")
        elif isinstance(content, bytes):
            path.write_bytes(content)
        else:
            path.write_text(content)
    if case.env or case.file_limit is not None or case.shell is not None:
        return _run_in_subprocess(case, root)
    stdout, stderr = io.StringIO(), io.StringIO()
    old_env = {k: os.environ.get(k) for k in case.env}
    os.environ.update(case.env)
    cwd = os.getcwd()
    os.chdir(root)
    previous = signal.signal(signal.SIGALRM, _on_alarm)
    signal.alarm(CASE_SECONDS)
    code: int | None
    try:
        with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
            try:
                code = main(case.argv)
            except SystemExit as exc:  # argparse
                code = exc.code if isinstance(exc.code, int) else 2
        kind = ""
    except _Hang:
        code, kind = None, "hang"
    except BaseException as exc:  # noqa: BLE001 - any escape from main() is a finding
        code, kind = None, "traceback"
        stderr.write(f"{type(exc).__name__}: {exc}")
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)
        os.chdir(cwd)
        for k, v in old_env.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
    err = stderr.getvalue()
    if kind:
        return Outcome(case, kind, code, err)
    return _classify(case, root, code, err)


def _run_in_subprocess(case: Case, root: Path) -> Outcome:
    """Run a case that sets environment variables in a fresh ``slfm`` process."""
    code = "import sys; from slfm_mujoco.cli import main; sys.exit(main(sys.argv[1:]))"
    if case.file_limit is not None:
        code = (
            f"import resource, signal; signal.signal(signal.SIGXFSZ, signal.SIG_IGN); "
            f"resource.setrlimit(resource.RLIMIT_FSIZE, ({case.file_limit}, "
            f"{case.file_limit})); {code}"
        )
    argv = [sys.executable, "-c", code, *case.argv]
    if case.shell is not None:
        line = case.shell.format(slfm=shlex.join(argv))
        argv = ["bash", "-c", line + "; exit ${PIPESTATUS[0]}"]
    try:
        proc = subprocess.run(
            argv,
            cwd=root,
            env={**os.environ, **case.env},
            capture_output=True,
            text=True,
            timeout=CASE_SECONDS,
        )
    except subprocess.TimeoutExpired:
        return Outcome(case, "hang", None, "")
    return _classify(case, root, proc.returncode, proc.stderr)


def _classify(case: Case, root: Path, code: int | None, err: str) -> Outcome:
    """error, result, traceback, silent or broken, from the exit code, stderr and files."""
    lines = err.strip().splitlines()
    if "Traceback" in err or "internal error" in err:
        return Outcome(case, "traceback", code, err)
    left = _leftovers(root)
    if left:
        return Outcome(case, "broken", code, err, f"left behind: {left}")
    argparse_error = code == 2 and err.startswith("usage:")
    if code == 2:
        one_line = argparse_error or (len(lines) == 1 and ": error: " in lines[0])
        if not one_line:
            return Outcome(case, "broken", code, err, "exit 2 without one error line")
        if case.out and (root / case.out).exists():
            return Outcome(case, "broken", code, err, "error, yet --out was written")
        return Outcome(case, "error", code, err)
    if code in (0, 1):
        if case.nonsense:
            return Outcome(case, "silent", code, err, "nonsense accepted")
        if case.argv and case.argv[0] == "simulate":
            metrics = json.loads((root / case.out / "metrics.json").read_text())
            if not (root / case.out / "trace.npz").is_file() or "status" not in metrics:
                return Outcome(case, "broken", code, err, "result without its files")
        missing = [name for name in case.expect if not (root / str(case.out) / name).exists()]
        if missing:
            return Outcome(case, "broken", code, err, f"result without {missing}")
        return Outcome(case, "result", code, err)
    return Outcome(case, "broken", code, err, f"exit {code}")


def run_all(cases: list[Case]) -> list[Outcome]:
    """Run ``cases``, each in a fresh temporary directory."""
    outcomes = []
    for case in cases:
        with tempfile.TemporaryDirectory() as tmp:
            outcomes.append(run_case(case, Path(tmp)))
    return outcomes


def summary(outcomes: list[Outcome]) -> str:
    """The counts line of the closing note."""
    counts = {
        k: sum(o.kind == k for o in outcomes)
        for k in ("error", "result", "traceback", "hang", "silent", "broken")
    }
    subcommands = sorted({o.case.argv[0] for o in outcomes if o.case.argv})
    return (
        f"{len(outcomes)} cases over {', '.join(subcommands)}: {counts['error']} one-line "
        f"errors, {counts['result']} results (statuses), {counts['traceback']} tracebacks, "
        f"{counts['hang']} hangs, {counts['silent']} silent acceptances, "
        f"{counts['broken']} other failures"
    )


def test_harness_has_300_cases_over_every_subcommand():
    from slfm_mujoco.cli import build_parser

    cases = all_cases()
    assert len(cases) >= 300
    sub = build_parser()._subparsers._group_actions[0].choices  # noqa: SLF001
    assert set(sub) <= {c.argv[0] for c in cases if c.argv}


def _check(outcomes: list[Outcome]) -> None:
    bad = [
        f"{o.kind}: {o.case.name}: {o.detail} {o.stderr.strip()[-300:]}"
        for o in outcomes
        if o.kind not in ("error", "result")
    ]
    assert not bad, summary(outcomes) + "\n" + "\n".join(bad)


def test_every_third_case_is_an_error_line_or_a_result():
    """The default run: a third of the cases (about 20 s for all of them is -m slow)."""
    _check(run_all(_input_cases()[::3]))


def test_every_other_hostile_environment_is_an_error_line_or_a_result():
    """The default run: half the environments (all of them with the inputs is -m slow)."""
    _check(run_all(_environment_cases()[::2]))


@pytest.mark.slow
def test_every_case_is_an_error_line_or_a_result():
    _check(run_all(all_cases()))


if __name__ == "__main__":
    pattern = sys.argv[1] if len(sys.argv) > 1 else ""
    found = run_all([c for c in all_cases() if pattern in c.name])
    for o in found:
        if o.kind not in ("error", "result"):
            print(f"{o.kind}: {o.case.name}: {o.detail} {o.stderr.strip()[-300:]}")
    print(summary(found))
    sys.exit(0 if all(o.kind in ("error", "result") for o in found) else 1)
