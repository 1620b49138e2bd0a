"""Fixtures of the viewer tests: an X display (Xvfb started on demand) and GL helpers.

Off-screen tests need only Mesa's EGL. Window tests need an X server: the existing
``DISPLAY`` if there is one, else an Xvfb this fixture starts (and stops). Without
Xvfb the window tests are skipped — except in CI (``CI`` set), where they fail.
"""

from __future__ import annotations

import os
import shutil
import subprocess

import pytest

# Same pixels on a GPU workstation as on CI's llvmpipe; PyOpenGL (imgui backend)
# must use EGL like glfw's context. Both must be set before GL libraries load.
os.environ.setdefault("LIBGL_ALWAYS_SOFTWARE", "1")
os.environ.setdefault("PYOPENGL_PLATFORM", "egl")


def _missing(what: str):
    if os.environ.get("CI"):
        pytest.fail(f"{what} is missing in CI (Debian: apt-get install xvfb xauth xdotool)")
    pytest.skip(f"{what} not installed")


@pytest.fixture(scope="session")
def xdisplay():
    """An X display name for glfw windows (starts Xvfb when there is none)."""
    if os.environ.get("DISPLAY"):
        yield os.environ["DISPLAY"]
        return
    xvfb = shutil.which("Xvfb")
    if xvfb is None:
        _missing("Xvfb")
    read_fd, write_fd = os.pipe()
    proc = subprocess.Popen(
        [xvfb, "-displayfd", str(write_fd), "-screen", "0", "1600x1200x24", "-nolisten", "tcp"],
        pass_fds=(write_fd,), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )
    os.close(write_fd)
    with os.fdopen(read_fd) as fh:
        number = fh.readline().strip()
    if not number:
        proc.kill()
        pytest.fail("Xvfb started but reported no display number")
    display = f":{number}"
    os.environ["DISPLAY"] = display
    try:
        yield display
    finally:
        try:
            import glfw

            glfw.terminate()  # drop the X connection before the server goes away
        except Exception:
            pass
        os.environ.pop("DISPLAY", None)
        proc.terminate()
        try:
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            proc.kill()


@pytest.fixture(scope="session")
def xdotool(xdisplay):
    tool = shutil.which("xdotool")
    if tool is None:
        _missing("xdotool")
    return tool
