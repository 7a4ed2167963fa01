"""The one progress bar (gp3_ros.core.console): drawn on a terminal only, never with --quiet, and
the same object for counted loops (the trainer's) and wrapped iterables."""

from __future__ import annotations

import io
import sys

from gp3_ros.core import console


class Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_bars_draw_on_a_terminal_and_not_with_quiet(monkeypatch):
    monkeypatch.setattr(sys, "stderr", Tty())
    monkeypatch.setattr(console, "_QUIET", {"on": False})
    bar = console.progress_bar(10, "ppo", unit="step")
    bar.update(4)
    bar.set_postfix_str("ret 1.0")
    bar.close()
    drawn = sys.stderr.getvalue()
    assert "ppo" in drawn and "4/10" in drawn and "ret 1.0" in drawn
    assert list(console.progress(range(3), "walk")) == [0, 1, 2]
    assert "walk" in sys.stderr.getvalue()
    console.set_quiet(True)
    monkeypatch.setattr(sys, "stderr", Tty())
    quiet = console.progress_bar(10, "ppo")
    quiet.update(4)
    quiet.set_postfix_str("x")
    quiet.close()
    assert list(console.progress(range(3), "walk")) == [0, 1, 2]
    assert sys.stderr.getvalue() == ""


def test_no_bar_off_a_terminal_or_when_disabled(monkeypatch):
    monkeypatch.setattr(sys, "stderr", io.StringIO())
    monkeypatch.setattr(console, "_QUIET", {"on": False})
    console.progress_bar(5, "off").update(5)
    assert sys.stderr.getvalue() == ""
    monkeypatch.setattr(sys, "stderr", Tty())
    console.progress_bar(5, "off", disable=True).update(5)
    assert sys.stderr.getvalue() == ""
