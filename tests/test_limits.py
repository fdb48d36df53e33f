"""Limits: the bounds against hand-computed physics, validation, parameters and .param files."""
import math

import numpy as np
import pytest

from uavspline import InputError, Limits, ParamFormatError, read_param_file
from uavspline.mission.limits import parse_params


def test_bounds_match_hand_computed_values():
    lim = Limits(22.0)
    # R = V^2 / (g tan 45deg) = 484 / 9.80665 = 49.3543 m
    assert lim.turn_radius_m == pytest.approx(49.35426, rel=1e-6)
    assert lim.k_h_1_m == pytest.approx(1 / 49.35426, rel=1e-6)
    assert lim.k_v_1_m == pytest.approx(7.0 / 484.0, rel=1e-12)
    assert lim.climb_angle_max_deg == pytest.approx(13.1366, abs=1e-4)  # asin(5/22)
    assert lim.sink_angle_max_deg == pytest.approx(13.1366, abs=1e-4)


def test_wind_bank_and_min_radius():
    # worst-case ground speed 25 m/s: R = 625 / 9.80665 = 63.73 m
    assert Limits(22.0, wind_m_s=3.0).turn_radius_m == pytest.approx(63.7322, rel=1e-5)
    # 30 deg bank: tan 30 = 0.57735, R = 484 / (9.80665 * 0.57735) = 85.48 m
    assert Limits(22.0, bank_max_deg=30.0).turn_radius_m == pytest.approx(85.4841, rel=1e-5)
    lim = Limits(22.0, bank_max_deg=30.0, wind_m_s=5.0, min_turn_radius_m=120.0)
    assert lim.k_h_1_m == 1 / 120.0 and lim.turn_radius_m == 120.0
    assert any("overrides the bank limit" in line for line in lim.describe())


@pytest.mark.parametrize("kwargs, words", [
    (dict(airspeed_m_s=0.0), "airspeed_m_s = 0.0 must be > 0"),
    (dict(airspeed_m_s=float("nan")), "airspeed_m_s = nan must be a finite number"),
    (dict(airspeed_m_s=22, wind_m_s=-1), "wind_m_s = -1.0 must be >= 0"),
    (dict(airspeed_m_s=22, bank_max_deg=90), "bank_max_deg = 90.0 must be in (0, 89]"),
    (dict(airspeed_m_s=22, min_turn_radius_m=0), "min_turn_radius_m = 0.0 must be > 0"),
    (dict(airspeed_m_s=22, vert_accel_m_s2=-2), "vert_accel_m_s2 = -2.0 must be > 0"),
    (dict(airspeed_m_s=22, climb_rate_m_s=25), "climb_rate_m_s = 25.0 must be > 0 and below the airspeed (22 m/s)"),
    (dict(airspeed_m_s=22, sink_rate_m_s=0), "sink_rate_m_s = 0.0 must be > 0"),
    (dict(airspeed_m_s="22"), "airspeed_m_s = '22' must be a finite number"),
])
def test_validation_names_value_and_limit(kwargs, words):
    with pytest.raises(InputError) as ei:
        Limits(**kwargs)
    assert words in str(ei.value)


def test_sources_of_plain_construction():
    lim = Limits(22.0, bank_max_deg=30.0)
    assert lim.sources["airspeed_m_s"] == "argument" and lim.sources["bank_max_deg"] == "argument"
    assert lim.sources["climb_rate_m_s"] == "default"
    assert Limits(22.0) == Limits(22.0, sources={"airspeed_m_s": "param X"})  # sources not compared


def test_from_arduplane_params_new_names():
    p = {"AIRSPEED_CRUISE": 20.0, "ROLL_LIMIT_DEG": 50.0, "TECS_CLMB_MAX": 4.0, "TECS_SINK_MAX": 6.0,
         "TECS_VERT_ACC": 5.0, "TRIM_ARSPD_CM": 1500, "LIM_ROLL_CD": 3000}
    lim = Limits.from_params(p)
    assert (lim.airspeed_m_s, lim.bank_max_deg, lim.climb_rate_m_s, lim.sink_rate_m_s, lim.vert_accel_m_s2) == \
        (20.0, 50.0, 4.0, 6.0, 5.0)  # new names win over the old ones
    assert lim.sources == {"airspeed_m_s": "param AIRSPEED_CRUISE", "bank_max_deg": "param ROLL_LIMIT_DEG",
                           "climb_rate_m_s": "param TECS_CLMB_MAX", "sink_rate_m_s": "param TECS_SINK_MAX",
                           "vert_accel_m_s2": "param TECS_VERT_ACC", "wind_m_s": "default",
                           "min_turn_radius_m": "default", "navl1_period_s": "default",
                           "navl1_damping": "default", "turn_efficiency": "default",
                           "turn_speed_ratio": "default", "plan_bank_fraction": "default"}


def test_navl1_from_params_and_validation():
    lim = Limits.from_params({"AIRSPEED_CRUISE": 22.0, "NAVL1_PERIOD": 15.0, "NAVL1_DAMPING": 0.8})
    assert (lim.navl1_period_s, lim.navl1_damping) == (15.0, 0.8)
    assert lim.sources["navl1_period_s"] == "param NAVL1_PERIOD"
    assert lim.l1_distance_m == pytest.approx(0.8 * 15.0 * 22.0 / math.pi)
    with pytest.raises(InputError, match="navl1_period_s = 0.0 must be in"):
        Limits(22.0, navl1_period_s=0.0)
    with pytest.raises(InputError, match="navl1_damping = 3.0 .*must be in"):
        Limits.from_params({"AIRSPEED_CRUISE": 22.0, "NAVL1_DAMPING": 3.0})


@pytest.mark.parametrize("damping", [0.72, 0.75, 0.85, 1.0])
@pytest.mark.parametrize("radius_m", [150.0, 400.0, 2000.0])
def test_guidance_lead_balances_the_l1_law_on_an_arc(damping, radius_m):
    # independent check of the closed form: put the aircraft on an arc of radius R, heading
    # along it, tracking the chord whose midpoint is `lead` ahead (the chord of one dense
    # spacing); ArduPlane's L1 law (AP_L1_Control::update_waypoint) must then demand the
    # arc's own lateral acceleration V^2/R, to first order in lead/R
    lim = Limits(22.0, navl1_damping=damping)
    V, L1, a = 22.0, lim.l1_distance_m, lim.guidance_lead_m
    R, half = radius_m, 5.0 / radius_m  # a 10 m chord
    th1, th2 = a / R - half, a / R + half
    A = R * np.array([np.sin(th1), 1 - np.cos(th1)])  # turning left about (0, R)
    B = R * np.array([np.sin(th2), 1 - np.cos(th2)])
    ab = (B - A) / np.linalg.norm(B - A)
    vel = np.array([V, 0.0])
    xtrack = -(ab[0] * (0 - A[1]) - ab[1] * (0 - A[0]))  # left of the leg is negative here
    nu2 = math.atan2(vel[0] * ab[1] - vel[1] * ab[0], vel @ ab)
    nu1 = math.asin(max(-0.7071, min(0.7071, xtrack / L1)))
    lat_acc = 4 * damping ** 2 * V ** 2 / L1 * math.sin(nu1 + nu2)
    assert lat_acc == pytest.approx(V ** 2 / R, rel=0.02 + 0.05 * a / R)


def _arc_turn_m_s2(lim, a, R):
    """Lateral acceleration the airframe makes on an arc of radius R, tracking the chord whose
    midpoint is ``a`` ahead (ArduPlane's L1 law times the turn efficiency), exact geometry."""
    V, L1, zeta = lim.airspeed_m_s, lim.l1_distance_m, lim.navl1_damping
    half = 5.0 / R
    th1, th2 = a / R - half, a / R + half
    A = R * np.array([np.sin(th1), 1 - np.cos(th1)])
    B = R * np.array([np.sin(th2), 1 - np.cos(th2)])
    ab = (B - A) / np.linalg.norm(B - A)
    xtrack = -(ab[0] * (0 - A[1]) - ab[1] * (0 - A[0]))
    nu2 = math.atan2(ab[1], ab[0])
    nu1 = math.asin(max(-0.7071, min(0.7071, xtrack / L1)))
    return lim.turn_efficiency * 4 * zeta ** 2 * V ** 2 / L1 * math.sin(nu1 + nu2)


@pytest.mark.parametrize("eta", [0.6, 0.74, 0.85])
def test_guidance_lead_of_an_airframe_short_of_the_turn_is_the_most_turning_lead(eta):
    # K*eta <= 2: no lead balances the law; the lead must be the one that turns most (a grid
    # search on the exact geometry), and even that turns less than the arc needs
    lim = Limits(22.0, turn_efficiency=eta)
    assert 4 * lim.navl1_damping ** 2 * eta <= 2.0
    R = 2000.0
    grid = np.linspace(0.2, 2.0, 361) * lim.l1_distance_m
    turn = np.array([_arc_turn_m_s2(lim, a, R) for a in grid])
    best = grid[int(np.argmax(turn))]
    assert lim.guidance_lead_m == pytest.approx(best, rel=0.02)
    assert turn.max() < lim.airspeed_m_s ** 2 / R


def test_guidance_lead_of_an_airframe_with_turn_to_spare_balances_the_arc():
    lim = Limits(22.0, turn_efficiency=0.95)
    assert 4 * lim.navl1_damping ** 2 * 0.95 > 2.0
    R = 2000.0
    assert _arc_turn_m_s2(lim, lim.guidance_lead_m, R) == pytest.approx(lim.airspeed_m_s ** 2 / R, rel=0.03)
    assert lim.guidance_lead_m < lim.l1_distance_m


def test_from_arduplane_params_old_names_scaled():
    lim = Limits.from_params({"trim_arspd_cm": 2200, "LIM_ROLL_CD": 4500})
    assert lim.airspeed_m_s == 22.0 and lim.bank_max_deg == 45.0
    assert lim.sources["airspeed_m_s"] == "param TRIM_ARSPD_CM/100"
    assert lim.sources["bank_max_deg"] == "param LIM_ROLL_CD/100"


def test_from_px4_params_and_overrides():
    p = {"FW_AIRSPD_TRIM": 15.0, "FW_R_LIM": 50.0, "FW_T_CLMB_MAX": 5.0, "FW_T_SINK_MAX": 5.0}
    lim = Limits.from_params(p, airspeed_m_s=18.0, wind_m_s=4.0, bank_max_deg=None)
    assert (lim.airspeed_m_s, lim.wind_m_s, lim.bank_max_deg) == (18.0, 4.0, 50.0)
    assert lim.sources["airspeed_m_s"] == "argument" and lim.sources["bank_max_deg"] == "param FW_R_LIM"
    assert lim.sources["climb_rate_m_s"] == "param FW_T_CLMB_MAX"


def test_from_params_errors():
    with pytest.raises(InputError, match="airspeed unknown"):
        Limits.from_params({"ROLL_LIMIT_DEG": 45})
    with pytest.raises(InputError, match="unknown limit 'bank_deg'"):
        Limits.from_params({}, airspeed_m_s=20, bank_deg=30)
    with pytest.raises(InputError, match=r"airspeed_m_s = 0.0 \(from param AIRSPEED_CRUISE\) must be > 0"):
        Limits.from_params({"AIRSPEED_CRUISE": 0})


def test_param_file_formats(tmp_path):
    mp = tmp_path / "mp.param"
    mp.write_text("#NOTE: 13/12/2026 Mission Planner\r\nAIRSPEED_CRUISE,22\r\nROLL_LIMIT_DEG,40.5\r\n")
    assert read_param_file(mp) == {"AIRSPEED_CRUISE": 22.0, "ROLL_LIMIT_DEG": 40.5}
    mavproxy = tmp_path / "mavproxy.parm"
    mavproxy.write_text("# saved by MAVProxy\nTECS_CLMB_MAX    4.000000\nTECS_SINK_MAX\t6  # faster\n\n")
    assert read_param_file(mavproxy) == {"TECS_CLMB_MAX": 4.0, "TECS_SINK_MAX": 6.0}
    qgc = tmp_path / "qgc.params"
    qgc.write_text("# Onboard parameters for Vehicle 1\n#\n1\t1\tFW_AIRSPD_TRIM\t15.0\t9\n1\t1\tFW_R_LIM\t50\t9\n")
    lim = Limits.from_params(read_param_file(qgc))
    assert (lim.airspeed_m_s, lim.bank_max_deg) == (15.0, 50.0)


@pytest.mark.parametrize("text, line, words", [
    ("AIRSPEED_CRUISE,22\nROLL_LIMIT_DEG\n", 2, "got 1 fields"),
    ("# c\nAIRSPEED_CRUISE,22,3\n", 2, "got 3 fields"),
    ("AIRSPEED_CRUISE,fast\n", 1, "value of AIRSPEED_CRUISE is not a number: 'fast'"),
    ("\n\n9LIVES,1\n", 3, "not a parameter name: '9LIVES'"),
    ("# only a comment\n", 1, "no parameters"),
])
def test_param_file_errors_name_path_and_line(tmp_path, text, line, words):
    p = tmp_path / "bad.param"
    p.write_text(text)
    with pytest.raises(ParamFormatError) as ei:
        read_param_file(p)
    assert str(ei.value).startswith(f"{p}:{line}: ") and words in str(ei.value)


def test_missing_param_file(tmp_path):
    with pytest.raises(ParamFormatError, match="cannot read file"):
        read_param_file(tmp_path / "none.param")
    assert parse_params("A 1\nA 2\n") == {"A": 2.0}  # last one wins, as on a vehicle
