"""``uavspline sitl``: one clear line without a binary; real ArduPlane flights where
../shared/sitl/arduplane exists (skipped with the reason elsewhere)."""
from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from _arduplane import REPO, SPEEDUP, require_sitl, short_mission
from uavspline.mission.formats import read_mission, write_mission
from uavspline.flight.sitl import BINARY_ENV
from tests.project_data import real_mission


def _run(args, env_extra=None, timeout=300):
    env = {k: v for k, v in os.environ.items() if k != BINARY_ENV}
    env.update(env_extra or {})
    env["PYTHONPATH"] = str(REPO)
    return subprocess.run([sys.executable, "-m", "uavspline", "sitl", *map(str, args)], cwd=REPO,
                          capture_output=True, text=True, timeout=timeout, env=env)


@pytest.fixture
def short_file(tmp_path):
    p = tmp_path / "short.waypoints"
    write_mission(short_mission(), p)
    return p


def test_no_binary_is_one_line_and_exit_30(short_file):
    r = _run([short_file])
    assert r.returncode == 30
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "no ArduPlane SITL binary" in lines[0] and "--binary" in lines[0]
    assert "Traceback" not in r.stderr and r.stdout == ""


def test_missing_binary_path_is_named(short_file, tmp_path):
    r = _run([short_file, "--binary", tmp_path / "arduplane"])
    assert r.returncode == 30
    assert r.stderr.strip() == f"uavspline: error: ArduPlane SITL binary {tmp_path / 'arduplane'} (--binary) does not exist"


def test_a_binary_that_will_not_boot_is_one_line_and_leaves_no_process(short_file, tmp_path):
    fake = tmp_path / "arduplane"
    fake.write_text("#!/bin/sh\necho 'this is not ArduPlane' >&2\nexit 1\n")
    fake.chmod(0o755)
    r = _run([short_file], {BINARY_ENV: str(fake)})
    assert r.returncode == 30
    assert r.stderr.strip().splitlines() == [
        f"uavspline: error: ArduPlane SITL {fake} exited with code 1 during boot: its last output: "
        "this is not ArduPlane"]


def test_a_mission_that_loops_forever_needs_a_time_limit(tmp_path):
    src = real_mission("CMAC-grid.waypoints")
    if not src.exists():
        pytest.skip(f"{src} not here")
    fake = tmp_path / "arduplane"
    fake.write_text("#!/bin/sh\nexit 1\n")
    fake.chmod(0o755)
    r = _run([src, "--binary", fake])
    assert r.returncode == 3
    assert "DO_JUMP repeated forever" in r.stderr and "--time-limit" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


@pytest.mark.sitl
def test_compare_flies_drawn_and_smoothed_and_scores_both(short_file, tmp_path):
    binary = require_sitl()
    out = tmp_path / "out"
    # --no-verify: ArduPlane stores altitudes in whole centimetres, which the densified climb-out
    # does not yet match (issue 11 item 1, landing separately)
    r = _run([short_file, "--binary", binary, "--speedup", SPEEDUP, "--compare", "--no-verify",
              "--tlog", out.with_suffix(".tlog"), "--json", out.with_suffix(".json"),
              "--plot", out.with_suffix(".png")])
    assert r.returncode == 0, r.stderr
    table = r.stdout[r.stdout.index("items held") - 60:]
    assert "drawn" in table and "smoothed" in table and "tracking p50/p95/max" in table
    data = json.loads(out.with_suffix(".json").read_text())
    drawn, smoothed = data["flights"]
    assert (drawn["label"], smoothed["label"]) == ("drawn", "smoothed")
    for f in (drawn, smoothed):
        assert f["end"] == "mission complete"
        assert f["tracking"]["samples"] > 100
        assert f["params"]["ROLL_LIMIT_DEG"] == 45.0
    assert drawn["items_held"] == 5 and smoothed["items_held"] > 5
    # the smoothed flight flew what process saved with -o (at the vehicle's precision)
    saved = read_mission(tmp_path / "out-smoothed.waypoints")
    from uavspline.mavlink.logs import read_tlog

    log = read_tlog(tmp_path / "out-smoothed.tlog")
    held = [t.mission for t in log.downloads if t.mission is not None][-1]
    assert len(held) == len(saved)
    for a, b in zip(held.items[1:], saved.items[1:]):
        assert (a.command, round(a.lat_deg * 1e7), round(a.lon_deg * 1e7)) == \
            (b.command, round(b.lat_deg * 1e7), round(b.lon_deg * 1e7))
        assert abs(a.alt_m - b.alt_m) <= 0.01
    assert out.with_suffix(".png").stat().st_size > 10_000
    # the log is the product's ordinary input: logcheck scores it
    lc = subprocess.run([sys.executable, "-m", "uavspline", "logcheck", str(tmp_path / "out-drawn.tlog")],
                        cwd=REPO, capture_output=True, text=True, timeout=120,
                        env={**os.environ, "PYTHONPATH": str(REPO)})
    assert lc.returncode == 0, lc.stderr
    assert "distance to path" in lc.stdout
    # the smoothed flight's log holds the drawn mission (uploaded) and the smoothed one (put
    # there by process over SERIAL1, read back): logcheck scores the flight against the latter
    rep = tmp_path / "lc-smoothed.json"
    lc = subprocess.run([sys.executable, "-m", "uavspline", "logcheck", str(tmp_path / "out-smoothed.tlog"),
                         "--report", str(rep)],
                        cwd=REPO, capture_output=True, text=True, timeout=120,
                        env={**os.environ, "PYTHONPATH": str(REPO)})
    assert lc.returncode == 0, lc.stderr
    segs = json.loads(rep.read_text())["segments"]
    assert segs and all(s["held_mission"]["items"] == len(saved) for s in segs)
    assert sum(s["samples"] for s in segs) == pytest.approx(smoothed["tracking"]["samples"], rel=0.2)


def _children(pid: int) -> list[int]:
    out = subprocess.run(["ps", "-o", "pid=", "--ppid", str(pid)], capture_output=True, text=True).stdout
    return [int(x) for x in out.split()]


@pytest.mark.sitl
def test_ctrl_c_during_a_compare_ends_both_flights_and_leaves_no_sitl(short_file):
    import signal
    import time

    binary = require_sitl()
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    proc = subprocess.Popen([sys.executable, "-m", "uavspline", "sitl", str(short_file), "--binary", str(binary),
                             "--speedup", "5", "--compare", "--no-verify", "-q"], cwd=REPO, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            # Ctrl-C's default in the child: a test run started in the background
                            # without job control inherits SIGINT ignored, and Python keeps it so
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        deadline = time.monotonic() + 60
        sitls: list[int] = []
        while len(sitls) < 2 and time.monotonic() < deadline:  # both instances booted
            sitls = _children(proc.pid)
            time.sleep(0.2)
        assert len(sitls) == 2, proc.stderr.read() if proc.poll() is not None else sitls
        time.sleep(6)  # into the flights, or still in process's upload
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    last = err.strip().splitlines()[-1]
    # in flight: interrupted (130); in process's upload: process restores the vehicle's mission
    # and says so (its exit 20), as it does when run alone
    assert (proc.returncode, last) == (130, "uavspline: interrupted") or (
        proc.returncode == 20 and "interrupted (Ctrl-C)" in last and "restored and verified" in last), err
    assert "Traceback" not in err
    for pid in sitls:
        assert not os.path.exists(f"/proc/{pid}") or open(f"/proc/{pid}/stat").read().split(")")[-1].split()[0] == "Z"
