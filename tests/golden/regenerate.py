"""Regenerate the golden smoothing outputs: ``python tests/golden/regenerate.py``.

Runs ``uavspline smooth`` on the missions of the SITL logs (``sitl_logs/*.waypoints``) with the
logs' parameters (``tests/golden/sitl.param``) and writes ``tests/golden/<mission>.smoothed.waypoints``.
``tests/test_golden.py`` fails whenever the smoothing output changes; run this on purpose after
a deliberate change to the smoothing, look at the diff, and commit the new goldens with it.
"""
from __future__ import annotations

import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
sys.path.insert(0, str(ROOT))

#: mission file (in sitl_logs/) -> extra smooth arguments
CASES = {
    "flaps.waypoints": [],
    "CMAC-grid.waypoints": [],
}


def smooth_args(name: str, out: Path) -> list[str]:
    return ["smooth", str(ROOT / "sitl_logs" / name), "-o", str(out), "--params",
            str(HERE / "sitl.param"), "-q", *CASES[name]]


def golden_path(name: str) -> Path:
    return HERE / (Path(name).stem + ".smoothed.waypoints")


def main() -> int:
    from uavspline.cli import main as cli

    for name in CASES:
        out = golden_path(name)
        rc = cli(smooth_args(name, out))
        if rc != 0:
            print(f"uavspline smooth failed on {name} (exit {rc})", file=sys.stderr)
            return rc
        print(f"wrote {out.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
