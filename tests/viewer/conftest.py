"""Fixtures of the viewer tests: xdotool and GL helpers.

Off-screen tests need only Mesa's EGL. Window tests use the ``xdisplay`` fixture of
``tests/conftest.py`` (the existing DISPLAY, or an Xvfb started on demand).
"""

from __future__ import annotations

import shutil

import pytest

from conftest import missing_tool


@pytest.fixture(scope="session")
def xdotool(xdisplay):
    tool = shutil.which("xdotool")
    if tool is None:
        missing_tool("xdotool")
    return tool
