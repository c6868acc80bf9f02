"""Every number of the findings is in a committed study record (issue 31, item 7).

The README's "What we found" and ``slfm_mujoco/FINDINGS.md`` are read number by number:
each decimal number (one with a point or an exponent, a sign ignored) must be a value of
one of the committed study records ``slfm_mujoco/docs/*.json`` as printed, i.e. some
number of those files rounds to it at the printed decimals (``0.00753`` is a value x with
round(x, 5) = 0.00753; ``3e-165`` one with one significant digit 3e-165). A passage whose
numbers come from a command that writes no committed record is fenced by
``<!-- source: COMMAND -->`` … ``<!-- /source -->`` and skipped; the fence names its
command. A planted wrong number fails the check (the last test).
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "slfm_mujoco" / "docs"
NUMBER = re.compile(r"(?<![\w.])[−-]?(\d+\.\d+(?:e[−-]?\d+)?|\d+e[−-]?\d+)(?![\w.]*\d)")
FENCE = re.compile(r"<!-- source: [^>]*-->.*?<!-- /source -->", re.S)


def _numbers_of(node: object, out: list[float]) -> None:
    if isinstance(node, bool):
        return
    if isinstance(node, int | float):
        out.append(abs(float(node)))
    elif isinstance(node, str):
        out.extend(abs(float(m)) for m in re.findall(r"\d+(?:\.\d+)?(?:e[+-]?\d+)?", node))
    elif isinstance(node, dict):
        for v in node.values():
            _numbers_of(v, out)
    elif isinstance(node, list):
        for v in node:
            _numbers_of(v, out)


def committed_numbers() -> list[float]:
    """Every number of every committed study record (``docs/*.json``), unsigned."""
    out: list[float] = []
    for path in sorted(DOCS.glob("*.json")):
        _numbers_of(json.loads(path.read_text()), out)
    return out


def _printed(token: str) -> tuple[float, str]:
    return float(token.replace("−", "-")), token


def shown_as(value: float, token: str) -> bool:
    """Whether ``value`` prints as ``token`` (its decimals, or its significant digits)."""
    if "e" in token:
        mantissa = token.split("e")[0]
        digits = len(mantissa.replace(".", "")) - 1
        return value > 0 and float(f"{value:.{digits}e}") == float(token)
    decimals = len(token.split(".")[1])
    return math.isclose(round(value, decimals), float(token), abs_tol=10 ** -(decimals + 3))


def unbacked(text: str, numbers: list[float]) -> list[str]:
    """The decimal numbers of ``text`` (outside the source fences) no committed value prints as."""
    text = FENCE.sub("", text)
    return [tok for tok in NUMBER.findall(text) if not any(shown_as(x, tok) for x in numbers)]


def readme_findings() -> str:
    """The README's "What we found" section."""
    text = (ROOT / "README.md").read_text()
    return text.split("## What we found", 1)[1].split("\n## ", 1)[0]


def findings_md() -> str:
    return (ROOT / "slfm_mujoco" / "FINDINGS.md").read_text()


@pytest.fixture(scope="module")
def numbers() -> list[float]:
    return committed_numbers()


@pytest.mark.parametrize("which", ["README", "FINDINGS.md"])
def test_every_number_of_the_findings_is_in_a_committed_record(numbers, which):
    text = readme_findings() if which == "README" else findings_md()
    assert len(NUMBER.findall(FENCE.sub("", text))) > 20  # the check reads something
    assert unbacked(text, numbers) == []


def test_every_source_fence_names_its_command():
    for text in (readme_findings(), findings_md()):
        assert text.count("<!-- source:") == text.count("<!-- /source -->")
        for head in re.findall(r"<!-- source: ([^>]*)-->", text):
            assert "slfm " in head or "scripts/" in head, head


def test_a_planted_wrong_number_fails(numbers):
    """A copy of FINDINGS.md with one committed figure replaced by a wrong one fails."""
    text = findings_md()
    checked = FENCE.sub("", text)
    token = next(t for t in NUMBER.findall(checked) if len(t) >= 6 and "e" not in t)
    decimals = len(token.split(".")[1])
    step = 10**-decimals
    wrong = next(
        f"{float(token) + k * step:.{decimals}f}"
        for k in range(1, 1000)
        if not any(shown_as(x, f"{float(token) + k * step:.{decimals}f}") for x in numbers)
    )
    planted = checked.replace(token, wrong, 1)
    assert unbacked(checked, numbers) == []
    assert unbacked(planted, numbers) == [wrong]
    assert shown_as(0.0075344, "0.00753") and not shown_as(0.0075344, "0.00754")
    assert shown_as(3.3358599511910646e-165, "3e-165") and not shown_as(3.3e-165, "4e-165")


def test_the_committed_tables_are_the_committed_records_printed():
    """docs/*.md are what ``committed_markdown`` prints from docs/*.json (no hand edits);
    the steady-state figure draws one panel per ranked metric and setting."""
    from slfm_mujoco.outputs.findings import committed_markdown, steady_state_figure
    from slfm_mujoco.studies.fair_table2 import RANKED

    tables = committed_markdown(DOCS)
    assert sorted(tables) == [
        "ablations.md",
        "fair_table2.md",
        "fair_table2_steady.md",
        "order_sweep.md",
    ]
    for name, text in tables.items():
        assert (DOCS / name).read_text() == text, name
    assert "RMSE after 2 s" in tables["fair_table2.md"]  # the steady state beside the start-up
    assert "P(finished)" in tables["order_sweep.md"] and "gain set" in tables["order_sweep.md"]
    steady = json.loads((DOCS / "fair_table2_steady.json").read_text())
    fig = steady_state_figure(steady)
    assert len(fig.axes) == len(RANKED) * len(steady["tables"])
