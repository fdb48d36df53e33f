"""Never lose the vehicle's mission: backup, upload, verify, restore — through a lossy UDP relay
to the MAVSDK vehicle, each outcome checked by an independent download over a clean link."""
from __future__ import annotations

import time

import pytest

from uavspline import cli, read_mission
from uavspline.mavlink.link import connect
from uavspline.mission.model import Mission, MissionItem
from uavspline.mavlink.relay import Faults, Relay
from uavspline.mavlink.safeupload import EXIT_RESTORED, EXIT_STATE_UNKNOWN, safe_upload
from uavspline.mavlink.sim import SimVehicle
from uavspline.mavlink.transfer import TransferConfig, compare_missions, download_mission, upload_mission

# Longer than MAVSDK's own server session (5 requests 0.5 s apart), short enough for tests.
LOSSY = TransferConfig(reply_timeout_s=0.25, retries=10, final_ack_timeout_s=1.0, max_repeats=20, restarts=3)
MSG_COUNT, MSG_ITEM_INT, MSG_ACK = 44, 73, 47


def item_seq(data: bytes) -> int:
    """seq of a MAVLink 2 MISSION_ITEM_INT frame (after params 1-4, x, y, z in the payload)."""
    return int.from_bytes(data[10 + 28:10 + 30], "little")


def mission(n: int, lat0: float) -> Mission:
    items = [MissionItem(seq=0, command=16, frame=0, lat_deg=-35.3632620, lon_deg=149.1652370, alt_m=584.0)]
    items += [MissionItem(seq=i, command=16, frame=3, lat_deg=lat0 + i * 1.234567e-4,
                          lon_deg=149.16 + i * 1e-4, alt_m=80.0 + i) for i in range(1, n)]
    return Mission.from_items(items)


OLD = mission(8, -35.37)
NEW = mission(12, -35.35)


def vehicle_holds(sim) -> Mission:
    """The oracle: the vehicle's mission over a clean direct link (retried while it is busy)."""
    with connect(sim.client_url) as d:
        for _ in range(10):
            try:
                return download_mission(d, TransferConfig.fast()).mission
            except Exception:
                time.sleep(0.5)
    raise AssertionError("vehicle never answered the check download")


def run(tmp_path, up=Faults(), down=Faults(), seed=0, hook=None, cfg=LOSSY, new=NEW):
    with SimVehicle(mission=OLD) as sim, Relay(sim.port, up, down, seed=seed, hook=hook) as relay:
        with connect(relay.client_url) as link:
            outcome = safe_upload(link, new, tmp_path / "backup.waypoints", cfg)
        relay.blackout()
        held = vehicle_holds(sim)
        return outcome, held, relay


@pytest.mark.parametrize("loss,seed", [(0.0, 0), (0.15, 1), (0.3, 2)])
def test_lossy_link_ends_verified_or_restored_never_silently_wrong(tmp_path, loss, seed):
    f = Faults(drop=loss, duplicate=0.05, reorder=0.05)
    outcome, held, relay = run(tmp_path, f, f, seed)
    assert outcome.status in ("verified", "restored")
    expected = NEW if outcome.status == "verified" else OLD
    assert compare_missions(expected, held) == []
    assert compare_missions(OLD, read_mission(tmp_path / "backup.waypoints")) == []
    if loss > 0:
        assert relay.counts["up"]["dropped"] > 0 and relay.counts["down"]["dropped"] > 0


def test_blackout_mid_upload_reports_state_unknown_with_backup_path(tmp_path, capsys):
    items_seen = []

    def cut_after_five_items(direction, msgid, relay, data=b""):
        if direction == "up" and msgid == MSG_ITEM_INT:
            items_seen.append(1)
            if len(items_seen) == 5:
                relay.blackout()
        return False

    new_file = tmp_path / "new.waypoints"
    from uavspline.mission.formats import write_mission
    write_mission(NEW, new_file)
    backup = tmp_path / "bk.waypoints"
    with SimVehicle(mission=OLD) as sim, Relay(sim.port, hook=cut_after_five_items) as relay:
        t0 = time.monotonic()
        rc = cli.main(["upload", str(new_file), "--connect", relay.client_url, "--backup", str(backup),
                       "--timeout", "0.2", "--retries", "3"])
        elapsed = time.monotonic() - t0
    err = capsys.readouterr().err
    assert rc == EXIT_STATE_UNKNOWN
    assert "STATE UNKNOWN" in err and str(backup) in err
    assert compare_missions(OLD, read_mission(backup)) == []
    assert elapsed < 60


def test_upload_failure_with_link_back_restores_the_original(tmp_path, capsys):
    """Items from seq 5 on are lost for the first upload and its restarts (three MISSION_COUNTs);
    the link is back for the restore: exit code 'restored', the vehicle holds the original."""
    counts = []

    def lose_items_of_the_first_three_uploads(direction, msgid, relay, data=b""):
        if direction == "up" and msgid == MSG_COUNT:
            counts.append(1)
        if direction == "up" and msgid == MSG_ITEM_INT and len(counts) <= 3:
            return item_seq(data) >= 5
        return False

    new_file = tmp_path / "new.waypoints"
    from uavspline.mission.formats import write_mission
    write_mission(NEW, new_file)
    with SimVehicle(mission=OLD) as sim, Relay(sim.port, hook=lose_items_of_the_first_three_uploads) as relay:
        rc = cli.main(["upload", str(new_file), "--connect", relay.client_url,
                       "--backup", str(tmp_path / "bk.waypoints"), "--timeout", "0.25", "--retries", "3"])
        relay.blackout()
        held = vehicle_holds(sim)
    assert rc == EXIT_RESTORED, capsys.readouterr().err
    assert compare_missions(OLD, held) == []


def test_first_count_lost_is_resent(tmp_path):
    dropped = []

    def drop_first_count(direction, msgid, relay, data=b""):
        if direction == "up" and msgid == MSG_COUNT and not dropped:
            dropped.append(1)
            return True
        return False

    outcome, held, _ = run(tmp_path, hook=drop_first_count)
    assert dropped and outcome.status == "verified" and compare_missions(NEW, held) == []


def test_lost_items_both_ways_are_re_requested(tmp_path):
    seen = {"up": 0, "down": 0}

    def drop_some_items(direction, msgid, relay, data=b""):
        if msgid == MSG_ITEM_INT:
            seen[direction] += 1
            return seen[direction] in (3, 7)
        return False

    outcome, held, _ = run(tmp_path, hook=drop_some_items)
    assert outcome.status == "verified" and compare_missions(NEW, held) == []
    assert seen["up"] > len(NEW) and seen["down"] > len(OLD)  # the lost ones were sent again


def test_lost_final_ack_is_settled_by_verification(tmp_path):
    acks = []

    def drop_upload_ack(direction, msgid, relay, data=b""):
        # the first ACK from the vehicle is the upload's final one (downloads end with our ACK)
        if direction == "down" and msgid == MSG_ACK and not acks:
            acks.append(1)
            return True
        return False

    outcome, held, _ = run(tmp_path, hook=drop_upload_ack)
    assert acks and outcome.status == "verified" and compare_missions(NEW, held) == []


def test_download_survives_lost_counts_duplicates_and_delay():
    n_counts = []

    def drop_two_counts(direction, msgid, relay, data=b""):
        if direction == "down" and msgid == MSG_COUNT and len(n_counts) < 2:
            n_counts.append(1)
            return True
        return False

    with SimVehicle(mission=NEW) as sim, Relay(sim.port, Faults(delay_s=0.02),
                                                Faults(duplicate=1.0, delay_s=0.02, jitter_s=0.01),
                                                hook=drop_two_counts) as relay:
        with connect(relay.client_url) as link:
            got = download_mission(link, LOSSY).mission
    assert len(n_counts) == 2
    assert compare_missions(NEW, got) == [] and len(got) == len(NEW)  # duplicates never duplicated


def test_refuses_to_upload_while_flying_in_auto(tmp_path):
    from uavspline.errors import VehicleBusyError
    from uavspline.mavlink.link import VehicleState

    with SimVehicle(mission=OLD) as sim, connect(sim.client_url) as link:
        link.state = VehicleState(autopilot=3, vehicle_type=1, base_mode=129, custom_mode=10, system_status=4)
        link.flavour = "ardupilot"
        with pytest.raises(VehicleBusyError):
            safe_upload(link, NEW, tmp_path / "b.waypoints", TransferConfig.fast())
        link.flavour = "generic"
        assert compare_missions(OLD, download_mission(link, TransferConfig.fast()).mission) == []
        assert not (tmp_path / "b.waypoints").exists()  # refused before anything happened


def test_ctrl_c_mid_upload_restores_the_original(tmp_path):
    """Ctrl-C (KeyboardInterrupt) after 5 items: the backup goes back and is verified."""

    class InterruptingBar:
        def __init__(self, label, total):
            self.label = label

        def update(self, done, total=None):
            if self.label == "upload" and done == 5:
                raise KeyboardInterrupt

        def close(self):
            pass

    with SimVehicle(mission=OLD) as sim, connect(sim.client_url) as link:
        outcome = safe_upload(link, NEW, tmp_path / "b.waypoints", TransferConfig.fast(),
                              progress_factory=InterruptingBar)
        held = download_mission(link, TransferConfig.fast()).mission
    assert outcome.status == "restored" and "Ctrl-C" in outcome.error, outcome
    assert compare_missions(OLD, held) == []


MSG_REQUEST_INT = 51


class LoseLastItem:
    """A relay hook: after the first vehicle request for the last seq of an ``n``-item upload
    (once ``armed()``), drop that item and the vehicle's re-requests for it for ``window_s``
    (longer than LOSSY's final_ack_timeout_s, shorter than MAVSDK's 2.5 s session), so the
    upload ends without its final ACK while the vehicle's receive session is still open; and
    drop the first ``counts_after`` MISSION_COUNTs the vehicle sends after that (stretching
    the verification download)."""

    def __init__(self, n, window_s=1.3, armed=lambda: True, counts_after=0, requests=True):
        self.n, self.window_s, self.armed, self.counts_after = n, window_s, armed, counts_after
        self.requests = requests  # False: drop only our items, the vehicle's re-requests pass
        self.t0 = None
        self.dropped = 0
        self.counts_dropped = 0

    def __call__(self, direction, msgid, relay, data=b""):
        last = self.n - 1
        now = time.monotonic()
        if direction == "down" and msgid == MSG_REQUEST_INT and int.from_bytes(data[10:12], "little") == last:
            if self.t0 is None and self.armed():
                self.t0 = now
                return False  # this first request reaches the client: it sends every item
        if self.t0 is None:
            return False
        if now - self.t0 < self.window_s and (
                (direction == "up" and msgid == MSG_ITEM_INT and item_seq(data) == last)
                or (self.requests and direction == "down" and msgid == MSG_REQUEST_INT
                    and int.from_bytes(data[10:12], "little") == last)):
            self.dropped += 1
            return True
        if (direction == "down" and msgid == MSG_COUNT and self.counts_dropped < self.counts_after
                and now - self.t0 > 0.9):
            self.counts_dropped += 1
            return True
        return False


def assert_never_silently_wrong(outcome, held, new):
    """Verified means the vehicle truly holds it (checked after its session surely ended)."""
    if outcome.status == "verified":
        assert compare_missions(new, held) == [], (outcome, len(held))
    else:
        assert outcome.status == "restored" and compare_missions(OLD, held) == [], (outcome, len(held))


def wait_out_vehicle_session():
    time.sleep(3.0)  # > MAVSDK's 2.5 s receive session: what it holds now, it keeps


def test_unacked_upload_of_the_held_mission_is_not_verified_while_the_vehicle_session_is_open(tmp_path):
    """Re-uploading the mission the vehicle holds (what a restore does), last item and its
    re-requests lost for longer than final_ack_timeout_s: the old client verified at once,
    MAVSDK served its previous (identical) mission, then kept the 7 items it had received."""
    hook = LoseLastItem(len(OLD))
    with SimVehicle(mission=OLD) as sim, Relay(sim.port, hook=hook) as relay:
        with connect(relay.client_url) as link:
            outcome = safe_upload(link, OLD, tmp_path / "backup.waypoints", LOSSY)
        wait_out_vehicle_session()
        relay.blackout()
        held = vehicle_holds(sim)
    assert hook.dropped >= 2  # the item and at least one re-request: the final ACK never came in time
    assert_never_silently_wrong(outcome, held, OLD)


def test_restore_whose_last_item_is_lost_never_ends_verified_but_wrong(tmp_path):
    """The flow of the flaky lossy test, made deterministic: the new upload fails (every
    MISSION_COUNT lost: vehicle unchanged), the restore's last item and its re-requests are
    lost for 1.3 s."""
    counts = []

    def hook(direction, msgid, relay, data=b""):
        if direction == "up" and msgid == MSG_COUNT:
            counts.append(1)
            if len(counts) <= LOSSY.retries + 1:
                return True  # the new upload: no reply to MISSION_COUNT
        return last(direction, msgid, relay, data)

    last = LoseLastItem(len(OLD), armed=lambda: len(counts) > LOSSY.retries + 1)
    with SimVehicle(mission=OLD) as sim, Relay(sim.port, hook=hook) as relay:
        with connect(relay.client_url) as link:
            outcome = safe_upload(link, NEW, tmp_path / "backup.waypoints", LOSSY)
        wait_out_vehicle_session()
        relay.blackout()
        held = vehicle_holds(sim)
    assert last.dropped >= 2 and outcome.status != "unknown", outcome
    assert outcome.status == "restored" and compare_missions(OLD, held) == [], (outcome, len(held))


def test_vehicle_request_during_verification_makes_it_inconclusive(tmp_path):
    """No settle wait (session_settle_s=0): the vehicle's re-request arrives during the
    verification download, so it is inconclusive, not a pass on a mission MAVSDK may drop."""
    from dataclasses import replace

    hook = LoseLastItem(len(OLD))
    with SimVehicle(mission=OLD) as sim, Relay(sim.port, hook=hook) as relay:
        with connect(relay.client_url) as link:
            outcome = safe_upload(link, OLD, tmp_path / "backup.waypoints", replace(LOSSY, session_settle_s=0.0))
        wait_out_vehicle_session()
        relay.blackout()
        held = vehicle_holds(sim)
    assert hook.dropped >= 2
    assert outcome.status != "verified" and "inconclusive" in (outcome.error or ""), outcome
    assert_never_silently_wrong(outcome, held, OLD)


def test_final_ack_wait_answers_the_vehicle_re_requests_and_each_extends_it():
    """The last item lost for 1.3 s (> final_ack_timeout_s = 1.0 s), the vehicle's re-requests
    (every 0.5 s) getting through: each is answered and extends the wait, so the upload ends
    with its final ACK instead of giving up at 1.0 s."""
    hook = LoseLastItem(len(NEW), requests=False)
    with SimVehicle(mission=OLD) as sim, Relay(sim.port, hook=hook) as relay:
        with connect(relay.client_url) as link:
            res = upload_mission(link, NEW, LOSSY)
        relay.blackout()
        held = vehicle_holds(sim)
    assert hook.dropped >= 2 and res.acked and res.seconds > LOSSY.final_ack_timeout_s, (res, hook.dropped)
    assert compare_missions(NEW, held) == []
