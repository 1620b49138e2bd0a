"""The live window test's X display (see ``xdisplay`` in tests/conftest.py)."""

from __future__ import annotations

import pytest


@pytest.fixture
def live_display(xdisplay):
    """The X display of ``tests/conftest.py`` (existing DISPLAY or Xvfb on demand)."""
    return xdisplay
