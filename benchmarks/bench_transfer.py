"""Benchmark: mission upload + verify to the MAVSDK vehicle (uavspline.sim) over UDP loopback.

Prints, for 100 and 1,000 items:
* ours: upload, then upload + verify (download and compare), seconds and items/s;
* MAVSDK's own client (``mavsdk`` System MissionRaw upload_mission / download_mission), same
  vehicle, same mission, same run: the reference; ratio ours / theirs (target <= 1.0);
* the same over the lossy relay emulating a 57600-baud radio (5760 B/s each way, 5% loss both
  ways), against the theoretical minimum: bytes that must cross the link (measured at the relay:
  every frame of a clean upload + verify) / 5760 B/s, for the busier direction (full duplex) and
  for both (half duplex, and the bound of any stop-and-wait protocol such as this one: an item
  is requested only after the previous one arrived).

Run: ``python benchmarks/bench_transfer.py [--quick]``. Numbers, not asserts.
"""
from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from uavspline.link import connect  # noqa: E402
from uavspline.mission import Mission, MissionItem  # noqa: E402
from uavspline.relay import Faults, Relay  # noqa: E402
from uavspline.sim import SimVehicle  # noqa: E402
from uavspline.transfer import TransferConfig, upload_mission, verify_mission  # noqa: E402

RADIO_BYTES_PER_S = 57600 / 10  # 8N1: 10 bits a byte


def make_mission(n: int) -> Mission:
    # current=1 on item 0: MAVSDK's client refuses a mission without exactly one current item
    items = [MissionItem(seq=0, command=16, frame=0, current=1, lat_deg=-35.3632620, lon_deg=149.1652370, alt_m=584.0)]
    items += [MissionItem(seq=i, command=16, frame=3, lat_deg=-35.36 + 1e-5 * i, lon_deg=149.16 + 7e-6 * i,
                          alt_m=80.0 + (i % 50)) for i in range(1, n)]
    return Mission.from_items(items)


def mavsdk_items(mission: Mission):
    from mavsdk.plugins.mission_raw import MissionItem as MItem

    from uavspline.transfer import item_to_wire

    out = []
    for it in mission.items:
        w = item_to_wire(it)
        out.append(MItem(seq=w["seq"], frame=w["frame"], command=w["command"], current=w["current"],
                         autocontinue=w["autocontinue"], param1=w["param1"], param2=w["param2"],
                         param3=w["param3"], param4=w["param4"], x=w["x"], y=w["y"], z=w["z"],
                         mission_type=0))
    return out


def time_ours(url: str, mission: Mission, cfg: TransferConfig, repeats: int):
    up, upv = [], []
    with connect(url) as link:
        for _ in range(repeats):
            t0 = time.perf_counter()
            upload_mission(link, mission, cfg)
            t1 = time.perf_counter()
            verify_mission(link, mission, cfg)
            t2 = time.perf_counter()
            up.append(t1 - t0)
            upv.append(t2 - t0)
    return statistics.median(up), statistics.median(upv)


def time_mavsdk(port: int, mission: Mission, repeats: int):
    from mavsdk import ComponentType, Configuration, Mavsdk
    from mavsdk.plugins.mission_raw import MissionRaw

    cfg = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    cfg.system_id = 245
    m = Mavsdk(cfg)
    try:
        m.add_any_connection(f"udpout://127.0.0.1:{port}")
        system = m.first_autopilot(10.0)
        if system is None:
            raise RuntimeError("MAVSDK client found no autopilot")
        raw = MissionRaw(system)
        items = mavsdk_items(mission)
        up, upd = [], []
        for _ in range(repeats):
            t0 = time.perf_counter()
            raw.upload_mission(items)
            t1 = time.perf_counter()
            got = raw.download_mission()
            t2 = time.perf_counter()
            assert len(got) == len(items)
            up.append(t1 - t0)
            upd.append(t2 - t0)
        return statistics.median(up), statistics.median(upd)
    finally:
        m.destroy()


def bytes_on_link(sim_port: int, mission: Mission) -> tuple[int, int]:
    """Bytes (up, down) of one clean upload + verify, measured at a relay."""
    with Relay(sim_port) as relay, connect(relay.client_url) as link:
        u0, d0 = relay.counts["up"]["bytes"], relay.counts["down"]["bytes"]
        upload_mission(link, mission, TransferConfig.fast())
        verify_mission(link, mission, TransferConfig.fast())
        time.sleep(0.05)
        return relay.counts["up"]["bytes"] - u0, relay.counts["down"]["bytes"] - d0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="one repeat, radio case for 100 items only")
    args = ap.parse_args(argv)
    repeats = 1 if args.quick else 3
    fast = TransferConfig.fast()
    print("loopback UDP, MAVSDK vehicle (uavspline.sim), median of", repeats)
    print(f"{'items':>6} {'ours up s':>10} {'ours up+verify s':>17} {'items/s':>8} "
          f"{'MAVSDK up s':>12} {'MAVSDK up+down s':>17} {'ratio up':>9} {'ratio up+verify':>16}")
    for n in (100, 1000):
        mission = make_mission(n)
        with SimVehicle() as sim:
            ours_up, ours_upv = time_ours(sim.client_url, mission, fast, repeats)
            theirs_up, theirs_upd = time_mavsdk(sim.port, mission, repeats)
        print(f"{n:>6} {ours_up:>10.3f} {ours_upv:>17.3f} {n / ours_upv:>8.0f} "
              f"{theirs_up:>12.3f} {theirs_upd:>17.3f} {ours_up / theirs_up:>9.2f} {ours_upv / theirs_upd:>16.2f}")

    print(f"\n57600-baud radio emulation: {RADIO_BYTES_PER_S:.0f} B/s each way, 5% loss both ways; "
          f"default TransferConfig (1.5 s replies, 0.25 s item re-requests)")
    print("theory min = bytes of the busier direction / rate (full duplex); half-duplex = (up + down) / rate, "
          "also the floor of any stop-and-wait transfer")
    print(f"{'items':>6} {'bytes up':>9} {'bytes down':>11} {'theory min s':>13} {'half-duplex s':>14} "
          f"{'ours up+verify s':>17} {'x theory':>9}  outcome")
    radio_cfg = TransferConfig()  # the defaults meant for a 57600 radio
    for n in ((100,) if args.quick else (100, 1000)):
        mission = make_mission(n)
        with SimVehicle() as sim:
            b_up, b_down = bytes_on_link(sim.port, mission)
            theory = max(b_up, b_down) / RADIO_BYTES_PER_S
            half = (b_up + b_down) / RADIO_BYTES_PER_S
            f = Faults(drop=0.05, bytes_per_s=RADIO_BYTES_PER_S)
            with Relay(sim.port, f, f, seed=n) as relay, connect(relay.client_url) as link:
                t0 = time.perf_counter()
                try:
                    upload_mission(link, mission, radio_cfg)
                    verify_mission(link, mission, radio_cfg)
                    outcome = "verified"
                except Exception as exc:  # report, do not hide
                    outcome = f"FAILED: {exc}"
                dt = time.perf_counter() - t0
        print(f"{n:>6} {b_up:>9} {b_down:>11} {theory:>13.2f} {half:>14.2f} {dt:>17.2f} {dt / theory:>9.2f}  {outcome}; x half-duplex {dt / half:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
