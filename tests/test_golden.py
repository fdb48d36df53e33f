"""Golden regression of the smoothing on the SITL logs' missions with the logs' parameters.

A change to the smoothing that changes these outputs fails here until the goldens are
regenerated on purpose: ``python tests/golden/regenerate.py`` (then review and commit the diff).
"""
from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

from uavspline.mission.formats import read_mission

HERE = Path(__file__).resolve().parent / "golden"
_spec = importlib.util.spec_from_file_location("golden_regenerate", HERE / "regenerate.py")
regen = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(regen)


@pytest.mark.parametrize("name", sorted(regen.CASES))
def test_smoothing_matches_golden(name, tmp_path):
    from uavspline.cli import main

    golden = regen.golden_path(name)
    assert golden.exists(), f"missing {golden}; run python tests/golden/regenerate.py"
    out = tmp_path / golden.name
    assert main(regen.smooth_args(name, out)) == 0
    want, got = read_mission(golden), read_mission(out)
    hint = "smoothing output changed; if on purpose: python tests/golden/regenerate.py"
    assert len(got) == len(want), hint
    for a, b in zip(got.items, want.items):
        assert (a.seq, a.command, a.frame, a.current, a.autocontinue) == \
            (b.seq, b.command, b.frame, b.current, b.autocontinue), f"seq {a.seq}: {hint}"
        assert [a.param1, a.param3, a.param4] == \
            pytest.approx([b.param1, b.param3, b.param4], abs=1e-6), f"seq {a.seq}: {hint}"
        # param2 of a dense waypoint is its acceptance radius, floor(half the shorter leg) in
        # whole metres: a leg of 49.9999999 vs 50.0000001 m flips it by 1 on float noise alone
        # (the positions below catch any real change)
        tol2 = 1.0 if a.command == 16 else 1e-6
        assert a.param2 == pytest.approx(b.param2, abs=tol2), f"seq {a.seq}: {hint}"
        # 1e-8 degrees is about a millimetre: float noise passes, any real change fails
        assert a.lat_deg == pytest.approx(b.lat_deg, abs=1e-8), f"seq {a.seq}: {hint}"
        assert a.lon_deg == pytest.approx(b.lon_deg, abs=1e-8), f"seq {a.seq}: {hint}"
        assert a.alt_m == pytest.approx(b.alt_m, abs=1e-3), f"seq {a.seq}: {hint}"
