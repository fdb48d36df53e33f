"""The ``uavspline`` command as a whole: what it imports at start, the lazy public API."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

import uavspline

ROOT = Path(__file__).resolve().parents[1]
HEAVY = ("scipy", "matplotlib", "pyproj", "pymavlink", "mavsdk", "numpy")


def _modules_after(code: str) -> set[str]:
    """Top-level packages loaded by a fresh interpreter after running ``code``."""
    probe = code + "\nimport sys\nprint(' '.join(sorted({m.split('.')[0] for m in sys.modules})))"
    out = subprocess.run([sys.executable, "-c", probe], cwd=ROOT, capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 0, out.stderr
    return set(out.stdout.split())


def test_building_the_parser_imports_no_heavy_library():
    # `uavspline --help` (and every argument error) must not pay for numpy/scipy/matplotlib/...
    loaded = _modules_after("import uavspline.cli\nuavspline.cli.build_parser()")
    assert "uavspline" in loaded
    assert not loaded & set(HEAVY), sorted(loaded & set(HEAVY))


def _ten_waypoints(path: Path) -> Path:
    """A home and 10 waypoints zigzagging north, corners a 22 m/s aircraft cannot fly as drawn."""
    lat0, lon0 = -35.363262, 149.165237
    rows = ["QGC WPL 110", f"0\t1\t0\t16\t0\t0\t0\t0\t{lat0:.8f}\t{lon0:.8f}\t584\t1"]
    for i in range(10):
        rows.append(f"{i + 1}\t0\t3\t16\t0\t0\t0\t0\t{lat0 + 0.002 * (i + 1):.8f}\t"
                    f"{lon0 + (0.003 if i % 2 else 0.0):.8f}\t{100 + 5 * (i % 3)}\t1")
    path.write_text("\n".join(rows) + "\n")
    return path


# check smooths the mission to print the fidelity `smooth` would give (issue 12): the curves are
# evaluated by the project's numpy B-spline and small point sets are searched without k-d
# trees, so neither it nor a small `smooth` pays scipy's ~0.3 s import (issue 13: check under
# 0.3 s); plotting and the vehicle link are never needed
LIGHT_COMMANDS = {
    "check -q": (["check", "{m}", "--airspeed", "22", "-q"], None),
    "check": (["check", "{m}", "--airspeed", "22"], "fidelity after `smooth` (defaults)"),
    "check --report": (["check", "{m}", "--airspeed", "22", "--report", "{d}/check.json"], "fidelity after"),
    "smooth": (["smooth", "{m}", "--airspeed", "22", "-o", "{d}/out.waypoints", "--report", "{d}/r.json"], None),
}


@pytest.mark.parametrize("mission", ["ten", "circuit-sharp", "climb-steps"])
@pytest.mark.parametrize("command", LIGHT_COMMANDS)
def test_check_and_small_smooth_import_neither_scipy_nor_matplotlib(command, mission, tmp_path):
    path = (_ten_waypoints(tmp_path / "ten.waypoints") if mission == "ten"
            else ROOT / "missions" / f"{mission}.waypoints")
    argv, expect = LIGHT_COMMANDS[command]
    argv = [a.format(m=path, d=tmp_path) for a in argv]
    probe = ("import contextlib, io, sys\nfrom uavspline.cli import main\nout = io.StringIO()\n"
             "with contextlib.redirect_stdout(out):\n"
             f"    rc = main({argv!r})\n"
             "assert rc in (0, 1), rc\n"
             "print(out.getvalue())\n"
             "print('LOADED', ' '.join(sorted(sys.modules)))")
    run = subprocess.run([sys.executable, "-c", probe], cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert run.returncode == 0, run.stderr
    text, loaded = run.stdout.rsplit("LOADED", 1)
    loaded = set(loaded.split())
    assert "numpy" in loaded  # it really ran
    if expect:
        assert expect in text  # and printed the fidelity it smoothed for
    heavy = {m for m in loaded if m.split(".")[0] in {"matplotlib", "pymavlink", "mavsdk"}
             or m.startswith(("scipy.interpolate", "scipy.spatial", "scipy.optimize", "scipy.special"))}
    assert not heavy, sorted(heavy)


def test_import_uavspline_is_light_and_public_names_load_on_access():
    loaded = _modules_after("import uavspline")
    assert not loaded & set(HEAVY)
    loaded = _modules_after("import uavspline\nuavspline.read_mission")
    assert "scipy" not in loaded  # reading a mission needs no splines
    # smoothing needs no scipy (the curves are the project's numpy B-splines); the result's
    # scipy BSpline is made when asked for
    loaded = _modules_after("from uavspline import smooth_polyline\n"
                            "r = smooth_polyline([[0, 0], [100, 0], [100, 100]], 1 / 20)")
    assert "numpy" in loaded and "scipy" not in loaded
    loaded = _modules_after("from uavspline import smooth_polyline\n"
                            "smooth_polyline([[0, 0], [100, 0], [100, 100]], 1 / 20).spline(0.5)")
    assert "scipy" in loaded


@pytest.mark.parametrize("name", uavspline.__all__)
def test_every_public_name_resolves_to_its_defining_object(name):
    value = getattr(uavspline, name)
    assert value is not None
    if name in uavspline._LAZY:
        import importlib

        assert value is getattr(importlib.import_module(uavspline._LAZY[name]), name)
        assert name in dir(uavspline)


def test_type_checkers_see_the_same_names_as_the_lazy_loader():
    import ast

    tree = ast.parse((ROOT / "uavspline" / "__init__.py").read_text())
    block = next(n for n in tree.body if isinstance(n, ast.If) and getattr(n.test, "id", "") == "TYPE_CHECKING")
    seen = {alias.name: imp.module for imp in block.body for alias in imp.names}
    assert seen == uavspline._LAZY


def test_public_api_calls_work_through_the_lazy_names():
    from uavspline import smooth_polyline

    res = smooth_polyline([[0, 0], [400, 0], [400, 300]], k_max=1 / 49)
    assert res.max_curvature <= 1 / 49 * (1 + 1e-9)
    assert uavspline.smooth_polyline is smooth_polyline
    # a submodule reached as an attribute, as when __init__ imported everything
    assert uavspline.mission.pipeline.smooth_mission is uavspline.smooth_mission


def test_an_unknown_attribute_is_an_attribute_error():
    with pytest.raises(AttributeError, match="no attribute 'no_such_thing'"):
        uavspline.no_such_thing  # noqa: B018
    assert not hasattr(uavspline, "no_such_thing")


# ---------------------------------------------------------------- one vocabulary, examples in every help

import argparse  # noqa: E402
import shlex  # noqa: E402

from uavspline.cli import COMMANDS, build_parser, main  # noqa: E402
from uavspline.commands._limits_args import HIDDEN_ALIASES  # noqa: E402

SAMPLE = ROOT / "missions" / "circuit-sharp.waypoints"


def _subparsers() -> dict[str, argparse.ArgumentParser]:
    parser = build_parser()
    action = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return dict(action.choices)


def _example_lines(help_text: str) -> list[str]:
    tail = help_text.split("\nexamples:\n", 1)
    assert len(tail) == 2, "no 'examples:' section"
    return [line.strip() for line in tail[1].splitlines() if line.startswith("  uavspline ")]


def test_top_level_help_lists_every_command_and_examples_that_parse():
    parser = build_parser()
    text = parser.format_help()
    assert all(name in text for name in COMMANDS)
    for line in _example_lines(text):
        argv = shlex.split(line)[1:]
        assert build_parser().parse_args(argv).command == argv[0]


@pytest.mark.parametrize("name", COMMANDS)
def test_every_subcommand_help_shows_examples_that_parse(name):
    sub = _subparsers()[name]
    examples = _example_lines(sub.format_help())
    assert examples, f"{name}: no example"
    for line in examples:
        argv = shlex.split(line)
        assert argv[:2] == ["uavspline", name], line
        args = build_parser().parse_args(argv[1:])  # argparse exits (fails the test) on a bad line
        assert args.command == name and callable(args.func)


def _options(ns) -> dict:
    """A parse's options, without the parser object each build_parser() hands its commands."""
    return {k: v for k, v in vars(ns).items() if k != "root_parser"}


def test_old_flag_spellings_are_hidden_but_still_accepted():
    subs = _subparsers()
    for name, sub in subs.items():
        text = sub.format_help()
        for old in HIDDEN_ALIASES:
            assert old not in text, f"{name} --help shows the old spelling {old}"
    for cmd in (["smooth", str(SAMPLE), "-o", "x.waypoints"], ["check", str(SAMPLE)],
                ["process", "--connect", "sim"]):
        new = build_parser().parse_args(cmd + ["--roll-limit", "30", "--climb-max", "3", "--sink-max", "4"])
        old = build_parser().parse_args(cmd + ["--bank-max", "30", "--climb-rate", "3", "--sink-rate", "4"])
        assert _options(new) == _options(old)
        assert (new.roll_limit, new.climb_max, new.sink_max) == (30.0, 3.0, 4.0)
    fly_new = build_parser().parse_args(["fly", str(SAMPLE), "--wind", "5"])
    fly_old = build_parser().parse_args(["fly", str(SAMPLE), "--wind-speed", "5"])
    assert _options(fly_new) == _options(fly_old) and fly_new.wind == 5.0
    assert build_parser().parse_args(["fly", str(SAMPLE)]).wind == 0.0
    # fly's flight-time limit is --time-limit, as in sitl
    assert (build_parser().parse_args(["fly", str(SAMPLE), "--max-time", "90"]).max_time
            == build_parser().parse_args(["fly", str(SAMPLE), "--time-limit", "90"]).max_time == 90.0)
    assert "--max-time" not in _subparsers()["fly"].format_help()
    # sitl's first spellings of --report and --wind-from
    sitl = build_parser().parse_args(["sitl", str(SAMPLE), "--json", "s.json", "--wind-dir", "270"])
    assert (sitl.json, sitl.wind_from) == ("s.json", 270.0)
    assert _options(sitl) == _options(build_parser().parse_args(["sitl", str(SAMPLE), "--report", "s.json",
                                                                 "--wind-from", "270"]))


def test_old_and_new_spelling_smooth_to_the_same_bytes(tmp_path, capsys):
    a, b = tmp_path / "a.waypoints", tmp_path / "b.waypoints"
    assert main(["smooth", str(SAMPLE), "-o", str(a), "--airspeed", "22", "--roll-limit", "30", "-q"]) == 0
    assert main(["smooth", str(SAMPLE), "-o", str(b), "--airspeed", "22", "--bank-max", "30", "-q"]) == 0
    assert a.read_bytes() == b.read_bytes()
    c = tmp_path / "c.waypoints"
    assert main(["smooth", str(SAMPLE), "-o", str(c), "--airspeed", "22", "-q"]) == 0
    assert c.read_bytes() != a.read_bytes()  # the flag did something


def test_a_flag_means_one_thing_in_every_subcommand():
    # the same option string has the same units (metavar) wherever it appears
    seen: dict[str, tuple[str, str]] = {}
    for name, sub in _subparsers().items():
        for action in sub._actions:
            if action.help == argparse.SUPPRESS:
                continue
            for opt in action.option_strings:
                metavar = str(action.metavar)
                if opt in seen:
                    assert seen[opt][1] == metavar, (opt, seen[opt], (name, metavar))
                else:
                    seen[opt] = (name, metavar)


#: flag -> Limits field, for the commands that build Limits (smooth, check, process)
LIMIT_FLAGS = {"--airspeed": "airspeed_m_s", "--roll-limit": "bank_max_deg", "--vert-accel": "vert_accel_m_s2",
               "--climb-max": "climb_rate_m_s", "--sink-max": "sink_rate_m_s",
               "--navl1-period": "navl1_period_s", "--navl1-damping": "navl1_damping"}


def _help_of(sub: argparse.ArgumentParser, flag: str) -> str:
    return next(a.help for a in sub._actions if flag in a.option_strings)


@pytest.mark.parametrize("name", ["smooth", "check", "process"])
def test_limit_helps_name_every_parameter_the_limits_read(name):
    from uavspline.mission.limits import PARAM_NAMES

    sub = _subparsers()[name]
    for flag, field in LIMIT_FLAGS.items():
        text = _help_of(sub, flag)
        for pname, _scale in PARAM_NAMES[field]:
            assert pname in text, f"{name} {flag}: {pname} missing from {text!r}"
    assert "PX4" in _help_of(sub, "--roll-limit") and "FW_R_LIM" in _help_of(sub, "--roll-limit")


def test_fly_reads_every_parameter_its_help_names():
    import re

    from uavspline.flight.flysim import FlyParams

    sub = _subparsers()["fly"]
    fields = {"--airspeed": "airspeed_m_s", "--roll-limit": "roll_limit_deg", "--wp-radius": "wp_radius_m",
              "--navl1-period": "navl1_period_s", "--navl1-damping": "navl1_damping",
              "--climb-max": "climb_max_m_s", "--sink-max": "sink_max_m_s"}
    for flag, field in fields.items():
        names = re.findall(r"\b([A-Z][A-Z0-9]*_[A-Z0-9_]+)(/100)?", _help_of(sub, flag))
        assert names, flag
        for pname, per_100 in names:
            value = 2.0 if field in ("navl1_damping",) else 7.0
            raw = value * 100 if per_100 else value
            got = getattr(FlyParams.from_autopilot({pname: raw}), field)
            assert got == pytest.approx(value), (flag, pname)


def test_every_roll_limit_and_airspeed_flag_names_its_autopilot_parameter():
    subs = _subparsers()
    for name in ("logcheck", "fly", "smooth", "check", "process"):
        assert "--roll-limit" in {o for a in subs[name]._actions for o in a.option_strings}, name
    for name, sub in subs.items():
        flags = {o for a in sub._actions if a.help != argparse.SUPPRESS for o in a.option_strings}
        if "--roll-limit" in flags:
            assert "ROLL_LIMIT_DEG" in _help_of(sub, "--roll-limit"), name
        if "--airspeed" in flags:
            assert "AIRSPEED_CRUISE" in _help_of(sub, "--airspeed"), name


def test_limits_prints_the_planning_radius_at_the_airspeed_given(capsys):
    # --cruise was this command's first spelling of --airspeed: hidden, the same number
    assert main(["limits", "--airspeed", "25", "--roll-limit", "40"]) == 0
    new = capsys.readouterr().out
    assert main(["limits", "--cruise", "25", "--roll-limit", "40"]) == 0
    assert capsys.readouterr().out == new and "at 25 m/s" in new
    assert main(["limits"]) == 0
    assert "at 22 m/s" in capsys.readouterr().out


def test_the_same_kind_of_output_has_the_same_flag_everywhere():
    # a JSON report is --report, a PNG --plot, in every subcommand that writes one
    for name, sub in _subparsers().items():
        for action in sub._actions:
            if action.help == argparse.SUPPRESS:
                continue
            metavar = str(action.metavar)
            if metavar.endswith(".json"):
                assert "--report" in action.option_strings, (name, action.option_strings)
            if metavar.endswith(".png"):
                assert "--plot" in action.option_strings, (name, action.option_strings)


# ---------------------------------------------------------------- shell completion

def _complete(script: Path, *words: str) -> list[str]:
    """What bash's completion offers after ``words`` (the last one is being typed)."""
    import shutil

    if shutil.which("bash") is None:
        pytest.skip("no bash on this machine")
    quoted = " ".join(shlex.quote(w) for w in words)
    code = (f"source {shlex.quote(str(script))}\nCOMP_WORDS=({quoted})\n"
            "COMP_CWORD=$(( ${#COMP_WORDS[@]} - 1 ))\n_uavspline\nprintf '%s\\n' \"${COMPREPLY[@]}\"\n")
    out = subprocess.run(["bash", "--norc", "--noprofile", "-c", code], cwd=ROOT, capture_output=True,
                         text=True, timeout=30)
    assert out.returncode == 0, out.stderr
    return [w for w in out.stdout.splitlines() if w]


@pytest.fixture(scope="module")
def bash_completion(tmp_path_factory) -> Path:
    out = subprocess.run([sys.executable, "-m", "uavspline", "completion", "bash"], cwd=ROOT, capture_output=True,
                         text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    path = tmp_path_factory.mktemp("completion") / "uavspline.bash"
    path.write_text(out.stdout)
    return path


def test_bash_completion_offers_commands_options_choices_and_files(bash_completion):
    assert set(_complete(bash_completion, "uavspline", "")) >= set(COMMANDS)
    assert _complete(bash_completion, "uavspline", "lo") == ["logcheck"]
    assert _complete(bash_completion, "uavspline", "smooth", "--tu") == ["--turns"]
    assert _complete(bash_completion, "uavspline", "smooth", "m.plan", "--turns", "") == ["fidelity", "outside", "inside"]
    assert set(_complete(bash_completion, "uavspline", "fly", "--ro")) == {"--roll-limit", "--roll-rate"}
    assert _complete(bash_completion, "uavspline", "smooth", "--airspeed", "") == []  # a number
    assert _complete(bash_completion, "uavspline", "smooth", "missions/circuit-sh") == [
        "missions/circuit-sharp.waypoints"]
    assert "sim" in _complete(bash_completion, "uavspline", "process", "--connect", "s")


def test_bash_completion_offers_every_visible_option_and_no_hidden_alias(bash_completion):
    for name, sub in _subparsers().items():
        offered = set(_complete(bash_completion, "uavspline", name, "-"))
        visible = {o for a in sub._actions if a.help != argparse.SUPPRESS for o in a.option_strings}
        assert offered == visible, name
        assert not offered & set(HIDDEN_ALIASES)
