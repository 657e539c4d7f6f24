"""Progress of a sweep on the terminal: a rich bar (cases done / total, failures) on a terminal,
one line per finished case otherwise (logs, pipes, batch jobs)."""

from __future__ import annotations

import sys
from collections.abc import Callable

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn


class Reporter:
    """``with Reporter(total) as report: report(name, status, error)`` once per finished case."""

    def __init__(self, total: int, enabled: bool = True, echo: Callable[[str], None] | None = None) -> None:
        self.total, self.enabled = total, enabled
        self.echo = echo or (lambda text: print(text, file=sys.stderr))
        self.done = self.failed = 0
        self._bar: Progress | None = None

    def __enter__(self) -> "Reporter":
        if self.enabled and sys.stderr.isatty():
            self._bar = Progress(
                TextColumn("[bold]cases"), BarColumn(), MofNCompleteColumn(),
                TextColumn("{task.fields[failed]} failed"), TimeElapsedColumn(), TimeRemainingColumn(),
                console=Console(stderr=True),
            )
            self._bar.start()
            self._task = self._bar.add_task("cases", total=self.total, failed=0)
        return self

    def expect(self, total: int) -> None:
        """The exact total, once known (it starts as an upper bound: the cases are made as they run)."""
        self.total = total
        if self._bar is not None:
            self._bar.update(self._task, total=total)

    def __call__(self, name: str, status: str, error: str | None = None) -> None:
        self.done += 1
        self.failed += status != "done"
        if self._bar is not None:
            self._bar.update(self._task, completed=self.done, failed=self.failed)
            if status != "done":
                self._bar.console.print(f"[red]failed[/red] {name}: {error}")
        elif self.enabled:
            line = f"[{self.done}/{self.total}] {status} {name}"
            self.echo(line + (f": {error}" if error else ""))

    def __exit__(self, *exc) -> None:
        if self._bar is not None:
            self._bar.stop()
