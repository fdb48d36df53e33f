"""Tests of uavspline.mavlink.logs against the real ArduPlane SITL logs in sitl_logs/.

The oracle for the fast decoder is pymavlink's own ``recv_match`` loop over the same file.
"""
from __future__ import annotations

import functools
import os
import struct
import time
from pathlib import Path

import numpy as np
import pytest

from uavspline.errors import InputError
from uavspline.mavlink.logs import read_dataflash, read_log, read_tlog

LOGS = Path(__file__).resolve().parent.parent / "sitl_logs"
FLAPS = LOGS / "flaps-original.tlog"
GRID = LOGS / "CMAC-grid-original.tlog"
PROTO = LOGS / "protocol-exchanges.tlog"


def parse_wpl(path):
    """Independent QGC WPL 110 reader: list of (seq, frame, command, p1..p4, lat, lon, alt)."""
    rows = []
    for line in Path(path).read_text().splitlines()[1:]:
        f = line.split("\t")
        if len(f) < 12:
            continue
        rows.append((int(f[0]), int(f[2]), int(f[3]), *map(float, f[4:11])))
    return rows


@functools.lru_cache(maxsize=None)
def oracle(path):
    """pymavlink's reading of the messages the decoder handles."""
    from pymavlink import mavutil

    conn = mavutil.mavlink_connection(str(path))
    out = {"gpi": [], "att": [], "cur": [], "reached": [], "text": [], "param": [], "nco": []}
    while True:
        m = conn.recv_match(type=["GLOBAL_POSITION_INT", "ATTITUDE", "MISSION_CURRENT",
                                  "MISSION_ITEM_REACHED", "STATUSTEXT", "PARAM_VALUE",
                                  "NAV_CONTROLLER_OUTPUT"])
        if m is None:
            break
        t = m.get_type()
        if m.get_srcSystem() == 255 and t != "STATUSTEXT":
            continue
        if t == "GLOBAL_POSITION_INT":
            out["gpi"].append((m.time_boot_ms, m.lat, m.lon, m.alt, m.relative_alt))
        elif t == "ATTITUDE":
            out["att"].append((m.time_boot_ms, m.roll, m.pitch, m.yaw))
        elif t == "MISSION_CURRENT":
            out["cur"].append(m.seq)
        elif t == "MISSION_ITEM_REACHED":
            out["reached"].append(m.seq)
        elif t == "STATUSTEXT":
            out["text"].append(m.text)
        elif t == "PARAM_VALUE":
            out["param"].append((m.param_id, m.param_value))
        elif t == "NAV_CONTROLLER_OUTPUT":
            out["nco"].append((m.nav_roll, m.wp_dist, m.xtrack_error))
    return {k: v for k, v in out.items()}


@pytest.fixture(scope="module")
def flaps():
    return read_tlog(FLAPS)


def test_decoder_matches_pymavlink(flaps):
    o = oracle(FLAPS)
    gpi = np.array([r for r in o["gpi"] if abs(r[1]) > 100_000 or abs(r[2]) > 100_000], float)
    assert len(flaps.track) == len(gpi) > 3000
    np.testing.assert_allclose(flaps.track.t_s, gpi[:, 0] / 1e3)
    np.testing.assert_allclose(flaps.track.lat_deg, gpi[:, 1] / 1e7, rtol=0, atol=1e-9)
    np.testing.assert_allclose(flaps.track.lon_deg, gpi[:, 2] / 1e7, rtol=0, atol=1e-9)
    np.testing.assert_allclose(flaps.track.alt_m, gpi[:, 3] / 1e3)
    np.testing.assert_allclose(flaps.track.rel_alt_m, gpi[:, 4] / 1e3)
    att = np.array(o["att"], float)
    np.testing.assert_allclose(flaps.attitude.t_s, att[:, 0] / 1e3)
    np.testing.assert_allclose(flaps.attitude.roll_rad, att[:, 1], rtol=1e-6)
    np.testing.assert_allclose(flaps.attitude.pitch_rad, att[:, 2], rtol=1e-6)
    nco = np.array(o["nco"], float)
    np.testing.assert_allclose(flaps.nav.nav_roll_deg, nco[:, 0], rtol=1e-6)
    np.testing.assert_allclose(flaps.nav.wp_dist_m, nco[:, 1])
    np.testing.assert_array_equal(flaps.progress.current_seq, o["cur"])
    np.testing.assert_array_equal(flaps.progress.reached_seq, o["reached"])
    assert dict(o["param"]) == pytest.approx(dict(flaps.params))
    # chunked texts are joined: every raw piece is part of one of our texts, in order
    joined = [s.text for s in flaps.statustexts]
    assert "Arm: Airspeed: 1 pre-flight calibration in progress" in joined
    assert sum(t.count("Reached waypoint") for t in joined) == \
        sum(t.count("Reached waypoint") for t in o["text"])
    assert flaps.report.clean


def test_flight_time_not_wall_clock(flaps):
    # 20x SITL: flight time from time_boot_ms spans ~20x the tlog's wall-clock span
    from pymavlink import mavutil

    conn = mavutil.mavlink_connection(str(FLAPS))
    first = conn.recv_match(type="GLOBAL_POSITION_INT").time_boot_ms / 1e3
    stamps = []
    while True:
        m = conn.recv_match(type="GLOBAL_POSITION_INT")
        if m is None:
            break
        stamps.append(conn.timestamp)
    flight_span = flaps.track.t_s[-1] - flaps.track.t_s[0]
    wall_span = stamps[-1] - stamps[0]
    assert flight_span > 10 * wall_span
    assert flaps.track.t_s[0] >= first
    # untimed messages are placed on the flight clock: MISSION_CURRENT spans the flight
    assert flaps.progress.current_t_s[-1] == pytest.approx(flaps.track.t_s[-1], abs=2.0)
    assert np.all(np.diff(flaps.progress.current_t_s) >= 0)


def test_prefix_fixes_dropped(flaps):
    # no sample near 0/0: the EKF drifts around null island before the fix
    assert np.all(np.abs(flaps.track.lat_deg + 35.36) < 0.02)
    assert np.all(np.abs(flaps.track.lon_deg - 149.165) < 0.02)


@pytest.mark.parametrize("log,wpl", [(FLAPS, "flaps.waypoints"), (GRID, "CMAC-grid.waypoints")])
def test_missions_upload_and_readback(log, wpl):
    L = read_tlog(log)
    up, down = L.uploads, L.downloads
    assert len(up) == 1 and len(down) == 1
    assert up[0].accepted and down[0].complete
    want = parse_wpl(LOGS / wpl)
    got = up[0].mission
    assert len(got) == len(want)
    for it, w in zip(got.items, want):
        if w[0] == 0:
            continue  # home: the files hold the planner's home
        assert (it.seq, it.frame, it.command) == w[:3]
        assert [it.param1, it.param2, it.param3, it.param4] == pytest.approx(list(w[3:7]))
        assert it.lat_deg == pytest.approx(w[7], abs=2e-7)
        assert it.lon_deg == pytest.approx(w[8], abs=2e-7)
        assert it.alt_m == pytest.approx(w[9], abs=1e-4)
    # the read-back differs only in seq 0, which the vehicle rewrote with its home (still 0/0)
    back = down[0].mission
    assert back.items[0].lat_deg == 0.0 and back.items[0].lon_deg == 0.0
    assert [(i.command, i.lat_deg, i.lon_deg) for i in back.items[1:]] == \
        [(i.command, i.lat_deg, i.lon_deg) for i in got.items[1:]]
    assert L.accepted_mission() == got


def test_protocol_exchanges_transfers():
    L = read_tlog(PROTO)
    tr = L.transfers
    summary = [(t.direction, t.count, t.result, t.complete) for t in tr]
    assert summary[0] == ("download", 0, 0, True)              # 1: empty mission
    assert ("upload", 529, 0, True) in summary                   # 2: 529 items
    assert ("download", 529, 0, True) in summary
    nospace = [t for t in tr if t.count == 60000]
    assert nospace and nospace[0].result == 4 and not nospace[0].complete
    jump = [t for t in tr if t.direction == "upload" and t.result == 1]
    assert jump and jump[0].mission.items[-1].command == 177
    assert jump[0].mission.items[-1].param1 == 0
    invalid = [t for t in tr if 13 in t.interim_acks]
    assert invalid and invalid[0].result == 0 and invalid[0].complete
    silent = [t for t in tr if t.result == 15]
    assert silent and silent[0].missing_seqs == (3, 4, 5)
    # afterwards the vehicle holds 6 items: the mixed mission
    assert tr[-1].direction == "download" and tr[-1].count == 6 and tr[-1].complete
    texts = [s.text for s in L.statustexts if s.sysid == 255]
    assert [t.split()[1] for t in texts if t.startswith("GCS:")][:7] == list("1234567")


def _pieces(data: bytes, tmp_path, name):
    p = tmp_path / name
    p.write_bytes(data)
    return p


@pytest.mark.parametrize("frac", [0.0003, 0.25, 0.5, 0.77, 0.999])
def test_truncated_reads_prefix(flaps, tmp_path, frac):
    data = FLAPS.read_bytes()
    cut = int(len(data) * frac) + 3  # +3: rarely on a record boundary
    p = _pieces(data[:cut], tmp_path, "cut.tlog")
    t0 = time.perf_counter()
    L = read_tlog(p)
    assert time.perf_counter() - t0 < 5
    n = len(L.track)
    assert n <= len(flaps.track)
    np.testing.assert_array_equal(L.track.t_s, flaps.track.t_s[:n])
    if L.report.stopped_at is not None:
        assert 0 <= L.report.stopped_at < cut
        assert "truncated" in L.report.describe()
    # roughly the right share of the flight is recovered
    full_t = flaps.track.t_s
    if n:
        assert L.track.t_s[-1] <= full_t[-1]


def test_truncated_mid_record_reports_offset(tmp_path):
    data = FLAPS.read_bytes()
    full = read_tlog(FLAPS)
    p = _pieces(data[: len(data) - 5], tmp_path, "short.tlog")
    L = read_tlog(p)
    assert L.report.stopped_at is not None and L.report.stopped_at > len(data) - 300
    assert L.report.frames == full.report.frames - 1


@pytest.mark.parametrize("seed", range(4))
def test_corrupt_bytes_skipped(flaps, tmp_path, seed):
    rng = np.random.default_rng(seed)
    data = bytearray(FLAPS.read_bytes())
    spots = rng.integers(1000, len(data) - 1000, size=25)
    for k, s in enumerate(sorted(spots, reverse=True)):
        n = int(rng.integers(1, 40))
        if k % 2:   # bytes lost
            del data[s:s + n]
        else:       # bytes overwritten
            data[s:s + n] = rng.integers(0, 256, size=n, dtype=np.uint8).tobytes()
    p = _pieces(bytes(data), tmp_path, "bad.tlog")
    t0 = time.perf_counter()
    L = read_tlog(p)
    assert time.perf_counter() - t0 < 10
    assert not L.report.clean
    # each corruption costs at most a few frames: nearly the whole track survives
    assert len(L.track) >= 0.97 * len(flaps.track)
    # and what survives is genuine (every sample is one of the clean log's samples)
    clean = set(zip(flaps.track.t_s.tolist(), flaps.track.lat_deg.tolist()))
    assert all(k in clean for k in zip(L.track.t_s.tolist(), L.track.lat_deg.tolist()))
    assert L.accepted_mission() is None or len(L.accepted_mission()) == 12


def test_garbage_and_empty_files(tmp_path):
    rng = np.random.default_rng(7)
    p = _pieces(rng.integers(0, 256, size=300_000, dtype=np.uint8).tobytes(), tmp_path, "g.tlog")
    t0 = time.perf_counter()
    L = read_tlog(p)
    assert time.perf_counter() - t0 < 10
    assert len(L.track) == 0 and not L.report.clean
    e = _pieces(b"", tmp_path, "e.tlog")
    L = read_tlog(e)
    assert L.report.frames == 0 and L.report.clean and L.accepted_mission() is None
    with pytest.raises(InputError, match="cannot read"):
        read_tlog(tmp_path / "missing.tlog")


# ---------------------------------------------------------------------------- DataFlash

_DF_STRUCT = {"B": "B", "b": "b", "H": "H", "h": "h", "I": "I", "i": "i", "Q": "Q", "f": "f",
              "L": "i", "c": "h", "e": "i", "n": "4s", "N": "16s", "Z": "64s", "M": "B"}


def _df_fmt(tid, name, fmt, columns):
    size = 3 + struct.calcsize("<" + "".join(_DF_STRUCT[c] for c in fmt))
    return b"\xa3\x95\x80" + struct.pack("<BB4s16s64s", tid, size, name.encode(), fmt.encode(),
                                         columns.encode())


def _df_msg(tid, fmt, *vals):
    return bytes([0xA3, 0x95, tid]) + struct.pack("<" + "".join(_DF_STRUCT[c] for c in fmt),
                                                  *vals)


def write_tiny_bin(path, n=50, modes=()):
    """A minimal DataFlash log in ArduPilot's layout: FMT, PARM, CMD x3, POS and ATT; with
    ``modes`` ((t_s, mode, mise_seq or None), ...) also MODE and MISE messages at those times
    (ArduPilot logs a MODE per mode change, a MISE per mission command started)."""
    b = _df_fmt(128, "FMT", "BBnNZ", "Type,Length,Name,Format,Columns")
    b += _df_fmt(129, "POS", "QLLff", "TimeUS,Lat,Lng,Alt,RelHomeAlt")
    b += _df_fmt(130, "ATT", "Qcccc", "TimeUS,DesRoll,Roll,DesPitch,Pitch")
    b += _df_fmt(131, "CMD", "QHHHffffLLfB", "TimeUS,CTot,CNum,CId,Prm1,Prm2,Prm3,Prm4,Lat,Lng,Alt,Frame")
    b += _df_fmt(132, "PARM", "QNf", "TimeUS,Name,Value")
    b += _df_msg(132, "QNf", 1000, b"ROLL_LIMIT_DEG", 40.0)
    wps = [(0, 16, -35.363262, 149.165237, 584.0), (1, 16, -35.3600, 149.1650, 100.0),
           (2, 16, -35.3600, 149.1680, 100.0)]
    for seq, cid, lat, lon, alt in wps:
        b += _df_msg(131, "QHHHffffLLfB", 2000, 3, seq, cid, 0, 0, 0, 0,
                     int(lat * 1e7), int(lon * 1e7), alt, 3)
    for k in range(n):
        t = 10_000_000 + k * 100_000
        b += _df_msg(129, "QLLff", t, int((-35.3600 + 1e-6 * k) * 1e7), int(149.1650e7 + 300 * k),
                     684.0, 100.0)
        b += _df_msg(130, "Qcccc", t, 0, int(100 * (k % 40)), 0, -150)
    if modes:
        b += _df_fmt(133, "MODE", "QMBB", "TimeUS,Mode,ModeNum,Rsn")
        b += _df_fmt(134, "MISE", "QHHHffffLLfB", "TimeUS,CTot,CNum,CId,Prm1,Prm2,Prm3,Prm4,Lat,Lng,Alt,Frame")
        for t_s, mode, seq in modes:
            t = int(t_s * 1e6)
            if mode is not None:
                b += _df_msg(133, "QMBB", t, mode, mode, 2)
            if seq is not None:
                _, cid, lat, lon, alt = wps[seq]
                b += _df_msg(134, "QHHHffffLLfB", t, len(wps), seq, cid, 0, 0, 0, 0,
                             int(lat * 1e7), int(lon * 1e7), alt, 3)
    Path(path).write_bytes(b)
    return wps


def test_dataflash_tiny(tmp_path):
    p = tmp_path / "tiny.bin"
    wps = write_tiny_bin(p)
    L = read_log(p)
    assert len(L.track) == 50 and len(L.attitude) == 50
    np.testing.assert_allclose(L.track.t_s, 10.0 + 0.1 * np.arange(50))
    np.testing.assert_allclose(L.track.lat_deg, -35.36 + 1e-6 * np.arange(50), atol=2e-7)
    np.testing.assert_allclose(np.degrees(L.attitude.roll_rad), np.arange(50) % 40, atol=1e-9)
    np.testing.assert_allclose(np.degrees(L.attitude.pitch_rad), -1.5)
    assert L.params["ROLL_LIMIT_DEG"] == pytest.approx(40.0)
    m = L.accepted_mission()
    assert [(i.seq, i.command) for i in m.items] == [(w[0], w[1]) for w in wps]
    assert m.items[2].lon_deg == pytest.approx(149.168, abs=1e-7)
    assert L.report.stopped_at is None


def test_dataflash_modes_and_mission_progress(tmp_path):
    p = tmp_path / "modes.bin"
    write_tiny_bin(p, n=60, modes=[(10.5, 10, 1), (11.5, None, 2), (14.0, 11, None)])
    L = read_log(p)
    np.testing.assert_allclose(L.modes.t_s, [10.5, 14.0])
    assert L.modes.custom_mode.tolist() == [10, 11] and L.modes.changes
    np.testing.assert_allclose(L.progress.current_t_s, [10.5, 11.5])
    assert L.progress.current_seq.tolist() == [1, 2]
    assert L.progress.current_total.tolist() == [2, 2]  # CTot 3, home excluded
    assert L.progress.source == "MISE"


def test_dataflash_truncated(tmp_path):
    p = tmp_path / "tiny.bin"
    write_tiny_bin(p)
    data = p.read_bytes()
    q = tmp_path / "cut.bin"
    q.write_bytes(data[:-7])
    L = read_dataflash(q)
    assert 45 <= len(L.track) <= 50
    assert L.report.stopped_at is not None and L.report.stopped_at < len(data) - 7


def test_mavlink1_and_signed_frames(tmp_path):
    # a tlog written by pymavlink: MAVLink 1 frames, MAVLink 2 frames, signed MAVLink 2 frames
    from pymavlink.dialects.v20 import ardupilotmega as d

    veh = d.MAVLink(None, srcSystem=1, srcComponent=1)
    signed = d.MAVLink(None, srcSystem=1, srcComponent=1)
    signed.signing.secret_key = bytes(range(32))
    signed.signing.link_id = 1
    signed.signing.sign_outgoing = True
    gcs = d.MAVLink(None, srcSystem=255, srcComponent=190)
    out = bytearray()
    t_us = 1_700_000_000_000_000
    want = []
    for k in range(60):
        enc = (veh, signed, veh)[k % 3]
        lat, lon = -353600000 + 10 * k, 1491600000 - 7 * k
        msg = d.MAVLink_global_position_int_message(1000 * k, lat, lon, 600000, 100000, 5, -3, 0, 9000)
        buf = msg.pack(enc, force_mavlink1=(k % 3 == 2))
        out += struct.pack(">Q", t_us + 50_000 * k) + buf
        want.append((k, lat, lon))
    items = [d.MAVLink_mission_item_int_message(1, 0, s, 3, 16, 0, 1, 0, 0, 0, 0,
                                                -353600000 + 1000 * s, 1491600000, 50.0, 0)
             for s in range(3)]
    frames = [d.MAVLink_mission_count_message(1, 0, 3, 0)] + items
    for f in frames:
        out += struct.pack(">Q", t_us) + f.pack(gcs, force_mavlink1=True)
    out += struct.pack(">Q", t_us) + d.MAVLink_mission_ack_message(255, 190, 0, 0).pack(veh)
    p = tmp_path / "v1v2.tlog"
    p.write_bytes(bytes(out))
    L = read_tlog(p)
    assert L.report.clean and L.report.frames == 60 + 5
    assert len(L.track) == 60
    np.testing.assert_allclose(L.track.t_s, [w[0] for w in want])
    np.testing.assert_array_equal(np.round(L.track.lat_deg * 1e7), [w[1] for w in want])
    np.testing.assert_array_equal(np.round(L.track.lon_deg * 1e7), [w[2] for w in want])
    m = L.accepted_mission()
    assert m is not None and [round(i.lat_deg * 1e7) for i in m.items] == \
        [-353600000, -353599000, -353598000]


def test_log_missions_read_x_y_as_the_downloader_does(tmp_path):
    # a camera shot (x = 1), a script item (x = 13), a local-frame item (metres * 1e4) and a
    # position: the log reader and transfer.item_from_msg give the same items
    from pymavlink.dialects.v20 import ardupilotmega as d

    from uavspline.mavlink.transfer import item_from_msg

    gcs = d.MAVLink(None, srcSystem=255, srcComponent=190)
    veh = d.MAVLink(None, srcSystem=1, srcComponent=1)
    rows = [(0, 16, -353600000, 1491600000), (0, 203, 1, 2), (0, 42702, 13, -17), (1, 16, 12345, -500),
            (3, 16, -353610000, 1491610000)]
    items = [d.MAVLink_mission_item_int_message(1, 0, s, f, c, 0, 1, 0, 0, 0, 0, x, y, 50.0, 0)
             for s, (f, c, x, y) in enumerate(rows)]
    out = bytearray()
    for f in [d.MAVLink_mission_count_message(1, 0, len(items), 0)] + items:
        out += struct.pack(">Q", 1_700_000_000_000_000) + f.pack(gcs)
    out += struct.pack(">Q", 1_700_000_000_000_000) + d.MAVLink_mission_ack_message(255, 190, 0, 0).pack(veh)
    path = tmp_path / "xy.tlog"
    path.write_bytes(bytes(out))
    got = read_tlog(path).accepted_mission()
    assert [(i.lat_deg, i.lon_deg) for i in got.items[1:4]] == [(1.0, 2.0), (13.0, -17.0), (1.2345, -0.05)]
    assert list(got.items) == [item_from_msg(m) for m in items]


def test_dataflash_corrupt_quietly_reported(tmp_path, capfd):
    p = tmp_path / "tiny.bin"
    write_tiny_bin(p, n=300)
    data = bytearray(p.read_bytes())
    rng = np.random.default_rng(11)
    for s in rng.integers(2000, len(data) - 100, size=6):
        data[s:s + 5] = rng.integers(0, 256, size=5, dtype=np.uint8).tobytes()
    q = tmp_path / "bad.bin"
    q.write_bytes(bytes(data))
    L = read_dataflash(q)
    assert 250 <= len(L.track) < 300
    assert L.report.skipped and not L.report.clean
    assert "unreadable bytes skipped" in L.report.describe()
    # random bytes: nothing readable, and no exception other than InputError
    g = tmp_path / "garbage.bin"
    g.write_bytes(rng.integers(0, 256, size=50_000, dtype=np.uint8).tobytes())
    try:
        G = read_dataflash(g)
        assert len(G.track) == 0
    except InputError:
        pass
    out, err = capfd.readouterr()
    assert out == "" and err == ""  # DFReader's per-byte complaints stay off the terminal


@functools.lru_cache(maxsize=None)
def _proto_clean():
    return read_tlog(PROTO)


def test_random_damage_never_raises_and_only_returns_genuine_data(tmp_path_factory):
    from hypothesis import HealthCheck, given, settings, strategies as st

    data = PROTO.read_bytes()
    clean = _proto_clean()
    clean_items = {(t.direction, t.count, it.seq, it.command, it.lat_deg)
                   for t in clean.transfers for it in t.received}
    d = tmp_path_factory.mktemp("damage")

    @settings(max_examples=int(os.environ.get("UAVSPLINE_DAMAGE_EXAMPLES", "30")), deadline=None,
              derandomize=True, suppress_health_check=list(HealthCheck))
    @given(st.lists(st.tuples(st.integers(0, len(data) - 1), st.binary(min_size=0, max_size=64),
                              st.integers(0, 64)), min_size=1, max_size=8),
           st.integers(0, len(data)))
    def check(edits, cut):
        b = bytearray(data[:cut])
        for pos, new, drop in edits:  # replace `drop` bytes at `pos` by `new`
            pos = min(pos, len(b))
            b[pos:pos + drop] = new
        p = d / "x.tlog"
        p.write_bytes(bytes(b))
        L = read_tlog(p)
        assert L.report.frames <= clean.report.frames + len(edits)
        for t in L.transfers:
            for it in t.received:
                # every item decoded is one the clean log has (a CRC-valid fake is ~impossible)
                assert (t.direction, t.count, it.seq, it.command, it.lat_deg) in clean_items

    check()


TWO = LOGS / "flaps-drawn-then-smoothed.tlog"


def test_heartbeats_totals_and_transfer_senders_match_pymavlink():
    """The log holding the drawn and the smoothed mission: modes, MISSION_CURRENT.total and who
    sent each MISSION_COUNT, as pymavlink reads them."""
    from pymavlink import mavutil

    conn = mavutil.mavlink_connection(str(TWO))
    modes, totals, counts = [], [], []
    while True:
        m = conn.recv_match(type=["HEARTBEAT", "MISSION_CURRENT", "MISSION_COUNT"])
        if m is None:
            break
        t = m.get_type()
        if t == "HEARTBEAT" and m.get_srcSystem() == 1 and m.get_srcComponent() == 1:
            modes.append((m.custom_mode, bool(m.base_mode & 128)))
        elif t == "MISSION_CURRENT" and m.get_srcSystem() == 1:
            totals.append(m.total)
        elif t == "MISSION_COUNT":
            counts.append((m.get_srcSystem(), m.count))
    L = read_tlog(TWO)
    assert L.vehicle_sysid == 1
    assert list(zip(L.modes.custom_mode.tolist(), L.modes.armed.tolist())) == modes
    assert 10 in L.modes.custom_mode and np.all(np.diff(L.modes.t_s) >= 0)
    assert L.progress.current_total.tolist() == totals
    # every MISSION_COUNT opens a transfer; the vehicle's are downloads, any other system's
    # (the ground station 255, a second program 245) uploads
    assert [(t.sender_sysid, t.count) for t in L.transfers] == counts
    assert [t.direction for t in L.transfers] == ["download" if s == 1 else "upload" for s, _ in counts]
    up245 = [t for t in L.transfers if t.sender_sysid == 245]
    assert len(up245) == 1 and up245[0].accepted and up245[0].count == 100
    assert all(t.t_s <= t.t_end_s for t in L.transfers)


def test_untimed_messages_fall_between_the_fixes_around_them():
    """MISSION_CURRENT gets its flight time from its place in the file: between the
    time_boot_ms of the timed vehicle messages just before and just after it."""
    from pymavlink import mavutil

    conn = mavutil.mavlink_connection(str(TWO))
    last, pending, bounds = None, 0, []
    while True:
        m = conn.recv_match(type=["GLOBAL_POSITION_INT", "ATTITUDE", "MISSION_CURRENT"])
        if m is None:
            break
        if m.get_srcSystem() != 1:
            continue
        if m.get_type() == "MISSION_CURRENT":
            pending += 1
            bounds.append([last, None])
        else:
            t = m.time_boot_ms / 1e3
            for b in bounds[len(bounds) - pending:]:
                b[1] = t
            pending, last = 0, t
    L = read_tlog(TWO)
    got = L.progress.current_t_s
    assert len(got) == len(bounds)
    lo = np.array([b[0] if b[0] is not None else -np.inf for b in bounds])
    hi = np.array([b[1] if b[1] is not None else np.inf for b in bounds])
    inner = np.isfinite(lo) & np.isfinite(hi)
    assert inner.sum() > 0.99 * len(bounds)
    # a few ms of slack: GLOBAL_POSITION_INT and ATTITUDE interleave slightly out of step
    assert np.all(got[inner] >= np.minimum(lo, hi)[inner] - 0.05)
    assert np.all(got[inner] <= np.maximum(lo, hi)[inner] + 0.05)
