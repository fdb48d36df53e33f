"""Wall time of short ``uavspline`` commands, start to exit: what a user waits for.

Run from the repo root: ``python benchmarks/bench_startup.py [--repeats N] [--importtime] [--tree DIR]``.
Each command runs as a fresh ``python -m uavspline ...`` process (the checkout's package, or that
of the checkout ``--tree DIR``, e.g. ``/work/main`` for a before/after under the same load), N times;
prints min / median wall seconds and the min CPU seconds (user + system: less moved by the load
of a shared machine) for ``--help``, ``check -q`` (the findings only), ``check`` (which also
smooths the mission to print the fidelity ``smooth`` would give) and ``smooth`` on a 10-waypoint
mission, and the heavy libraries each one loaded; then whether ``--help`` and ``check`` meet
issue 13's 0.3 s (best of the runs).

Two settings of Python's bytecode cache: ``cached`` (the modules' ``.pyc`` written by a first
run into a temporary ``PYTHONPYCACHEPREFIX``, as any installed package has them) and
``compiled`` (``PYTHONDONTWRITEBYTECODE=1``, as this project's sandbox sets it: every
uavspline module is compiled from source at each start). ``--importtime`` also prints the ten
slowest imports of each command (``python -X importtime``, cumulative, cached).
"""
from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]  # the checkout timed (--tree changes it)
HEAVY = ("numpy", "scipy", "matplotlib", "pyproj", "pymavlink", "mavsdk")


def ten_waypoint_mission(path: Path) -> None:
    """A home and 10 waypoints zigzagging north (corners a 22 m/s aircraft cannot fly as drawn)."""
    lat0, lon0 = -35.363262, 149.165237
    rows = ["QGC WPL 110", f"0\t1\t0\t16\t0\t0\t0\t0\t{lat0:.8f}\t{lon0:.8f}\t584\t1"]
    for i in range(10):
        lat = lat0 + 0.002 * (i + 1)
        lon = lon0 + (0.003 if i % 2 else 0.0)
        rows.append(f"{i + 1}\t0\t3\t16\t0\t0\t0\t0\t{lat:.8f}\t{lon:.8f}\t{100 + 5 * (i % 3)}\t1")
    path.write_text("\n".join(rows) + "\n")


#: issue 13: ``uavspline --help`` and ``uavspline check`` on a small mission, wall seconds
TARGET_S = 0.3


def child_env(mode: str, cache_dir: Path) -> dict:
    """The environment of the timed children: bytecode ``cached`` in ``cache_dir`` or
    ``compiled`` at every start."""
    env = dict(os.environ)
    env.pop("PYTHONPYCACHEPREFIX", None)
    if mode == "cached":
        env.pop("PYTHONDONTWRITEBYTECODE", None)
        env["PYTHONPYCACHEPREFIX"] = str(cache_dir)
    else:
        env["PYTHONDONTWRITEBYTECODE"] = "1"
    return env


def run_once(args: list[str], env: dict) -> tuple[float, float]:
    """(wall s, CPU s) of one fresh ``python -m uavspline ARGS``."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "uavspline", *args], cwd=ROOT, stdout=subprocess.DEVNULL,
                   stderr=subprocess.DEVNULL, check=False, env=env)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def loaded_heavy(args: list[str]) -> list[str]:
    """The heavy top-level packages the command imported (from a child that reports sys.modules)."""
    code = ("import sys, contextlib, io\nfrom uavspline.cli import main\n"
            "with contextlib.redirect_stdout(io.StringIO()):\n"
            "    try:\n        main(sys.argv[1:])\n    except SystemExit:\n        pass\n"
            f"print(' '.join(sorted(m for m in {HEAVY!r} if m in sys.modules)))")
    out = subprocess.run([sys.executable, "-c", code, *args], cwd=ROOT, capture_output=True, text=True)
    return out.stdout.split()


def slowest_imports(args: list[str], env: dict, n: int = 10) -> list[str]:
    err = subprocess.run([sys.executable, "-X", "importtime", "-m", "uavspline", *args], cwd=ROOT,
                         stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=env).stderr
    rows = []
    for line in err.splitlines():
        parts = line.split("|")
        if len(parts) == 3 and parts[1].strip().isdigit():
            rows.append((int(parts[1]), parts[2].strip()))
    rows.sort(reverse=True)
    return [f"{us / 1e3:8.1f} ms  {name}" for us, name in rows[:n]]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--importtime", action="store_true")
    ap.add_argument("--tree", type=Path, default=None, help="time the checkout at DIR instead of this one")
    opts = ap.parse_args()
    if opts.tree is not None:
        global ROOT
        ROOT = opts.tree.resolve()
    with tempfile.TemporaryDirectory() as d:
        mission = Path(d) / "ten.waypoints"
        ten_waypoint_mission(mission)
        out = Path(d) / "ten-smoothed.waypoints"
        cases = {
            "--help": ["--help"],
            "check -q (10 wp)": ["check", str(mission), "--airspeed", "22", "-q"],
            "check (10 wp)": ["check", str(mission), "--airspeed", "22"],
            "smooth (10 wp)": ["smooth", str(mission), "-o", str(out), "--airspeed", "22", "-q"],
        }
        print(f"{ROOT}: python {sys.version.split()[0]}, load average {os.getloadavg()[0]:.2f}, "
              f"{opts.repeats} runs each (seconds)")
        print(f"{'command':<17} {'bytecode':<9} {'wall min':>8} {'median':>7} {'cpu min':>7}  heavy libraries loaded")
        best = {}
        for name, args in cases.items():
            for mode in ("cached", "compiled"):
                env = child_env(mode, Path(d) / "pycache")
                run_once(args, env)  # warm the file cache (and write the bytecode cache)
                runs = [run_once(args, env) for _ in range(opts.repeats)]
                walls = [w for w, _ in runs]
                best[name, mode] = min(walls)
                print(f"{name:<17} {mode:<9} {min(walls):8.3f} {statistics.median(walls):7.3f} "
                      f"{min(c for _, c in runs):7.3f}  " + (" ".join(loaded_heavy(args)) or "none"))
            if opts.importtime:
                for line in slowest_imports(args, child_env("cached", Path(d) / "pycache")):
                    print("      " + line)
        print(f"load average {os.getloadavg()[0]:.2f} at the end")
        for name in ("--help", "check (10 wp)"):
            for mode in ("cached", "compiled"):
                verdict = "meets" if best[name, mode] < TARGET_S else "misses"
                print(f"issue 13: {name:<14} {mode:<9} best {best[name, mode]:.3f} s {verdict} the {TARGET_S} s target")


if __name__ == "__main__":
    main()
