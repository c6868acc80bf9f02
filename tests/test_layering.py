"""The architecture as a test: each subpackage imports only the floors below it, and no circle.

Floors, bottom up: ``errors`` < ``workers``/``checks``/``schema``/``jit`` (the compiler)/
``disk_cache`` (tables kept across processes)
< ``fractional`` < ``plant`` < ``control`` < ``scenario`` (the scenario files) < ``sim``
(a run) < ``studies`` and ``identify`` (many runs; calibration; neither imports the other)
< ``outputs`` (the only figures) < ``interop`` < ``reproduce`` < ``cli``. Every import
statement of every module is read with ``ast`` (those inside functions too), so a lazy
import cannot hide a wrong direction, and the modules' import graph has no cycle (within a
floor as well), so every module can be read and tested from the bottom up.
"""

from __future__ import annotations

import ast
import shutil
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parent.parent / "slfm_mujoco"

FLOORS: tuple[tuple[str, ...], ...] = (
    ("fractional",),
    ("plant",),
    ("control",),
    ("scenario",),
    ("sim",),
    ("studies", "identify"),
    ("outputs",),
    ("interop",),
    ("reproduce.py",),
    ("cli",),
)
"""The layers bottom up; a layer imports only from the floors below its own."""


def _module(layer: str) -> str:
    return "slfm_mujoco." + layer.removesuffix(".py")


def _above(layer: str) -> tuple[str, ...]:
    """The modules of the floors above ``layer``'s and of the other layers on its floor."""
    floor = next(i for i, names in enumerate(FLOORS) if layer in names)
    same = tuple(_module(n) for n in FLOORS[floor] if n != layer)
    return same + tuple(_module(n) for names in FLOORS[floor + 1 :] for n in names)


def _from(layer: str) -> tuple[str, ...]:
    """The modules of ``layer``'s floor and every floor above it."""
    floor = next(i for i, names in enumerate(FLOORS) if layer in names)
    return tuple(_module(n) for names in FLOORS[floor:] for n in names)


# Only outputs/ (and the Bode plot of interop/linear.py) draws: nothing below imports matplotlib.
FORBIDDEN: dict[str, tuple[str, ...]] = {
    "fractional": ("mujoco", "matplotlib") + _above("fractional"),
    "plant": ("matplotlib",) + _above("plant"),
    "control": (
        "mujoco",
        "matplotlib",
        "slfm_mujoco.plant.mujoco_plant",
        "slfm_mujoco.plant.beam",
        "slfm_mujoco.plant.model",
    )
    + _above("control"),
    "scenario": ("matplotlib",) + _above("scenario"),
    "sim": ("matplotlib",) + _above("sim"),
    "studies": ("matplotlib",) + _above("studies"),
    "identify": ("matplotlib",) + _above("identify"),
    # Outputs read saved traces: no controller, no loop. The MJCF builders are scene
    # geometry for the renderer, so plant.params, plant.model and plant.beam are allowed.
    "outputs": (
        "slfm_mujoco.control",
        "slfm_mujoco.sim.closed_loop",
        "slfm_mujoco.sim.plants",
        "slfm_mujoco.sim.compare",
        "slfm_mujoco.plant.mujoco_plant",
        "slfm_mujoco.plant.reduced_plants",
    )
    + _above("outputs"),
    # Bridges to python-control and Gymnasium may drive the plant (an environment steps
    # it), so they sit above outputs; only reproduce and cli may use them.
    "interop": _above("interop"),
    "reproduce.py": _above("reproduce.py"),
    "errors.py": ("slfm_mujoco.",),
    "plugins.py": ("slfm_mujoco.",),
    "workers.py": (
        "slfm_mujoco.checks",
        "slfm_mujoco.schema",
        "slfm_mujoco.jit",
        "mujoco",
        "matplotlib",
    )
    + _from("fractional"),
    "schema.py": ("mujoco", "matplotlib") + _from("fractional"),
    "jit.py": ("mujoco", "matplotlib") + _from("fractional"),
    "disk_cache.py": ("slfm_mujoco.", "mujoco", "matplotlib"),
    "checks.py": ("mujoco", "matplotlib") + _from("plant"),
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


def module_name(path: Path, root: Path) -> str:
    """The dotted name of the module at ``path`` (a package's ``__init__`` is the package)."""
    parts = ("slfm_mujoco",) + path.relative_to(root).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def import_graph(root: Path = PACKAGE) -> dict[str, set[str]]:
    """Module → the package's modules it imports (``from P import M`` of a module M is M)."""
    paths = {module_name(p, root): p for p in sorted(root.rglob("*.py"))}
    graph: dict[str, set[str]] = {}
    for name, path in paths.items():
        targets = set()
        tree = ast.parse(path.read_text(), filename=str(path))
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                targets |= {alias.name for alias in node.names}
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                for alias in node.names:
                    sub = f"{node.module}.{alias.name}"
                    targets.add(sub if sub in paths else node.module)
        graph[name] = {t for t in targets if t in paths and t != name}
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The import circles: each strongly connected set of two or more modules, sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    out = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            group = []
            while True:
                w = stack.pop()
                group.append(w)
                if w == v:
                    break
            if len(group) > 1:
                out.append(sorted(group))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return sorted(out)


def test_every_layer_imports_only_below_it():
    assert violations() == []


def test_no_import_circle():
    assert cycles(import_graph()) == []


def test_every_package_is_on_a_floor():
    packages = {p.parent.name for p in PACKAGE.glob("*/__init__.py")}
    assert packages == {n for names in FLOORS for n in names if not n.endswith(".py")}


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
        "disk_cache.py",
    }


@pytest.mark.parametrize(
    "layer,statement",
    [
        ("fractional", "import mujoco\n"),
        ("control", "from slfm_mujoco.scenario.scenario import Scenario\n"),
        ("scenario", "from slfm_mujoco.sim.metrics import BAND\n"),
        ("sim", "from slfm_mujoco.studies.montecarlo import run_study\n"),
        ("sim", "def f():\n    from slfm_mujoco.identify import replay\n"),
        ("studies", "from slfm_mujoco.identify.fit import identify\n"),
        ("identify", "import slfm_mujoco.studies.tune\n"),
        ("identify", "from matplotlib.figure import Figure\n"),
        ("studies", "from slfm_mujoco.outputs.study import study_figure\n"),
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


def test_a_circle_is_caught():
    graph = import_graph(PACKAGE)
    graph["slfm_mujoco.sim.trace"] = graph["slfm_mujoco.sim.trace"] | {"slfm_mujoco.sim.metrics"}
    assert cycles(graph) == [["slfm_mujoco.sim.metrics", "slfm_mujoco.sim.trace"]]
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert cycles({"a": {"b"}, "b": set()}) == []


def test_a_planted_circle_in_a_copy_of_the_package_fails_the_check(tmp_path):
    """A lazy import in a copy of the package closes a circle on one floor (sim/)."""
    copy = tmp_path / "slfm_mujoco"
    shutil.copytree(
        PACKAGE, copy, ignore=shutil.ignore_patterns("*.md", "*.png", "*.json", "*.nb*")
    )
    trace = copy / "sim" / "trace.py"
    trace.write_text(
        trace.read_text() + "\n\ndef _planted():\n    from slfm_mujoco.sim import metrics\n"
    )
    assert violations(copy) == []
    assert cycles(import_graph(copy)) == [["slfm_mujoco.sim.metrics", "slfm_mujoco.sim.trace"]]
