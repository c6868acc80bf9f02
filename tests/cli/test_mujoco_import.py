"""slfm imports MuJoCo without pyGLFW's probe child (cli/mujoco_import.py, issue 32)."""

import os
import subprocess
import sys

import pytest

from slfm_mujoco.cli.mujoco_import import GLFW_LIBRARY, bundled_glfw_library, pin_glfw_library

CHILDREN = """
import subprocess, sys
started = []
class Recorded(subprocess.Popen):
    def __init__(self, args, *rest, **kw):
        started.append(args)
        super().__init__(args, *rest, **kw)
subprocess.Popen = Recorded
if sys.argv[1] == "pinned":
    from slfm_mujoco.cli.mujoco_import import pin_glfw_library
    pin_glfw_library()
import mujoco
print(sum(1 for a in started if a and a[0] == sys.executable))
"""


def _python_children(mode: str) -> int:
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", GLFW_LIBRARY)}
    out = subprocess.run(
        [sys.executable, "-c", CHILDREN, mode], env=env, capture_output=True, text=True, check=True
    )
    return int(out.stdout.split()[-1])


@pytest.mark.skipif(bundled_glfw_library() is None, reason="pyGLFW bundles no library here")
def test_the_pinned_import_starts_no_python_child():
    assert _python_children("plain") >= 1  # pyGLFW's version probe: what the pin removes
    assert _python_children("pinned") == 0


def test_the_users_choice_is_kept(monkeypatch):
    monkeypatch.setenv(GLFW_LIBRARY, "/opt/my/libglfw.so")
    pin_glfw_library()
    assert os.environ[GLFW_LIBRARY] == "/opt/my/libglfw.so"
    monkeypatch.delenv(GLFW_LIBRARY)
    monkeypatch.setenv("MUJOCO_GL", "egl")  # MuJoCo loads EGL then, not GLFW
    pin_glfw_library()
    assert GLFW_LIBRARY not in os.environ
