"""The stderr progress bar: draws on a terminal, silent otherwise."""
from __future__ import annotations

import io

from uavspline.progress import Progress


class FakeTTY(io.StringIO):
    def isatty(self):
        return True


def test_silent_when_not_a_terminal():
    s = io.StringIO()
    with Progress(10, "upload", stream=s) as bar:
        for i in range(10):
            bar.update(i + 1)
    assert s.getvalue() == ""


def test_silent_when_quiet_even_on_a_terminal():
    s = FakeTTY()
    with Progress(10, "upload", stream=s, quiet=True) as bar:
        bar.update(10)
    assert s.getvalue() == ""


def test_draws_done_total_and_rate_on_a_terminal():
    s = FakeTTY()
    with Progress(4, "upload", stream=s, min_interval_s=0) as bar:
        for i in range(4):
            bar.update(i + 1)
    out = s.getvalue()
    assert "upload [" in out and "4/4" in out and "/s" in out and out.endswith("\n")
    assert out.count("\r") >= 4
