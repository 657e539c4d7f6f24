"""The engine's sub-commands of ``sdbd``: one module each; bad input exits with code 2, no traceback.

``deposit`` and ``verify`` reproduce and check the original program; ``shape`` turns a mesh into
a sphere cluster; ``analyze`` and ``export`` read any pile; ``sweep`` runs many depositions on Dask.
The full ``sdbd`` command (these plus the browser app's ``serve`` and ``screenshot``) is assembled
in ``app/cli.py``, where both packages are visible: the engine never imports the app.
``python -m sdbd`` runs the engine's commands alone.
"""

from __future__ import annotations

import argparse
import re
import sys

from ..errors import ConfigError
from ..startup import prepare_process

COMMANDS = ("deposit", "verify", "analyze", "export", "sweep", "shape")


def _engine_commands() -> dict:
    """The sub-command modules (imported on first use: they bring numpy and numba)."""
    from . import analyze, deposit, export, shape, sweep, verify

    return {
        "deposit": deposit, "verify": verify, "analyze": analyze, "export": export, "sweep": sweep,
        "shape": shape,
    }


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


def build_parser(extra=()) -> argparse.ArgumentParser:
    """The ``sdbd`` parser with the engine's sub-commands; each of ``extra`` (callables taking
    the sub-parsers) adds more. A sub-command's parser sets ``func(args) -> exit code``."""
    parser = Parser(
        prog="sdbd",
        description="Steepest descent ballistic deposition of rigid clusters of spheres.",
    )
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name, module in _engine_commands().items():
        module.add_parser(commands)
        commands.choices[name].set_defaults(func=module.run)
    for add in extra:
        add(commands)
    return parser


def dispatch(build, argv: list[str] | None = None) -> int:
    """Parse ``argv`` with the parser ``build()`` makes and run its sub-command; return its exit
    code (2 for bad input, 130 when interrupted, also while the modules load). The command owns
    its process: before anything loads numba's kernels it drops stale cached kernels and skips
    numba's BLAS probe (`sdbd.startup.prepare_process`)."""
    argv = sys.argv[1:] if argv is None else argv
    try:
        return _run(build, argv)
    except KeyboardInterrupt:  # Ctrl-C before a command handles it (while the modules load)
        print("sdbd: interrupted", file=sys.stderr)
        return 130


def _run(build, argv: list[str]) -> int:
    prepare_process()
    args = build().parse_args(argv)
    try:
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


def main(argv: list[str] | None = None) -> int:
    """The engine's commands alone, without the app's ``serve`` and ``screenshot`` (``python -m sdbd`` is the whole command, `sdbd.app.cli.main`)."""
    return dispatch(build_parser, argv)
