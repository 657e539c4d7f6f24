"""The ``sdbd`` command: one sub-command per module; bad input exits with code 2, no traceback.

``deposit`` and ``verify`` reproduce and check the original program; ``analyze`` and ``export``
read any pile; ``serve`` and ``screenshot`` come from the browser app (imported only when used).
"""

from __future__ import annotations

import argparse
import re
import sys

from ..errors import ConfigError

_ENGINE_COMMANDS = ("deposit", "verify", "analyze", "export")
_APP_COMMANDS = ("serve", "screenshot")


def _engine_commands() -> dict:
    """The sub-command modules (imported on first use: they bring numpy and numba)."""
    from . import analyze, deposit, export, verify

    return {"deposit": deposit, "verify": verify, "analyze": analyze, "export": export}


NUMBER = re.compile(r"^-(\d|\.\d|inf|nan)", re.IGNORECASE)
"""Arguments that are negative numbers (-1e-9, -inf, -nan), never options: argparse's own rule
takes only '-1' and '-.5' so, and would read DPHI=-inf as an unknown option."""


class Parser(argparse.ArgumentParser):
    """argparse with one-line errors (exit 2) and negative numbers read as values."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = NUMBER  # argparse's hook for what counts as a number

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser(with_app: bool = True) -> argparse.ArgumentParser:
    parser = Parser(
        prog="sdbd",
        description="Steepest descent ballistic deposition of rigid clusters of spheres.",
    )
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for module in _engine_commands().values():
        module.add_parser(commands)
    if with_app:
        from app import cli as app_cli

        app_cli.add_serve_parser(commands)
        app_cli.add_screenshot_parser(commands)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run one sub-command; return its exit code (2 for bad input, 130 when interrupted)."""
    argv = sys.argv[1:] if argv is None else argv
    try:
        return _run(argv)
    except KeyboardInterrupt:  # Ctrl-C before a command handles it (while the modules load)
        print("sdbd: interrupted", file=sys.stderr)
        return 130


def _run(argv: list[str]) -> int:
    needs_app = not argv or argv[0] in _APP_COMMANDS or argv[0] in ("-h", "--help")
    parser = build_parser(with_app=needs_app)
    args = parser.parse_args(argv)
    try:
        if args.command in _ENGINE_COMMANDS:
            return _engine_commands()[args.command].run(args)
        return args.func(args)
    except ConfigError as error:
        print(f"sdbd {args.command}: error: {_one_line(str(error))}", file=sys.stderr)
        return 2
    except OSError as error:  # a file that vanished or failed between the checks and the use
        where = error.filename if error.filename is not None else "a file"
        print(f"sdbd {args.command}: error: {where}: {error.strerror or error}", file=sys.stderr)
        return 2
    except MemoryError:
        print(f"sdbd {args.command}: error: out of memory (this machine has too little for the request)",
              file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"sdbd {args.command}: interrupted", file=sys.stderr)
        return 130


def _one_line(text: str) -> str:
    """Messages quote values with repr, so a value's newline prints as \\n; this catches the rest."""
    return " ".join(text.splitlines())
