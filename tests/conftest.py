"""Shared fixtures: one ArduPlane SITL for the tests that need a live vehicle but not a fresh one."""
from __future__ import annotations

import pytest

from _arduplane import SPEEDUP, require_sitl


@pytest.fixture(scope="session")
def _sitl_instance():
    """One ArduPlane SITL for the whole session (booted at CMAC, stopped at the end)."""
    binary = require_sitl()
    from uavspline.flight.sitl import SitlInstance

    with SitlInstance(binary, speedup=SPEEDUP) as sitl:
        yield sitl  # booted with its home, at TRANSFER_SPEEDUP until a flight


@pytest.fixture
def sitl_session(_sitl_instance):
    """The session's ArduPlane SITL, its link cleared of the telemetry that queued up since the
    last test (so the first exchange is answered at once).

    Tests that use it must leave it as they found it: disarmed, in a mode other than AUTO.
    """
    _sitl_instance.discard_pending()
    return _sitl_instance
