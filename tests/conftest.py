"""Shared fixtures: one ArduPlane SITL for the tests that need a live vehicle but not a fresh one."""
from __future__ import annotations

import pytest

from _arduplane import SPEEDUP, require_sitl


@pytest.fixture(scope="session")
def sitl_session():
    """One ArduPlane SITL for the whole session (booted at CMAC, stopped at the end).

    Tests that use it must leave it as they found it: disarmed, in a mode other than AUTO.
    """
    binary = require_sitl()
    from uavspline.sitl import SitlInstance

    with SitlInstance(binary, speedup=SPEEDUP) as sitl:
        sitl.wait_home()  # as an aircraft on the field: GPS fix, item 0 is its home
        yield sitl
