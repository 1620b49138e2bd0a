"""Notices from another thread reach the editor's status line on the window's thread, after local messages."""

from __future__ import annotations

import threading

from puppet import rigs
from puppet.viewer.editor import Editor


def test_a_notice_from_another_thread_shows_at_the_next_frame_after_the_change_that_caused_it():
    ed = Editor(rigs.load("wave"))
    reader = threading.Thread(target=ed.notify, args=("layer head: no station 9; it holds meanwhile",))
    reader.start()
    reader.join()
    ed.status = "layer head driven by station=9"  # the change's own message, set after the notice came
    assert ed.status == "layer head driven by station=9"
    ed.update(1 / 60)
    assert ed.status == "layer head: no station 9; it holds meanwhile"
    ed.notify("first")
    ed.notify("second")
    ed.update(1 / 60)
    assert ed.status == "second" and not ed.status_error
