"""The ``uavspline logcheck`` command on the real ArduPlane SITL logs in sitl_logs/.

The oracle is a naive scoring written here from ``fidelity.md`` alone: pymavlink's own
``recv_match`` reading of the log, the vehicle's last complete read-back (MISSION_ITEM_INT sent
by system 1) before each AUTO run of HEARTBEATs, pyproj's aeqd projection, and a brute-force
point-to-segment distance. It shares no code with uavspline's reader, segmenter or scorer.
"""
from __future__ import annotations

import functools
import json
import struct
from pathlib import Path

import numpy as np
import pytest

from uavspline.cli import main

LOGS = Path(__file__).resolve().parent.parent / "sitl_logs"
FLAPS = str(LOGS / "flaps-original.tlog")
TWO = LOGS / "flaps-drawn-then-smoothed.tlog"

POSITIONED = {16, 17, 18, 19, 21, 22, 31, 189}


# ------------------------------------------------------------------------------ the oracle

@functools.lru_cache(maxsize=None)
def naive_segments(path):
    """Score every AUTO run of a log as fidelity.md says, the simple way.

    Returns a list of dicts: items (held mission size), samples, p50, p95, max, sat.
    """
    from pymavlink import mavutil
    from pyproj import Proj

    conn = mavutil.mavlink_connection(str(path))
    now = None           # flight time: time_boot_ms of the last timed vehicle message
    sets, current_set = [], None
    hb, cur, gpi, att, params = [], [], [], [], {}
    while True:
        m = conn.recv_match()
        if m is None:
            break
        t, src = m.get_type(), m.get_srcSystem()
        if src != 1:
            continue
        if t in ("GLOBAL_POSITION_INT", "ATTITUDE"):
            now = m.time_boot_ms / 1e3
        if t == "GLOBAL_POSITION_INT" and (abs(m.lat) > 100_000 or abs(m.lon) > 100_000):
            gpi.append((now, m.lat / 1e7, m.lon / 1e7))
        elif t == "ATTITUDE":
            att.append((now, m.roll))
        elif t == "HEARTBEAT" and m.get_srcComponent() == 1 and now is not None:
            hb.append((now, m.custom_mode))
        elif t == "MISSION_CURRENT" and now is not None:
            cur.append((now, m.seq))
        elif t == "PARAM_VALUE":
            params[m.param_id] = m.param_value
        elif t == "MISSION_COUNT":
            current_set = {"count": m.count, "items": {}}
        elif t == "MISSION_ITEM_INT" and current_set is not None:
            current_set["items"][m.seq] = (m.command, m.x / 1e7, m.y / 1e7)
            if len(current_set["items"]) == current_set["count"]:
                sets.append((now or 0.0, [current_set["items"][s]
                                          for s in range(current_set["count"])]))
                current_set = None
    end = gpi[-1][0]
    runs, start = [], None
    for k, (t, mode) in enumerate(hb):
        if mode == 10 and start is None:
            start = t
        if start is not None and (mode != 10 or k == len(hb) - 1):
            runs.append((start, hb[k - 1][0] if mode != 10 else max(t, end)))
            start = None
    limit = params.get("ROLL_LIMIT_DEG", 45.0)
    gpi, att, cur = np.array(gpi), np.array(att), np.array(cur)
    out = []
    for a, b in runs:
        held = [items for t, items in sets if t <= a][-1]
        pos = [(s, lat, lon) for s, (c, lat, lon) in enumerate(held)
               if s >= 1 and c in POSITIONED and (lat, lon) != (0.0, 0.0)]
        land = min(s for s, (c, _, _) in enumerate(held) if c in (21, 189))
        proj = Proj(proj="aeqd", lat_0=pos[0][1], lon_0=pos[0][2], datum="WGS84", units="m")
        V = np.column_stack(proj([p[2] for p in pos], [p[1] for p in pos]))
        c = cur[(cur[:, 0] >= a) & (cur[:, 0] <= b)]
        i0 = np.flatnonzero(c[:, 1] >= pos[1][0])[0]
        t0 = c[i0, 0]
        after = np.flatnonzero(c[i0:, 1] >= land)
        t1 = c[i0 + after[0], 0] if after.size else b
        g = gpi[(gpi[:, 0] >= t0) & (gpi[:, 0] <= t1)]
        P = np.column_stack(proj(g[:, 2], g[:, 1]))
        best = np.full(len(P), np.inf)
        for A, B in zip(V[:-1], V[1:]):
            d = B - A
            u = np.clip(((P - A) @ d) / (d @ d), 0, 1)
            best = np.minimum(best, np.hypot(*(P - A - u[:, None] * d).T))
        r = np.degrees(np.abs(att[(att[:, 0] >= t0) & (att[:, 0] <= t1), 1]))
        out.append({"items": len(held), "samples": len(P), "p50": np.percentile(best, 50),
                    "p95": np.percentile(best, 95), "max": best.max(),
                    "sat": float(np.mean(r >= 0.95 * limit))})
    return out


def naive_fidelity(path, wpl, t0, t1):
    """fidelity.md's closest approach and leg-along-line share, the simple way: the drawn route
    from a .waypoints file read here, the log's fixes in [t0, t1] (time_boot_ms) by pymavlink,
    pyproj aeqd, and a loop over the track's segments."""
    from pymavlink import mavutil
    from pyproj import Proj

    rows = []
    for line in Path(wpl).read_text().splitlines()[1:]:
        f = line.split("\t")
        if len(f) >= 12:
            rows.append((int(f[0]), int(f[3]), float(f[8]), float(f[9])))
    pos = [r for r in rows[1:] if r[1] in POSITIONED and (r[2], r[3]) != (0.0, 0.0)]
    first_nav = next(r for r in rows[1:] if r[1] < 95)
    route = ([rows[0]] if first_nav[1] == 22 else []) + [r for r in pos if r[1] != 22]
    proj = Proj(proj="aeqd", lat_0=pos[0][2], lon_0=pos[0][3], datum="WGS84", units="m")
    R = np.column_stack(proj([r[3] for r in route], [r[2] for r in route]))
    conn = mavutil.mavlink_connection(str(path))
    fixes = []
    while True:
        m = conn.recv_match(type="GLOBAL_POSITION_INT")
        if m is None:
            break
        if m.get_srcSystem() == 1 and t0 <= m.time_boot_ms / 1e3 <= t1 and abs(m.lat) > 100_000:
            fixes.append((m.lon / 1e7, m.lat / 1e7))
    T = np.column_stack(proj(*np.array(fixes).T))
    A, B = T[:-1], T[1:]
    D = B - A
    L2 = np.maximum((D * D).sum(1), 1e-12)
    closest = {}
    for r, p in zip(route, R):
        if r[1] in (16, 17, 18, 19, 31) and not (r is route[0] and first_nav[1] == 22):
            u = np.clip(((p - A) * D).sum(1) / L2, 0, 1)
            closest[r[0]] = float(np.min(np.hypot(*(A + u[:, None] * D - p).T)))
    shares = {}
    mid = 0.5 * (A + B)
    for i in range(len(R) - 1):
        a, b = R[i], R[i + 1]
        leg = b - a
        length = float(np.hypot(*leg))
        if length < 200:
            continue
        e = leg / length
        along = (mid - a) @ e
        across = np.abs((mid - a) @ np.array([-e[1], e[0]]))
        seg_len = np.hypot(*D.T)
        cosang = np.abs(D @ e) / np.maximum(seg_len, 1e-12)
        ok = (along >= 0) & (along <= length) & (across <= 10) & (cosang >= np.cos(np.radians(20))) \
            & (seg_len > 0)
        nbins = int(np.ceil(length / 5 - 1e-9))
        hit = np.unique(np.minimum((along[ok] / 5).astype(int), nbins - 1))
        shares[(route[i][0], route[i + 1][0])] = len(hit) / nbins
    return closest, shares


# ------------------------------------------------------------------------------ log editing

def records(path):
    """(timestamp bytes + frame bytes, msgid, sysid) of every record of a tlog (MAVLink 2)."""
    data = Path(path).read_bytes()
    out, i = [], 0
    while i + 18 <= len(data):
        assert data[i + 8] == 0xFD
        n = 8 + 12 + data[i + 9] + (13 if data[i + 10] & 1 else 0)
        out.append((data[i:i + n], int.from_bytes(data[i + 15:i + 18], "little"), data[i + 13]))
        i += n
    return out


def write_without(path, out, drop):
    """Copy a tlog leaving out the records ``drop(k, msgid, sysid, payload_record)`` names."""
    recs = records(path)
    Path(out).write_bytes(b"".join(r for k, (r, mid, sid) in enumerate(recs)
                                   if not drop(k, mid, sid, r)))
    return str(out)


_MISSION_IDS = {39, 40, 44, 47, 51, 73, 43}   # ITEM, REQUEST, COUNT, ACK, REQUEST_INT, ITEM_INT, LIST


def _transfer_ranges(path):
    """Record index ranges [first, last] of each mission transfer (MISSION_COUNT to its ACK)."""
    recs = records(path)
    ranges, start = [], None
    for k, (_, mid, sid) in enumerate(recs):
        if mid in (43, 44) and start is None:
            start = k
        if mid == 47 and start is not None:
            # ACK 13 (INVALID_SEQUENCE) is not final: the transfer goes on
            r = recs[k][0]
            ack_type = r[8 + 10 + 2] if r[9] > 2 else 0  # MAVLink 2 trims trailing zeros
            if ack_type != 13:
                ranges.append((start, k))
                start = None
    return ranges


def _score_json(tmp_path, log, *extra):
    rep = tmp_path / "r.json"
    rc = main(["logcheck", str(log), "--report", str(rep), *extra])
    return rc, json.loads(rep.read_text()) if rep.exists() else None


# ------------------------------------------------------------------------------ tests

def test_project_log_matches_the_naive_scoring(capsys, tmp_path):
    rc, data = _score_json(tmp_path, FLAPS)
    assert rc == 0
    (seg,) = data["segments"]
    (want,) = naive_segments(FLAPS)
    assert seg["held_mission"]["items"] == want["items"] == 12
    assert seg["samples"] == pytest.approx(want["samples"], rel=0.01)
    for k in ("p50", "p95", "max"):
        assert seg["distance_m"][k] == pytest.approx(want[k], rel=0.02)
    assert seg["roll_saturation"] == pytest.approx(want["sat"], abs=0.01)
    out = capsys.readouterr().out
    assert "1 AUTO segment(s)" in out and "held mission       12 items, uploaded by system 255" in out
    assert f"scored             {seg['samples']} of {seg['segment_samples']} samples" in out


def test_two_missions_each_segment_scored_against_what_it_held(tmp_path, capsys):
    """Done-when of issue 11: on a log holding the drawn and the smoothed mission, logcheck
    agrees within 10 % with an independent scoring against the smoothed one."""
    rc, data = _score_json(tmp_path, TWO)
    assert rc == 0
    naive = naive_segments(TWO)
    segs = data["segments"]
    assert len(segs) == len(naive) == 2
    drawn, smoothed = segs
    assert drawn["held_mission"]["items"] == naive[0]["items"] == 12
    assert smoothed["held_mission"]["items"] == naive[1]["items"] == 100
    # the smoothed mission went up from a second ground program (system 245): still an upload
    assert smoothed["held_mission"]["uploaded_by_sysid"] == 245
    assert drawn["held_mission"]["uploaded_by_sysid"] == 255
    for got, want in zip(segs, naive):
        assert got["samples"] == pytest.approx(want["samples"], rel=0.02)
        assert got["distance_m"]["p95"] == pytest.approx(want["p95"], rel=0.10)
        assert got["distance_m"]["p50"] == pytest.approx(want["p50"], rel=0.10)
        assert got["roll_saturation"] == pytest.approx(want["sat"], abs=0.02)
    # thousands of samples, not a window cut short by the other mission's landing seq
    assert smoothed["samples"] > 0.7 * smoothed["segment_samples"] > 3000
    out = capsys.readouterr().out
    assert "2 AUTO segment(s)" in out
    assert "100 items, uploaded by system 245" in out and "read back from the vehicle" in out


@pytest.mark.parametrize("log", [FLAPS, TWO], ids=["flaps-original", "drawn-then-smoothed"])
def test_fidelity_to_the_drawn_mission_matches_the_naive_measures(log, tmp_path, capsys):
    """Issue 12: logcheck scores the fidelity measures on the flown track against the drawn
    mission (the first mission in the log, or --original: the same here)."""
    drawn = LOGS / "flaps.waypoints"
    rc, data = _score_json(tmp_path, log)
    assert rc == 0
    assert data["drawn_mission"]["items"] == 12
    assert "the first mission in the log" in data["drawn_mission"]["describe"]
    rc2, data2 = _score_json(tmp_path, log, "--original", str(drawn))
    assert rc2 == 0
    for seg, seg2 in zip(data["segments"], data2["segments"]):
        assert seg["fidelity"] == seg2["fidelity"]  # the log's first mission is flaps.waypoints
        closest, shares = naive_fidelity(log, drawn, *seg["t_s"])
        got = {w["seq"]: w["distance_m"] for w in seg["fidelity"]["waypoints"]}
        assert sorted(got) == sorted(closest)
        for k in got:
            assert got[k] == pytest.approx(closest[k], abs=0.5)
        legs = {(g["from_seq"], g["to_seq"]): g["share"] for g in seg["fidelity"]["legs"]}
        assert sorted(legs) == sorted(shares)
        for k in legs:
            assert legs[k] == pytest.approx(shares[k], abs=0.05)
    out = capsys.readouterr().out
    assert "drawn waypoints    passed within" in out and "flown along their line" in out


def test_smoothed_flight_against_the_drawn_mission(tmp_path):
    # the smoothed flight passes the drawn waypoints closer than the drawn flight itself (its
    # dense waypoints lie on them), but leaves the drawn legs far further (its loops)
    rc, data = _score_json(tmp_path, TWO)
    drawn, smoothed = (s["fidelity"] for s in data["segments"])
    assert smoothed["waypoint_distance_max_m"] < drawn["waypoint_distance_max_m"]
    assert smoothed["excursion_m"] > 3 * drawn["excursion_m"]


def test_plan_override_scores_every_segment_against_it(tmp_path):
    rc, data = _score_json(tmp_path, TWO, "--plan", str(LOGS / "flaps.waypoints"))
    assert rc == 0
    drawn, smoothed = data["segments"]
    assert drawn["held_mission"]["source"] == smoothed["held_mission"]["source"] == "file"
    naive = naive_segments(TWO)
    # segment 1 flew the drawn mission: the same numbers as from the log's own mission
    assert drawn["distance_m"]["p95"] == pytest.approx(naive[0]["p95"], rel=0.10)
    # segment 2 flew the smoothed mission: against the drawn one it strays far more, and its
    # window ends at the drawn mission's landing seq, reached early in the dense mission
    assert smoothed["distance_m"]["p95"] > 2 * naive[1]["p95"]
    assert smoothed["samples"] < 0.5 * naive[1]["samples"]


def test_readback_missing_the_accepted_upload_is_held(tmp_path):
    # leave out the vehicle's read-back of the smoothed mission (the last transfer)
    ranges = _transfer_ranges(TWO)
    a, b = ranges[-1]
    log = write_without(TWO, tmp_path / "no-readback.tlog",
                        lambda k, mid, sid, r: a <= k <= b and mid in _MISSION_IDS)
    rc, data = _score_json(tmp_path, log)
    assert rc == 0
    held = data["segments"][1]["held_mission"]
    assert (held["items"], held["source"], held["sysid"]) == (100, "upload", 245)
    assert data["segments"][1]["distance_m"]["p95"] == pytest.approx(naive_segments(TWO)[1]["p95"],
                                                                     rel=0.10)


def test_upload_whose_ack_was_lost_is_rebuilt_from_its_items(tmp_path):
    # the smoothed upload's final ACK and the read-back are not in the log: the items were all
    # sent, MISSION_CURRENT says the vehicle holds 99 + home: rebuilt from the items seen
    ranges = _transfer_ranges(TWO)
    (ua, ub), (ra, rb) = ranges[-2], ranges[-1]
    log = write_without(TWO, tmp_path / "lost-ack.tlog",
                        lambda k, mid, sid, r: (k == ub and mid == 47)
                        or (ra <= k <= rb and mid in _MISSION_IDS))
    rc, data = _score_json(tmp_path, log)
    assert rc == 0
    held = data["segments"][1]["held_mission"]
    assert (held["items"], held["source"]) == (100, "items")
    assert "MISSION_CURRENT agrees" in held["note"]


def test_mission_changed_outside_the_log_is_refused_not_misscored(tmp_path, capsys):
    # neither the smoothed upload nor its read-back in the log: the last mission the log shows
    # is the drawn one, but MISSION_CURRENT reports 99 items: segment 2 is not scored
    ranges = _transfer_ranges(TWO)
    a, b = ranges[-2][0], ranges[-1][1]
    log = write_without(TWO, tmp_path / "outside.tlog",
                        lambda k, mid, sid, r: a <= k <= b and mid in _MISSION_IDS)
    rc, data = _score_json(tmp_path, log)
    assert rc == 0
    first, second = data["segments"]
    assert first["scored"] and first["held_mission"]["items"] == 12
    assert not second["scored"] and second["held_mission"] is None
    assert "99 items" in second["note"] and "outside this log" in second["note"]
    assert "not scored: the vehicle reports 99 items" in capsys.readouterr().out


def test_no_usable_mission_is_one_line_with_its_own_code(tmp_path, capsys):
    log = write_without(TWO, tmp_path / "no-missions.tlog",
                        lambda k, mid, sid, r: mid in _MISSION_IDS)
    assert main(["logcheck", log]) == 23
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("uavspline: error:")
    assert "no usable mission" in err[0] and "AUTO segment 2" in err[0]


def test_log_without_auto_flight_is_refused(capsys):
    assert main(["logcheck", str(LOGS / "protocol-exchanges.tlog")]) == 23
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "never flies in AUTO" in err[0]


def test_threshold_exit_codes(capsys, tmp_path):
    (want,) = naive_segments(FLAPS)
    below = f"{0.5 * want['p95']:.1f}"
    rc, data = _score_json(tmp_path, FLAPS, "--max-distance", below)
    assert rc == 1
    out = capsys.readouterr().out
    assert f"FAIL: AUTO segment 1: distance p95 {data['segments'][0]['distance_m']['p95']:.1f} m" \
           f" > --max-distance {float(below):g} m" in out
    assert data["passed"] is False and len(data["failures"]) == 1
    assert main(["logcheck", FLAPS, "--max-roll-saturation", f"{0.5 * want['sat']:.3f}"]) == 1
    assert main(["logcheck", FLAPS, "--max-distance", f"{2 * want['p95']:.1f}",
                 "--max-roll-saturation", f"{min(1.0, 2 * want['sat']):.3f}"]) == 0
    assert "PASS" in capsys.readouterr().out
    # any segment over the threshold fails the log: the drawn segment of the two-mission log
    assert main(["logcheck", str(TWO), "--max-distance",
                 f"{1.5 * naive_segments(TWO)[1]['p95']:.1f}"]) == 1
    out = capsys.readouterr().out
    assert "FAIL: AUTO segment 1:" in out and "FAIL: AUTO segment 2:" not in out


def test_plot(tmp_path, capsys):
    png = tmp_path / "f.png"
    rc = main(["logcheck", str(TWO), "--original", str(LOGS / "flaps.waypoints"), "--plot", str(png)])
    assert rc == 0
    data = png.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 50_000
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temp file left


def test_errors_are_one_line(tmp_path, capsys):
    assert main(["logcheck", str(tmp_path / "nope.tlog")]) == 3
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("uavspline: error:") and "nope.tlog" in err[0]
    empty = tmp_path / "empty.tlog"
    empty.write_bytes(b"")
    assert main(["logcheck", str(empty)]) == 23
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no position fixes" in err[0]


def test_dataflash_log_is_one_segment(tmp_path, capsys):
    from tests.test_logs import write_tiny_bin

    p = tmp_path / "tiny.bin"
    write_tiny_bin(p, n=200)
    assert main(["logcheck", str(p), "--max-roll-saturation", "0.5"]) == 0
    out = capsys.readouterr().out
    # ROLL_LIMIT_DEG 40 from PARM; roll ramps 0..39 deg: >= 38 deg is 2 of every 40 samples
    assert "no flight-mode information" in out and "whole log" in out
    assert "limit from log" in out and "of 40 deg" in out
    assert " 5.0 % of the time" in out


def test_dataflash_auto_segment_from_mode_changes(tmp_path):
    # AUTO from 10.5 s (MODE) to the next MODE (RTL, 14.0 s); MISE reaches seq 2, the second
    # positioned item, at 11.5 s: the window is 11.5-14.0 s, the fixes every 0.1 s from 10.0 s
    from tests.test_logs import write_tiny_bin

    p = tmp_path / "modes.bin"
    write_tiny_bin(p, n=60, modes=[(10.5, 10, 1), (11.5, None, 2), (14.0, 11, None)])
    rc, data = _score_json(tmp_path, p)
    assert rc == 0
    (seg,) = data["segments"]
    assert seg["from_modes"] and seg["t_s"] == pytest.approx([10.5, 14.0])
    assert seg["window_s"] == pytest.approx([11.5, 14.0])
    t = 10.0 + 0.1 * np.arange(60)
    assert seg["samples"] == int(np.sum((t >= 11.5 - 1e-9) & (t <= 14.0 + 1e-9)))
    assert "logged by the vehicle (DataFlash CMD)" in seg["held_mission"]["describe"]
    assert "MISE agrees" in seg["held_mission"]["describe"]


def test_record_framing_helper_reads_the_whole_log():
    # the editing helper above must see every record, or the edited logs would be truncated
    recs = records(TWO)
    assert sum(len(r) for r, _, _ in recs) == TWO.stat().st_size
    assert struct.unpack(">Q", recs[0][0][:8])[0] > 1.5e15  # microseconds since 1970


def test_scores_do_not_depend_on_the_tlog_wall_clock(tmp_path):
    """Untimed messages (MISSION_CURRENT, HEARTBEAT, the mission protocol) are placed on the
    flight clock by their place in the file: a recorder whose wall-clock stamps are all one
    value gives the same segments, windows and scores."""
    recs = records(TWO)
    flat = tmp_path / "flat-stamps.tlog"
    flat.write_bytes(b"".join(struct.pack(">Q", 1_800_000_000_000_000) + r[8:] for r, _, _ in recs))
    _, want = _score_json(tmp_path, TWO)
    _, got = _score_json(tmp_path, flat)
    for a, b in zip(want["segments"], got["segments"]):
        assert a["t_s"] == b["t_s"] and a["window_s"] == b["window_s"]
        assert a["samples"] == b["samples"] and a["distance_m"] == b["distance_m"]
        assert a["held_mission"]["describe"] == b["held_mission"]["describe"]
