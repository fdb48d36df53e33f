"""The MAVLink subcommands end to end, against the MAVSDK vehicle: process, upload, download,
params, and the README's main command (``process --connect sim``)."""
from __future__ import annotations

from pathlib import Path

import pytest

from uavspline import cli, read_mission
from uavspline.mavlink.link import connect
from uavspline.mavlink.sim import SimVehicle
from uavspline.mavlink.transfer import TransferConfig, compare_missions, download_mission

REPO = Path(__file__).resolve().parents[1]
SAMPLE = REPO / "missions" / "circuit-sharp.waypoints"

pytestmark = pytest.mark.skipif(not SAMPLE.exists(), reason="bundled sample missions absent")


def held(sim):
    with connect(sim.client_url) as d:
        return download_mission(d, TransferConfig.fast()).mission


def test_process_smooths_the_vehicle_mission_in_place(tmp_path, capsys):
    original = read_mission(SAMPLE)
    out, backup = tmp_path / "smoothed.waypoints", tmp_path / "backup.waypoints"
    with SimVehicle(mission=original) as sim:
        rc = cli.main(["process", "--connect", sim.client_url, "-o", str(out), "--backup", str(backup)])
        on_vehicle = held(sim)
    text = capsys.readouterr().out
    assert rc == 0, text
    for step in ("1/5 params", "2/5 download", "4/5 smooth", "5/5 upload", "verify:"):
        assert step in text
    assert "param AIRSPEED_CRUISE" in text  # the limits came from the vehicle
    smoothed = read_mission(out)
    assert compare_missions(smoothed, on_vehicle) == []          # the vehicle holds what we wrote
    assert compare_missions(original, read_mission(backup)) == []  # and the backup is the original
    assert len(smoothed) > len(original)


def test_process_dry_run_leaves_the_vehicle_alone(tmp_path):
    original = read_mission(SAMPLE)
    with SimVehicle(mission=original) as sim:
        rc = cli.main(["process", "--connect", sim.client_url, "--dry-run", "-q",
                       "--backup", str(tmp_path / "b.waypoints"), "-o", str(tmp_path / "s.waypoints")])
        on_vehicle = held(sim)
    assert rc == 0
    assert compare_missions(original, on_vehicle) == []
    assert (tmp_path / "s.waypoints").exists()


def test_process_connect_sim_runs_the_whole_job(capsys, tmp_path):
    rc = cli.main(["process", "--connect", "sim", "--backup", str(tmp_path / "b.waypoints")])
    text = capsys.readouterr().out
    assert rc == 0, text
    assert "preloaded with" in text and "done: the vehicle flies the smoothed mission" in text


def test_upload_then_download_round_trip_through_the_cli(tmp_path):
    src = REPO / "missions" / "climb-steps.waypoints"
    with SimVehicle(mission=read_mission(SAMPLE)) as sim:
        assert cli.main(["upload", str(src), "--connect", sim.client_url, "-q",
                         "--backup", str(tmp_path / "b.waypoints")]) == 0
        assert cli.main(["download", "--connect", sim.client_url, "-q", "-o", str(tmp_path / "d.waypoints")]) == 0
    assert compare_missions(read_mission(src), read_mission(tmp_path / "d.waypoints")) == []
    assert compare_missions(read_mission(SAMPLE), read_mission(tmp_path / "b.waypoints")) == []


def test_params_command_prints_values_and_limits(capsys):
    with SimVehicle() as sim:
        assert cli.main(["params", "--connect", sim.client_url]) == 0
    out = capsys.readouterr().out
    assert "AIRSPEED_CRUISE    22" in out and "planning radius" in out


def test_no_vehicle_is_one_line_link_error(capsys):
    from uavspline.mavlink.sim import free_udp_port

    rc = cli.main(["download", "--connect", f"udpout:127.0.0.1:{free_udp_port()}", "-o", "x.waypoints",
                   "--heartbeat-timeout", "0.5"])
    err = capsys.readouterr().err
    assert rc == 6 and err.startswith("uavspline: error: no heartbeat") and err.count("\n") == 1
    assert not Path("x.waypoints").exists()
