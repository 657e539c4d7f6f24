"""`sdbd serve` fails loudly when the engine cannot start at all (an import or compile error
before the first particle): one line on the terminal and exit code 1, not a page that waits.
Any other engine error only shows in the page, and the server keeps running."""

from __future__ import annotations

import functools

from numba.core.errors import TypingError

import sdbd.app.server as server
from sdbd.app.settings import RunSettings
from sdbd.app.worker import ERROR, Worker, cannot_start
from sdbd.config import Config
from sdbd.shape_library import sphere

from .waiting import wait_for


class _NoLinearAlgebra:
    """A deposition whose first kernel call fails as numba does without scipy's BLAS."""

    def __init__(self, config):
        try:
            import not_a_module_of_this_machine  # noqa: F401
        except ImportError as missing:
            raise ImportError("scipy 0.16+ is required for linear algebra") from missing


class _BadValue:
    def __init__(self, config):
        raise ValueError("a value the GUI can change")


def test_cannot_start_finds_import_and_compile_errors_in_the_chain():
    try:
        try:
            raise ModuleNotFoundError("No module named 'scipy'")
        except ImportError as inner:
            raise RuntimeError("wrapped") from inner
    except RuntimeError as outer:
        assert cannot_start(outer) == "ModuleNotFoundError: No module named 'scipy'"
    assert cannot_start(TypingError("Failed in nopython mode\nline two")) == (
        "TypingError: Failed in nopython mode")
    assert cannot_start(ValueError("dphi")) is None


def test_worker_reports_a_start_failure_as_fatal():
    reports = []
    worker = Worker(deposition_factory=_NoLinearAlgebra, on_error=lambda *a: reports.append(a))
    worker.start(Config(shape=sphere(), count=3))
    wait_for(lambda: worker.status().state == ERROR)
    wait_for(lambda: reports)
    assert reports == [("ImportError: scipy 0.16+ is required for linear algebra", True)]
    worker = Worker(deposition_factory=_BadValue, on_error=lambda *a: reports.append(a))
    worker.start(Config(shape=sphere(), count=3))
    wait_for(lambda: len(reports) == 2)
    assert reports[1] == ("ValueError: a value the GUI can change", False)


def test_serve_exits_with_the_cause_when_the_engine_cannot_start(monkeypatch, capsys):
    monkeypatch.setattr(server, "App", functools.partial(server.App, deposition_factory=_NoLinearAlgebra))
    code = server.serve("127.0.0.1", 0, RunSettings(particle="sphere", count="3"))
    assert code == 1
    lines = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert lines == ["sdbd serve: error: the engine cannot start: "
                     "ImportError: scipy 0.16+ is required for linear algebra"]


def test_a_bad_value_keeps_the_server_running():
    app = server.App(RunSettings(particle="sphere", count="3"), port=0, quiet=True, tick=0.05,
                     deposition_factory=_BadValue)
    try:
        wait_for(lambda: app.worker.status().state == ERROR)
        app.run.publish()
        assert "a value the GUI can change" in app.gui.gui_message.content
        assert not app.failed.is_set()
    finally:
        app.close()
