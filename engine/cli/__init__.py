"""The engine's sub-commands of ``sdbd``: one module each; bad input exits with code 2, no traceback.

``deposit`` and ``verify`` reproduce and check the original program; ``shape`` turns a mesh into
a sphere cluster; ``analyze`` and ``export`` read any pile; ``sweep`` runs many depositions on Dask.
The full ``sdbd`` command (these plus the browser app's ``serve`` and ``screenshot``) is assembled
in ``app/cli.py``, where both packages are visible: the engine never imports the app.
``python -m sdbd`` runs the engine's commands alone.
"""

from __future__ import annotations

import argparse
import atexit
import contextlib
import gc
import io
import os
import re
import shlex
import sys
import tempfile
import traceback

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


INTERNAL_ERROR = 70
"""Exit code of an unexpected exception, a bug in sdbd (``EX_SOFTWARE`` of sysexits.h); bad input
exits with 2, an interrupted run with 130 or 143."""
DEBUG_VARIABLE = "SDBD_DEBUG"
"""Set (to anything but empty or 0) to print the traceback of an unexpected exception on stderr;
otherwise it is saved to a file in the temporary folder, whose path the one-line message gives."""


def dispatch(build, argv: list[str] | None = None) -> int:
    """Parse ``argv`` with the parser ``build()`` makes and run its sub-command; return its exit
    code: 2 for bad input, 130 when interrupted (also while the modules load), `INTERNAL_ERROR`
    for any other exception (one line with a bug-report hint, never a traceback). What is written
    to stderr never changes the outcome: a closed or full stderr is written to as far as it goes
    (`TolerantStream`). The command owns its process: before anything loads numba's kernels it
    drops stale cached kernels and skips numba's BLAS probe (`sdbd.startup.prepare_process`)."""
    argv = sys.argv[1:] if argv is None else argv
    atexit.unregister(gc.freeze)  # once, however often a test calls this
    atexit.register(gc.freeze)  # the interpreter's teardown then skips its last collection of
    # every object (numba's and llvmlite's are many): 1.5 s of a stop's latency on a busy machine,
    # 0.2 s with it; files are closed by the commands, so nothing is left to a finalizer
    with tolerant_stderr():
        try:
            return _run(build, argv)
        except KeyboardInterrupt:  # Ctrl-C before a command handles it (while the modules load)
            print("sdbd: interrupted", file=sys.stderr)
            return 130
        except Exception as error:  # noqa: BLE001 - the top-level guard: no traceback reaches a user
            return internal_error("sdbd", error, argv)


def _run(build, argv: list[str]) -> int:
    prepare_process()
    args = build().parse_args(argv)
    command = f"sdbd {args.command}"
    try:
        return args.func(args)
    except ConfigError as error:
        print(f"{command}: error: {_one_line(str(error))}", file=sys.stderr)
        return 2
    except OSError as error:  # a file that vanished or failed between the checks and the use
        where = error.filename if error.filename is not None else "a file"
        print(f"{command}: error: {where}: {error.strerror or error}", file=sys.stderr)
        return 2
    except MemoryError:
        print(f"{command}: error: out of memory (this machine has too little for the request)",
              file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{command}: interrupted", file=sys.stderr)
        return 130
    except Exception as error:  # noqa: BLE001 - the top-level guard
        return internal_error(command, error, argv)


def internal_error(command: str, error: BaseException, argv: list[str]) -> int:
    """One line for an unexpected exception (a bug), with where its traceback went: on stderr
    when `DEBUG_VARIABLE` is set, else in a file of the temporary folder. Returns `INTERNAL_ERROR`."""
    text = "".join(traceback.format_exception(type(error), error, error.__traceback__))
    where = f"set {DEBUG_VARIABLE}=1 to see its traceback"
    if os.environ.get(DEBUG_VARIABLE, "") not in ("", "0"):
        print(text, end="", file=sys.stderr)
        where = "its traceback is above"
    else:
        try:
            fd, path = tempfile.mkstemp(prefix="sdbd-traceback-", suffix=".txt")
            with os.fdopen(fd, "w", encoding="utf-8") as handle:
                handle.write(f"sdbd {shlex.join(argv)}\n{text}")
            where = f"its traceback is in {path} ({DEBUG_VARIABLE}=1 prints it here)"
        except OSError:
            pass
    message = _one_line(f"{type(error).__name__}: {error}")
    if len(message) > 300:
        message = message[:300] + "..."
    print(f"{command}: internal error: {message} (a bug in sdbd; please report it with the command "
          f"line; {where})", file=sys.stderr)
    return INTERNAL_ERROR


class TolerantStream(io.TextIOBase):
    """A text stream that writes to ``stream`` as long as that works, then drops what follows: a
    closed stderr (None, or a descriptor that fails) or a full one (/dev/full) never raises into
    a command, so it never changes what the command writes or its exit code."""

    def __init__(self, stream) -> None:
        super().__init__()
        self._stream = stream

    def write(self, text: str) -> int:
        if self._stream is not None:
            try:
                self._stream.write(text)
            except (OSError, ValueError):  # full, closed, a descriptor reused for reading
                self._stream = None
        return len(text)

    def flush(self) -> None:
        if self._stream is not None:
            try:
                self._stream.flush()
            except (OSError, ValueError):
                self._stream = None

    def isatty(self) -> bool:
        try:
            return self._stream is not None and self._stream.isatty()
        except (OSError, ValueError):
            return False

    def fileno(self) -> int:
        if self._stream is None:
            raise io.UnsupportedOperation("stderr is closed")
        return self._stream.fileno()

    @property
    def encoding(self) -> str:
        return getattr(self._stream, "encoding", None) or "utf-8"

    def writable(self) -> bool:
        return True


@contextlib.contextmanager
def tolerant_stderr():
    """``sys.stderr`` as a `TolerantStream` inside the block. A closed descriptor 0, 1 or 2 is
    first opened on /dev/null, so that no file the command opens takes its number (output that
    C code writes to descriptor 2 would land in it)."""
    for fd in (0, 1, 2):
        try:
            os.fstat(fd)
        except OSError:
            os.open(os.devnull, os.O_RDWR)  # the lowest free number: this one
    original = sys.stderr
    sys.stderr = TolerantStream(original)
    try:
        yield
    finally:
        sys.stderr = original


def _one_line(text: str) -> str:
    """Messages quote values with repr, so a value's newline prints as \\n; this catches the rest."""
    return " ".join(text.splitlines())


def main(argv: list[str] | None = None) -> int:
    """The engine's commands alone, without the app's ``serve`` and ``screenshot`` (``python -m sdbd`` is the whole command, `sdbd.app.cli.main`)."""
    return dispatch(build_parser, argv)
