"""Reading + scoring a telemetry log, against a bare pymavlink ``recv_match`` loop.

Run from the repo root: ``python benchmarks/bench_logs.py [LOG.tlog]`` (default
``sitl_logs/CMAC-grid-original.tlog``, about 100,000 messages). Prints seconds and messages/s
for: the bare pymavlink loop over every message (what a naive reader does), uavspline's
``read_tlog`` alone, and ``read_tlog`` + ``score_flight``; then the speed-up. Also scores a
synthetic two-hour log made by repeating the flight's bytes (flight time runs on, the decoder
does not care) to show how it scales. Best of 3 runs each.
"""
from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from uavspline.mavlink.logs import read_tlog  # noqa: E402
from uavspline.flight.score import score_flight  # noqa: E402


def best_of(fn, repeat: int = 3):
    best, out = float("inf"), None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def bare_pymavlink(path: Path) -> int:
    from pymavlink import mavutil

    conn = mavutil.mavlink_connection(str(path))
    n = 0
    while conn.recv_match() is not None:
        n += 1
    conn.close()
    return n


def main() -> None:
    path = Path(sys.argv[1]) if len(sys.argv) > 1 else \
        Path(__file__).resolve().parents[1] / "sitl_logs" / "CMAC-grid-original.tlog"
    t_bare, n_msgs = best_of(lambda: bare_pymavlink(path))
    t_read, log = best_of(lambda: read_tlog(path))
    t_all, score = best_of(lambda: score_flight(read_tlog(path)))
    frames = log.report.frames
    print(f"log: {path.name}, {path.stat().st_size / 1e6:.1f} MB, {n_msgs} messages "
          f"(pymavlink), {frames} frames (uavspline), {log.report.decoded} decoded")
    print(f"  pymavlink recv_match loop  {t_bare:7.3f} s  {n_msgs / t_bare:10,.0f} msg/s")
    print(f"  read_tlog                  {t_read:7.3f} s  {frames / t_read:10,.0f} msg/s")
    print(f"  read_tlog + score_flight   {t_all:7.3f} s  {frames / t_all:10,.0f} msg/s")
    print(f"  speed-up (read + score vs bare loop): {t_bare / t_all:.1f}x  (target >= 3x)")
    print(f"  scores: p95 {score.distance_p95_m:.1f} m, roll saturation "
          f"{100 * score.roll_saturation:.1f}%")

    # a two-hour log: the 15-minute flight's bytes 8 times over
    data = path.read_bytes()
    with tempfile.TemporaryDirectory() as tmp:
        big = Path(tmp) / "two-hours.tlog"
        big.write_bytes(data * 8)
        t_big, (blog, bscore) = best_of(lambda: (lambda L: (L, score_flight(L)))(read_tlog(big)),
                                        repeat=1)
        print(f"  8x log ({big.stat().st_size / 1e6:.0f} MB, {blog.report.frames} frames, "
              f"{len(blog.track)} fixes): read + score {t_big:.2f} s")


if __name__ == "__main__":
    main()
