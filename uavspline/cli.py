"""The ``uavspline`` command. Thin: parses arguments and calls library functions.

Each subcommand lives in ``uavspline/commands/<name>.py`` and exposes
``register(subparsers)``, which adds its parser and sets ``func`` to a callable taking the
parsed arguments and returning an exit code, and ``EXAMPLES``, the ``(what, command line)``
pairs its help shows. Errors raised as :class:`UavsplineError` become one line on stderr and the
class's exit code, never a traceback.

Building the parser imports no numpy, scipy, matplotlib, pyproj or pymavlink: every command
imports what it needs inside its ``run``, so ``uavspline --help`` answers at once.
"""
from __future__ import annotations

import argparse
import importlib
import sys

from uavspline.errors import UavsplineError

#: Subcommand modules, in the order ``--help`` lists them.
COMMANDS: tuple[str, ...] = ("smooth", "check", "convert", "logcheck", "fly", "download", "upload", "process", "params",
                             "sim", "sitl", "limits", "completion")

#: What ``uavspline --help`` shows under its list of commands: one line per job.
EXAMPLES = (
    ("make a mission flyable (writes dense waypoints)",
     "uavspline smooth missions/circuit-sharp.waypoints -o circuit-dense.waypoints --airspeed 22"),
    ("smooth the mission on a vehicle: download, backup, smooth, upload, verify",
     "uavspline process --connect sim"),
    ("score a flight log", "uavspline logcheck sitl_logs/flaps-original.tlog"),
)


class HelpFormatter(argparse.HelpFormatter):
    """Wraps descriptions as usual, but keeps paragraphs whose lines are indented (examples) as written."""

    def _fill_text(self, text, width, indent):
        paragraphs = text.split("\n\n")
        return "\n\n".join(p if p.startswith(" ") or "\n " in p else super(HelpFormatter, self)._fill_text(
            p, width, indent) for p in paragraphs)


def format_examples(examples) -> str:
    """The 'examples:' epilog: each command line under a '#' line saying what it does."""
    lines = ["examples:"]
    for what, command in examples:
        lines += [f"  # {what}", f"  {command}"]
    return "\n".join(lines)


def build_parser() -> argparse.ArgumentParser:
    from uavspline import __version__

    parser = argparse.ArgumentParser(
        prog="uavspline",
        description="Make fixed-wing missions flyable: curvature-bounded B-spline smoothing.",
        epilog=format_examples(EXAMPLES) + "\n\n'uavspline COMMAND --help' shows each command's options "
               "and examples.",
        formatter_class=HelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"uavspline {__version__}")
    # commands that need the whole command line (completion, sitl's run of `process`) get it
    # from here rather than importing this module back
    parser.set_defaults(root_parser=parser)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        module = importlib.import_module(f"uavspline.commands.{name}")
        module.register(sub)
        p = sub.choices[name]
        p.formatter_class = HelpFormatter
        if getattr(module, "EXAMPLES", None):
            p.epilog = format_examples(module.EXAMPLES)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "func", None) is None:
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except UavsplineError as exc:
        print(f"uavspline: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print("uavspline: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
