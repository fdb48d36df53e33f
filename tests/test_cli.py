"""The ``uavspline`` command as a whole: what it imports at start, the lazy public API."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

import uavspline

ROOT = Path(__file__).resolve().parents[1]
HEAVY = ("scipy", "matplotlib", "pyproj", "pymavlink", "mavsdk", "numpy")


def _modules_after(code: str) -> set[str]:
    """Top-level packages loaded by a fresh interpreter after running ``code``."""
    probe = code + "\nimport sys\nprint(' '.join(sorted({m.split('.')[0] for m in sys.modules})))"
    out = subprocess.run([sys.executable, "-c", probe], cwd=ROOT, capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 0, out.stderr
    return set(out.stdout.split())


def test_building_the_parser_imports_no_heavy_library():
    # `uavspline --help` (and every argument error) must not pay for numpy/scipy/matplotlib/...
    loaded = _modules_after("import uavspline.cli\nuavspline.cli.build_parser()")
    assert "uavspline" in loaded
    assert not loaded & set(HEAVY), sorted(loaded & set(HEAVY))


def test_check_imports_neither_scipy_nor_matplotlib():
    mission = ROOT / "missions" / "circuit-sharp.waypoints"
    loaded = _modules_after(
        "import contextlib, io\nfrom uavspline.cli import main\n"
        "with contextlib.redirect_stdout(io.StringIO()):\n"
        f"    rc = main(['check', {str(mission)!r}, '--airspeed', '22'])\n"
        "assert rc in (0, 1), rc")
    assert "numpy" in loaded  # it really ran the check
    assert not loaded & {"scipy", "matplotlib", "pymavlink", "mavsdk"}


def test_import_uavspline_is_light_and_public_names_load_on_access():
    loaded = _modules_after("import uavspline")
    assert not loaded & set(HEAVY)
    loaded = _modules_after("import uavspline\nuavspline.read_mission")
    assert "scipy" not in loaded  # reading a mission needs no splines
    loaded = _modules_after("from uavspline import smooth_polyline")
    assert "scipy" in loaded


@pytest.mark.parametrize("name", uavspline.__all__)
def test_every_public_name_resolves_to_its_defining_object(name):
    value = getattr(uavspline, name)
    assert value is not None
    if name in uavspline._LAZY:
        import importlib

        assert value is getattr(importlib.import_module(uavspline._LAZY[name]), name)
        assert name in dir(uavspline)


def test_public_api_calls_work_through_the_lazy_names():
    from uavspline import smooth_polyline

    res = smooth_polyline([[0, 0], [400, 0], [400, 300]], k_max=1 / 49)
    assert res.max_curvature <= 1 / 49 * (1 + 1e-9)
    assert uavspline.smooth_polyline is smooth_polyline
    # a submodule reached as an attribute, as when __init__ imported everything
    assert uavspline.pipeline.smooth_mission is uavspline.smooth_mission


def test_an_unknown_attribute_is_an_attribute_error():
    with pytest.raises(AttributeError, match="no attribute 'no_such_thing'"):
        uavspline.no_such_thing  # noqa: B018
    assert not hasattr(uavspline, "no_such_thing")
