"""The ``uavspline`` command. Thin: parses arguments and calls library functions.

Each subcommand lives in ``uavspline/commands/<name>.py`` and exposes
``register(subparsers)``, which adds its parser and sets ``func`` to a callable taking the
parsed arguments and returning an exit code. Errors raised as :class:`UavsplineError`
become one line on stderr and the class's exit code, never a traceback.
"""
from __future__ import annotations

import argparse
import importlib
import sys

from uavspline.errors import UavsplineError

#: Subcommand modules, in the order ``--help`` lists them.
COMMANDS: tuple[str, ...] = ("smooth", "check", "convert", "logcheck", "fly", "download", "upload", "process", "params",
                             "sim", "limits")


def build_parser() -> argparse.ArgumentParser:
    from uavspline import __version__

    parser = argparse.ArgumentParser(
        prog="uavspline",
        description="Make fixed-wing missions flyable: curvature-bounded B-spline smoothing.",
    )
    parser.add_argument("--version", action="version", version=f"uavspline {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        importlib.import_module(f"uavspline.commands.{name}").register(sub)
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
