"""The `mrowa` command line: one parser, a subcommand per module in mrowa/commands.

Exit codes: 0 ok, 1 a check failed, 2 bad usage or bad input (one line on stderr that
names the argument, file or field).
"""

from __future__ import annotations

import argparse
import importlib
import sys

from mrowa import __version__
from mrowa.errors import CheckFailed, InputError, OutputError, Terminated

# Each module has register(subparsers); the parser it adds sets `func(args) -> int`.
COMMAND_MODULES = (
    "mrowa.commands.run",
    "mrowa.commands.geometry",
    "mrowa.commands.kinematics",
    "mrowa.commands.gait",
    "mrowa.commands.crc",
    "mrowa.commands.leg",
    "mrowa.commands.experiment",
    "mrowa.commands.conformance",
    "mrowa.commands.host",
    "mrowa.commands.trace",
)


class Parser(argparse.ArgumentParser):
    """argparse with a one-line error and exit code 2."""

    def error(self, message: str):  # noqa: D102 - argparse API
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(prog="mrowa", description="MRÓWA hexapod firmware emulator")
    parser.add_argument("--version", action="version", version=f"mrowa {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=Parser)
    sub.required = True
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except InputError as e:
        print(f"mrowa {args.command}: error: {e}", file=sys.stderr)
        return 2
    except OutputError as e:
        print(f"mrowa {args.command}: {e}", file=sys.stderr)
        return 1
    except CheckFailed as e:
        print(f"mrowa {args.command}: check failed: {e}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"mrowa {args.command}: interrupted", file=sys.stderr)
        return 130
    except Terminated as e:
        print(f"mrowa {args.command}: terminated by signal {e.signum}", file=sys.stderr)
        return 128 + e.signum
    except BrokenPipeError:
        return 0


if __name__ == "__main__":
    sys.exit(main())
