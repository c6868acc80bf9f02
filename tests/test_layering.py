"""The architecture as a test: each subpackage imports only the layers below it.

Layers, bottom up: ``errors`` < ``workers``/``checks``/``schema``/``jit`` (the compiler)
< ``fractional`` < ``plant`` < ``control`` < ``sim`` < ``outputs`` < ``interop``
< ``reproduce`` < ``cli``. Every import statement of every module is read with ``ast``
(those inside functions too), so a lazy import cannot hide a wrong direction.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parent.parent / "slfm_mujoco"

FORBIDDEN: dict[str, tuple[str, ...]] = {
    "fractional": (
        "mujoco",
        "slfm_mujoco.plant",
        "slfm_mujoco.control",
        "slfm_mujoco.sim",
        "slfm_mujoco.outputs",
        "slfm_mujoco.interop",
        "slfm_mujoco.reproduce",
        "slfm_mujoco.cli",
    ),
    "plant": (
        "slfm_mujoco.control",
        "slfm_mujoco.sim",
        "slfm_mujoco.outputs",
        "slfm_mujoco.interop",
        "slfm_mujoco.reproduce",
        "slfm_mujoco.cli",
    ),
    "control": (
        "mujoco",
        "slfm_mujoco.plant.mujoco_plant",
        "slfm_mujoco.plant.beam",
        "slfm_mujoco.plant.model",
        "slfm_mujoco.sim",
        "slfm_mujoco.outputs",
        "slfm_mujoco.interop",
        "slfm_mujoco.reproduce",
        "slfm_mujoco.cli",
    ),
    "sim": (
        "slfm_mujoco.outputs",
        "slfm_mujoco.interop",
        "slfm_mujoco.reproduce",
        "slfm_mujoco.cli",
    ),
    # Outputs read saved traces: no controller, no loop. The MJCF builders are scene
    # geometry for the renderer, so plant.params, plant.model and plant.beam are allowed.
    "outputs": (
        "slfm_mujoco.control",
        "slfm_mujoco.sim.closed_loop",
        "slfm_mujoco.sim.plants",
        "slfm_mujoco.sim.compare",
        "slfm_mujoco.plant.mujoco_plant",
        "slfm_mujoco.plant.reduced_plants",
        "slfm_mujoco.interop",
        "slfm_mujoco.reproduce",
        "slfm_mujoco.cli",
    ),
    # Bridges to python-control and Gymnasium may drive the plant (an environment steps
    # it), so they sit above outputs; only reproduce and cli may use them.
    "interop": ("slfm_mujoco.reproduce", "slfm_mujoco.cli"),
    "reproduce.py": ("slfm_mujoco.cli",),
    "errors.py": ("slfm_mujoco.",),
    "plugins.py": ("slfm_mujoco.",),
    "workers.py": (
        "slfm_mujoco.checks",
        "slfm_mujoco.schema",
        "slfm_mujoco.jit",
        "slfm_mujoco.fractional",
        "slfm_mujoco.plant",
        "slfm_mujoco.control",
        "slfm_mujoco.sim",
        "slfm_mujoco.outputs",
        "slfm_mujoco.interop",
        "slfm_mujoco.cli",
        "mujoco",
    ),
    "schema.py": (
        "slfm_mujoco.fractional",
        "slfm_mujoco.plant",
        "slfm_mujoco.control",
        "slfm_mujoco.sim",
        "slfm_mujoco.outputs",
        "slfm_mujoco.interop",
        "slfm_mujoco.cli",
        "mujoco",
    ),
    "jit.py": (
        "slfm_mujoco.fractional",
        "slfm_mujoco.plant",
        "slfm_mujoco.control",
        "slfm_mujoco.sim",
        "slfm_mujoco.outputs",
        "slfm_mujoco.interop",
        "slfm_mujoco.cli",
        "mujoco",
    ),
    "checks.py": (
        "slfm_mujoco.plant",
        "slfm_mujoco.control",
        "slfm_mujoco.sim",
        "slfm_mujoco.outputs",
        "slfm_mujoco.interop",
        "slfm_mujoco.cli",
        "mujoco",
    ),
}
"""Subpackage (or top-level module) → module prefixes it must not import."""


def imported_modules(path: Path) -> list[tuple[int, str]]:
    """(line, absolute module name) of every import in the file."""
    tree = ast.parse(path.read_text(), filename=str(path))
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found.append((node.lineno, node.module))
            found += [(node.lineno, f"{node.module}.{alias.name}") for alias in node.names]
    return found


def violations(root: Path = PACKAGE) -> list[str]:
    """Every import against :data:`FORBIDDEN`, as ``file:line imports module``."""
    out = []
    for path in sorted(root.rglob("*.py")):
        rel = path.relative_to(root)
        layer = rel.parts[0]
        rules = FORBIDDEN.get(layer, ())
        for line, module in imported_modules(path):
            for prefix in rules:
                if module == prefix.rstrip(".") or module.startswith(prefix.rstrip(".") + "."):
                    out.append(f"{rel}:{line} imports {module}")
        if layer != "cli":
            out += [
                f"{rel}:{line} imports {m} (only cli/ may)"
                for line, m in imported_modules(path)
                if m == "slfm_mujoco.cli" or m.startswith("slfm_mujoco.cli.")
            ]
    return out


def test_every_layer_imports_only_below_it():
    assert violations() == []


def test_every_module_lives_in_a_layer():
    top = {p.name for p in PACKAGE.glob("*.py")}
    assert top <= {
        "__init__.py",
        "errors.py",
        "checks.py",
        "schema.py",
        "plugins.py",
        "reproduce.py",
        "jit.py",
        "workers.py",
    }


@pytest.mark.parametrize(
    "layer,statement",
    [
        ("fractional", "import mujoco\n"),
        ("control", "from slfm_mujoco.sim.scenario import Scenario\n"),
        ("outputs", "def f():\n    from slfm_mujoco.sim.closed_loop import simulate\n"),
        ("plant", "from slfm_mujoco import cli\n"),
        ("sim", "from slfm_mujoco.interop.gym_env import SlfmEnv\n"),
        ("outputs", "import slfm_mujoco.interop.linear\n"),
        ("interop", "from slfm_mujoco.reproduce import reproduce\n"),
    ],
)
def test_a_forbidden_import_is_caught(tmp_path, layer, statement):
    (tmp_path / layer).mkdir()
    (tmp_path / layer / "bad.py").write_text(statement)
    assert len(violations(tmp_path)) >= 1
