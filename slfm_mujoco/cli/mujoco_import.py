"""The ``slfm`` process's MuJoCo import without the GLFW probe's child process.

With ``MUJOCO_GL`` unset, ``import mujoco`` loads its default OpenGL context, GLFW, whose
Python package (pyGLFW) picks its library by starting ``python -c`` with a version probe
for each candidate on its search path. That child shares the command's stderr and process
group: a terminal's Ctrl-C during the import hits it too, and it prints a
``KeyboardInterrupt``, ``EOFError`` or ``BrokenPipeError`` traceback after the command's
own one-line message (the signal stress test of issue 32: 4 rounds in 300 that signalled
``slfm identify`` in its first 2.5 s). pyGLFW loads the library named by
``PYGLFW_LIBRARY`` directly, with no probe; :func:`pin_glfw_library` names the one its
wheel bundles (the first of its search path) for the command and the workers it spawns,
which inherit the variable.
"""

from __future__ import annotations

import importlib.util
import os
from pathlib import Path

GLFW_LIBRARY = "PYGLFW_LIBRARY"
"""pyGLFW's variable: the GLFW shared library to load, without a probe."""


def bundled_glfw_library() -> Path | None:
    """The GLFW library in pyGLFW's wheel for this session (X11 or Wayland), if there is one.

    Found without importing pyGLFW (its import is what runs the probe).
    """
    try:
        spec = importlib.util.find_spec("glfw")
    except (ImportError, ValueError):
        return None
    if spec is None or not spec.submodule_search_locations:
        return None
    package = Path(next(iter(spec.submodule_search_locations)))
    variant = os.environ.get("PYGLFW_LIBRARY_VARIANT", "").lower()
    if variant not in ("x11", "wayland"):
        variant = "wayland" if os.environ.get("XDG_SESSION_TYPE") == "wayland" else "x11"
    for folder in (package / variant, package):
        for name in ("libglfw.so", "libglfw.so.3", "libglfw.3.dylib", "libglfw.dylib"):
            if (folder / name).is_file():
                return folder / name
    return None


def pin_glfw_library() -> None:
    """Set ``PYGLFW_LIBRARY`` to the bundled library (module docstring).

    Does nothing where the user set it or set ``MUJOCO_GL`` (MuJoCo then loads that backend,
    not GLFW's probe), or where pyGLFW bundles no library.
    """
    if os.environ.get(GLFW_LIBRARY) or os.environ.get("MUJOCO_GL"):
        return
    library = bundled_glfw_library()
    if library is not None:
        os.environ[GLFW_LIBRARY] = str(library)
