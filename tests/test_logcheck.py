"""The ``uavspline logcheck`` command on the real SITL logs."""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from uavspline.cli import main

LOGS = Path(__file__).resolve().parent.parent / "sitl_logs"
FLAPS = str(LOGS / "flaps-original.tlog")


def test_prints_scores_and_passes_without_thresholds(capsys):
    assert main(["logcheck", FLAPS]) == 0
    out = capsys.readouterr().out
    assert "p95   56.0 m" in out and "44.1 %" in out and "limit from log" in out


def test_threshold_exit_codes(capsys, tmp_path):
    rep = tmp_path / "r.json"
    assert main(["logcheck", FLAPS, "--max-distance", "20", "--report", str(rep)]) == 1
    out = capsys.readouterr().out
    assert "FAIL: distance p95 56.0 m > --max-distance 20 m" in out
    data = json.loads(rep.read_text())
    assert data["passed"] is False and len(data["failures"]) == 1
    assert data["distance_m"]["p95"] == pytest.approx(56.0, abs=0.3)
    assert data["worst_corner_seq"] in [c["seq"] for c in data["corners"]]
    assert main(["logcheck", FLAPS, "--max-roll-saturation", "0.4"]) == 1
    assert main(["logcheck", FLAPS, "--max-distance", "80", "--max-roll-saturation", "0.5"]) == 0
    assert "PASS" in capsys.readouterr().out


def test_plan_override_and_plot(tmp_path, capsys):
    png = tmp_path / "f.png"
    rc = main(["logcheck", FLAPS, "--plan", str(LOGS / "flaps.waypoints"),
               "--original", str(LOGS / "flaps.waypoints"), "--plot", str(png)])
    assert rc == 0
    assert "p95   56.0 m" in capsys.readouterr().out
    data = png.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 50_000
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temp file left


def test_errors_are_one_line(tmp_path, capsys):
    assert main(["logcheck", str(tmp_path / "nope.tlog")]) == 3
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("uavspline: error:") and "nope.tlog" in err[0]
    empty = tmp_path / "empty.tlog"
    empty.write_bytes(b"")
    assert main(["logcheck", str(empty)]) == 3
    assert "no complete mission" in capsys.readouterr().err


def test_dataflash_log(tmp_path, capsys):
    from tests.test_logs import write_tiny_bin

    p = tmp_path / "tiny.bin"
    write_tiny_bin(p, n=200)
    assert main(["logcheck", str(p), "--max-roll-saturation", "0.5"]) == 0
    out = capsys.readouterr().out
    # ROLL_LIMIT_DEG 40 from PARM; roll ramps 0..39 deg: >= 38 deg is 2 of every 40 samples
    assert "limit from log" in out and "of 40 deg" in out
    assert " 5.0 % of the time" in out
