"""The README's commands run as written: a newcomer can follow it from top to bottom.

Every ``uavspline`` command line of the README's ```bash blocks runs, in order, in one temporary
directory that holds links to ``missions/`` and ``sitl_logs/`` (outputs land there, as in the
reader's own directory), with the exit status a trailing ``# exit N`` promises (else 0). Commands
that need hardware (a ``--connect`` other than the built-in ``sim``), run forever (``uavspline
sim``) or need an ArduPlane SITL binary and minutes of flight (``uavspline sitl``) are only
parsed. The ```python blocks run too, in the same directory.
"""
from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
SETUP = ("pip install -e '.[test]' && uavspline process --connect sim", "python -m pytest -q")


def _blocks(lang: str) -> list[str]:
    return re.findall(rf"^```{lang}\n(.*?)^```", README.read_text(), flags=re.S | re.M)


def _command_lines() -> list[tuple[str, int]]:
    """(command line, expected exit status) of every uavspline command in the bash blocks."""
    out = []
    for block in _blocks("bash"):
        for line in block.replace("\\\n", " ").splitlines():
            command, _, comment = line.partition("  #")
            m = re.match(r"\s*exit (\d+)", comment)
            for part in command.split("&&"):
                part = part.strip()
                if part.startswith("uavspline "):
                    out.append((part, int(m.group(1)) if m else 0))
    return out


def _needs_hardware(argv: list[str]) -> bool:
    if argv[1] in ("sim", "sitl"):
        return True  # runs until Ctrl-C / needs an ArduPlane SITL binary and a minute or more
    return "--connect" in argv and argv[argv.index("--connect") + 1] != "sim"


@pytest.fixture(scope="module")
def reader_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("reader")
    for name in ("missions", "sitl_logs"):
        (d / name).symlink_to(ROOT / name)
    return d


def _env():
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")  # this checkout's package
    return env


def test_the_setup_commands_are_the_ones_ci_runs():
    text = README.read_text()
    for command in SETUP:
        assert command in text
    assert "python -m pytest -q" in (ROOT / ".ci" / "run").read_text()


def test_the_readme_is_short_and_its_links_resolve():
    text = README.read_text()
    assert len(text.splitlines()) <= 250
    for target in re.findall(r"\]\(([^)#]+)\)", text):
        assert (ROOT / target).exists(), target


def test_the_readme_covers_the_three_jobs():
    commands = [shlex.split(c)[1] for c, _ in _command_lines()]
    lines = [c for c, _ in _command_lines()]
    # smooth a .plan, put it on the built-in vehicle, score a log
    assert any(c.startswith("uavspline smooth") and ".plan" in c for c in lines)
    assert any(c.startswith(("uavspline upload", "uavspline process")) and "--connect sim" in c for c in lines)
    assert "logcheck" in commands and "check" in commands and "fly" in commands


def test_every_readme_command_runs_as_written(reader_dir):
    from uavspline.cli import build_parser

    ran = 0
    for line, expected in _command_lines():
        argv = shlex.split(line)
        build_parser().parse_args(argv[1:])  # every line parses, hardware or not
        if _needs_hardware(argv):
            continue
        proc = subprocess.run([sys.executable, "-m", "uavspline", *argv[1:]], cwd=reader_dir, env=_env(),
                              capture_output=True, text=True, timeout=300)
        assert proc.returncode == expected, f"{line}: exit {proc.returncode}\n{proc.stdout}\n{proc.stderr}"
        assert "Traceback" not in proc.stderr, line
        ran += 1
    assert ran >= 8
    assert (reader_dir / "circuit-smooth.plan").exists() and (reader_dir / "circuit.png").exists()


def test_every_readme_python_block_runs(reader_dir):
    # after the commands above (same module-scoped directory), as a reader would
    blocks = _blocks("python")
    assert blocks
    for code in blocks:
        proc = subprocess.run([sys.executable, "-c", code], cwd=reader_dir, env=_env(), capture_output=True,
                              text=True, timeout=300)
        assert proc.returncode == 0, proc.stderr
        assert proc.stdout.strip(), "a README example printed nothing"
    assert (reader_dir / "circuit-dense.waypoints").exists()
