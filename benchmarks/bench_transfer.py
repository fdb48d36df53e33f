"""Benchmark: mission upload + verify to the MAVSDK vehicle (uavspline.mavlink.sim) over UDP loopback.

Prints, for 100 and 1,000 items:
* ours: upload, then upload + verify (download and compare), seconds and items/s;
* MAVSDK's own client (``mavsdk`` System MissionRaw upload_mission / download_mission), same
  vehicle, same mission, same run: the reference; ratio ours / theirs (target <= 1.0);
* the same over the lossy relay emulating a 57600-baud radio (5760 B/s each way, 5% loss both
  ways), against the theoretical minimum: bytes that must cross the link (measured at the relay:
  every frame of a clean upload + verify) / 5760 B/s, for the busier direction (full duplex) and
  for both (half duplex, and the bound of any stop-and-wait protocol such as this one: an item
  is requested only after the previous one arrived).

Both clients are connected to the same vehicle at once, each on its own UDP connection, and run
alternately (A B B A ...), so that both see the same machine load; min and median of the runs.

The radio case runs each seed with the client's fixed timeouts (``adaptive=False``: the
client before RTT-based loss recovery), with the default (adaptive) config, and with the default
config but one download request at a time (``download_window=1``: the client before windowed
downloads).

Run: ``python benchmarks/bench_transfer.py [--quick] [--repeats N] [--no-radio] [--radio-runs N]``.
Numbers, not asserts.
"""
from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from uavspline.mavlink.link import connect  # noqa: E402
from uavspline.mission.model import Mission, MissionItem  # noqa: E402
from uavspline.mavlink.relay import Faults, Relay  # noqa: E402
from uavspline.mavlink.sim import SimVehicle, free_udp_port  # noqa: E402
from uavspline.mavlink.transfer import TransferConfig, upload_mission, verify_mission  # noqa: E402

RADIO_BYTES_PER_S = 57600 / 10  # 8N1: 10 bits a byte


def make_mission(n: int) -> Mission:
    # current=1 on item 0: MAVSDK's client refuses a mission without exactly one current item
    items = [MissionItem(seq=0, command=16, frame=0, current=1, lat_deg=-35.3632620, lon_deg=149.1652370, alt_m=584.0)]
    items += [MissionItem(seq=i, command=16, frame=3, lat_deg=-35.36 + 1e-5 * i, lon_deg=149.16 + 7e-6 * i,
                          alt_m=80.0 + (i % 50)) for i in range(1, n)]
    return Mission.from_items(items)


def mavsdk_items(mission: Mission):
    from mavsdk.plugins.mission_raw import MissionItem as MItem

    from uavspline.mavlink.transfer import item_to_wire

    out = []
    for it in mission.items:
        w = item_to_wire(it)
        out.append(MItem(seq=w["seq"], frame=w["frame"], command=w["command"], current=w["current"],
                         autocontinue=w["autocontinue"], param1=w["param1"], param2=w["param2"],
                         param3=w["param3"], param4=w["param4"], x=w["x"], y=w["y"], z=w["z"],
                         mission_type=0))
    return out


class _Ours:
    """uavspline's client on its own connection of the vehicle."""

    def __init__(self, url: str, cfg: TransferConfig):
        self.link = connect(url)
        self.cfg = cfg

    def run(self, mission: Mission) -> tuple[float, float]:
        t0 = time.perf_counter()
        upload_mission(self.link, mission, self.cfg)
        t1 = time.perf_counter()
        verify_mission(self.link, mission, self.cfg)  # download + item-by-item compare
        t2 = time.perf_counter()
        return t1 - t0, t2 - t0

    def close(self) -> None:
        self.link.close()


class _Theirs:
    """MAVSDK's own client (System + MissionRaw) on another connection of the same vehicle."""

    def __init__(self, port: int):
        from mavsdk import ComponentType, Configuration, Mavsdk
        from mavsdk.plugins.mission_raw import MissionRaw

        cfg = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
        cfg.system_id = 245
        self.mavsdk = Mavsdk(cfg)
        self.mavsdk.add_any_connection(f"udpout://127.0.0.1:{port}")
        system = self.mavsdk.first_autopilot(10.0)
        if system is None:
            self.mavsdk.destroy()
            raise RuntimeError("MAVSDK client found no autopilot")
        self.raw = MissionRaw(system)

    def run(self, items) -> tuple[float, float]:
        t0 = time.perf_counter()
        self.raw.upload_mission(items)
        t1 = time.perf_counter()
        got = self.raw.download_mission()  # download only: MAVSDK compares nothing
        t2 = time.perf_counter()
        assert len(got) == len(items)
        return t1 - t0, t2 - t0

    def close(self) -> None:
        self.mavsdk.destroy()


def time_both(mission: Mission, cfg: TransferConfig, repeats: int) -> dict[str, list[float]]:
    """Both clients on one vehicle, each on its own UDP connection (MAVSDK routes each client's
    messages to its connection only), alternating A B B A ... so that both see the same load."""
    times: dict[str, list[float]] = {"ours_up": [], "ours_upv": [], "theirs_up": [], "theirs_upd": []}
    with SimVehicle() as sim:
        port = free_udp_port()
        handle = sim.add_connection(f"udpin://127.0.0.1:{port}")
        ours, theirs = _Ours(sim.client_url, cfg), _Theirs(port)
        try:
            items = mavsdk_items(mission)
            ours.run(mission)  # warm-up: first-use costs (imports, caches) on both sides
            theirs.run(items)
            for r in range(repeats):
                order = ("ours", "theirs") if r % 2 == 0 else ("theirs", "ours")
                for who in order:
                    if who == "ours":
                        up, upv = ours.run(mission)
                        times["ours_up"].append(up)
                        times["ours_upv"].append(upv)
                    else:
                        up, upd = theirs.run(items)
                        times["theirs_up"].append(up)
                        times["theirs_upd"].append(upd)
        finally:
            ours.close()
            theirs.close()
            sim.remove_connection(handle)
    return times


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
    ap.add_argument("--quick", action="store_true", help="3 repeats, radio case for 100 items only")
    ap.add_argument("--repeats", type=int, default=None, help="loopback repeats (default 15)")
    ap.add_argument("--no-radio", action="store_true", help="skip the 57600-baud radio emulation")
    ap.add_argument("--radio-runs", type=int, default=6,
                    help="seeded radio runs per config at 100 items (a third of them at 1,000; default 6)")
    args = ap.parse_args(argv)
    repeats = args.repeats or (3 if args.quick else 15)
    fast = TransferConfig.fast()
    print(f"loopback UDP, MAVSDK vehicle (uavspline.mavlink.sim); both clients connected to it at once, "
          f"alternating, {repeats} runs each; milliseconds as min / median")
    print("ours up+verify = upload + download + item-by-item compare; MAVSDK up+down = upload + "
          "download (no compare)")
    print(f"{'items':>6} {'ours up':>15} {'ours up+verify':>15} {'items/s':>8} {'MAVSDK up':>15} "
          f"{'MAVSDK up+down':>15} {'ratio up':>11} {'ratio up+verify':>16}")

    def mm(xs):
        return min(xs), statistics.median(xs)

    for n in (100, 1000):
        t = time_both(make_mission(n), fast, repeats)
        ou, ov, tu, td = mm(t["ours_up"]), mm(t["ours_upv"]), mm(t["theirs_up"]), mm(t["theirs_upd"])
        ms = 1e3
        print(f"{n:>6} {ou[0] * ms:>7.2f}/{ou[1] * ms:<7.2f} {ov[0] * ms:>7.2f}/{ov[1] * ms:<7.2f} {n / ov[1]:>8.0f} "
              f"{tu[0] * ms:>7.2f}/{tu[1] * ms:<7.2f} {td[0] * ms:>7.2f}/{td[1] * ms:<7.2f} "
              f"{ou[0] / tu[0]:>5.2f}/{ou[1] / tu[1]:<5.2f} {ov[0] / td[0]:>8.2f}/{ov[1] / td[1]:<5.2f}")
    print("ratios: ours / MAVSDK (min/min, median/median); target <= 1.0")
    if args.no_radio:
        return 0
    print(f"\n57600-baud radio emulation: {RADIO_BYTES_PER_S:.0f} B/s each way, 5% loss both ways; "
          f"default TransferConfig (1.5 s replies, 0.25 s item re-requests); {args.radio_runs} seeded runs "
          f"per size, each config on the same seeds: 'fixed' = adaptive=False (fixed 0.25 s "
          f"re-requests, no upload resends: the client before RTT-based recovery), 'adaptive' = the default, "
          f"'window 1' = the default with one download request at a time (the client before windowed downloads)")
    print("theory min = bytes of the busier direction / rate (full duplex); half-duplex = (up + down) / rate, "
          "also the floor of any stop-and-wait transfer")
    print(f"{'items':>6} {'config':>9} {'theory s':>9} {'half-dup s':>10} {'up s (median)':>14} "
          f"{'verify s (median)':>18} {'up+verify s: min / median / max':>32} {'x theory':>9} "
          f"{'x half-dup':>10}  outcomes")
    configs = (("fixed", TransferConfig(adaptive=False)), ("adaptive", TransferConfig()),
               ("window 1", TransferConfig(download_window=1)))
    for n in ((100,) if args.quick else (100, 1000)):
        mission = make_mission(n)
        runs = args.radio_runs if n <= 100 else max(1, args.radio_runs // 3)
        with SimVehicle() as sim:
            b_up, b_down = bytes_on_link(sim.port, mission)
        theory = max(b_up, b_down) / RADIO_BYTES_PER_S
        half = (b_up + b_down) / RADIO_BYTES_PER_S
        for name, radio_cfg in configs:
            ups, verifies, totals, outcomes = [], [], [], []
            for r in range(runs):
                with SimVehicle() as sim:
                    f = Faults(drop=0.05, bytes_per_s=RADIO_BYTES_PER_S)
                    with Relay(sim.port, f, f, seed=n + r) as relay, connect(relay.client_url) as link:
                        t0 = time.perf_counter()
                        try:
                            upload_mission(link, mission, radio_cfg)
                            t1 = time.perf_counter()
                            verify_mission(link, mission, radio_cfg)
                            outcomes.append("verified")
                        except Exception as exc:  # report, do not hide
                            t1 = time.perf_counter()
                            outcomes.append(f"FAILED: {exc}")
                        t2 = time.perf_counter()
                ups.append(t1 - t0)
                verifies.append(t2 - t1)
                totals.append(t2 - t0)
            med = statistics.median(totals)
            ok = sum(o == "verified" for o in outcomes)
            fails = "; ".join(o for o in outcomes if o != "verified")
            print(f"{n:>6} {name:>9} {theory:>9.2f} {half:>10.2f} {statistics.median(ups):>14.2f} "
                  f"{statistics.median(verifies):>18.2f} "
                  f"{min(totals):>10.2f} / {med:>6.2f} / {max(totals):<8.2f} {med / theory:>9.2f} "
                  f"{med / half:>10.2f}  {ok}/{runs} verified{'; ' + fails if fails else ''}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
