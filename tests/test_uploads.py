"""Upload limits (app/upload_guard.py): viser's upload messages are fed to the running app's handlers
as its websocket would deliver them; what viser keeps buffered and acknowledged is read back from
viser's own state, and the page's message from the GUI."""

from __future__ import annotations

import uuid

import pytest
from viser._messages import FileTransferPart, FileTransferPartAck, FileTransferStartUpload

from sdbd.app.server import App
from sdbd.app.settings import RunSettings
from sdbd.app.upload_guard import PART_BYTES, UploadGuard


class Clock:
    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


@pytest.fixture
def app():
    app = App(RunSettings(particle="sphere", count="5"), port=0, quiet=True, start=False)
    yield app
    app.close()


@pytest.fixture
def guarded(app):
    """The app with a guard of small limits and a hand-driven clock, installed in place of the
    app's own."""
    app.upload_guard.close()
    interface = app.server.gui._websock_interface
    interface.unregister_handler(FileTransferStartUpload, app.upload_guard.on_start)
    interface.unregister_handler(FileTransferPart, app.upload_guard.on_part)
    app.upload_guard._viser_start, app.upload_guard._viser_part = (app.server.gui._handle_file_transfer_start,
                                                         app.server.gui._handle_file_transfer_part)
    interface.register_handler(FileTransferStartUpload, app.upload_guard._viser_start)
    interface.register_handler(FileTransferPart, app.upload_guard._viser_part)
    clock = Clock()
    guard = UploadGuard(app.server, lambda text: app.gui.show_message(text, "error"),
                        max_bytes=4 * PART_BYTES, timeout=30.0, kept_acks=2, clock=clock).install()
    app.upload_guard = guard
    return app, guard, clock


def start(guard, button, name: str, size: int, client: int = 1, parts: int | None = None) -> str:
    transfer = uuid.uuid4().hex
    parts = -(-size // PART_BYTES) if parts is None else parts
    guard.on_start(client, FileTransferStartUpload(button._impl.uuid, transfer, name, "", parts, size))
    return transfer


def send(guard, button, transfer: str, index: int, content: bytes, client: int = 1) -> None:
    guard.on_part(client, FileTransferPart(button._impl.uuid, transfer, index, content))


def acks(app) -> list:
    buffer = app.server.gui._websock_interface.get_message_buffer()
    return [m for m in buffer.message_from_id.values() if isinstance(m, FileTransferPartAck)]


def buffered(app) -> dict:
    return app.server.gui._current_file_upload_states


def test_the_app_guards_its_upload_handlers(app):
    handlers = app.server.gui._websock_interface._incoming_handlers
    assert handlers[FileTransferStartUpload] == [app.upload_guard.on_start]
    assert handlers[FileTransferPart] == [app.upload_guard.on_part]


def test_an_oversized_upload_is_refused_before_a_byte_is_kept(guarded):
    app, guard, _ = guarded
    start(guard, app.gui.gui_open, "huge.txt", 4 * PART_BYTES + 1)
    assert buffered(app) == {} and guard.transfers == {}
    assert "refused" in app.gui.gui_message.content and "2.0 MiB allowed" in app.gui.gui_message.content


def test_a_good_upload_arrives_and_keeps_one_acknowledgement(guarded):
    """viser assembles it into the button's value (its callbacks then run for a real client)."""
    app, guard, _ = guarded
    content = bytes(range(256)) * (3 * PART_BYTES // 256) + b"end"
    transfer = start(guard, app.gui.gui_open, "pile.npz", len(content))
    for index in range(4):
        send(guard, app.gui.gui_open, transfer, index, content[index * PART_BYTES : (index + 1) * PART_BYTES])
    assert buffered(app) == {} and guard.transfers == {}
    assert app.gui.gui_open.value.name == "pile.npz" and app.gui.gui_open.value.content == content
    assert [m.transferred_bytes for m in acks(app)] == [len(content)]


def test_an_unfinished_upload_is_dropped_after_the_timeout(guarded):
    app, guard, clock = guarded
    transfer = start(guard, app.gui.gui_open, "slow.txt", 3 * PART_BYTES)
    send(guard, app.gui.gui_open, transfer, 0, b"1" * PART_BYTES)
    assert transfer in buffered(app)
    clock.now = 31.0
    guard.sweep()
    assert transfer not in buffered(app) and guard.transfers == {}
    assert "not finished within 30 s" in app.gui.gui_message.content
    send(guard, app.gui.gui_open, transfer, 1, b"1" * PART_BYTES)  # late parts are not kept
    assert buffered(app) == {} and acks(app) == []


def test_more_bytes_than_declared_drop_the_upload(guarded):
    app, guard, _ = guarded
    transfer = start(guard, app.gui.gui_open, "liar.txt", 10, parts=1)
    send(guard, app.gui.gui_open, transfer, 0, b"1" * 11)
    assert buffered(app) == {} and "more than the 10 bytes" in app.gui.gui_message.content


def test_a_size_mismatch_is_said_in_the_page(guarded):
    app, guard, _ = guarded
    transfer = start(guard, app.gui.gui_open, "short.txt", PART_BYTES + 5)
    send(guard, app.gui.gui_open, transfer, 0, b"1" * PART_BYTES)
    send(guard, app.gui.gui_open, transfer, 1, b"1" * 4)
    assert buffered(app) == {} and app.pile.opened is None
    assert "dropped" in app.gui.gui_message.content and "were declared" in app.gui.gui_message.content


def test_inconsistent_part_counts_are_refused(guarded):
    app, guard, _ = guarded
    start(guard, app.gui.gui_open, "many.txt", 10, parts=300)
    assert buffered(app) == {} and "parts do not fit" in app.gui.gui_message.content


def test_acknowledgements_and_uploads_in_flight_stay_bounded(guarded):
    app, guard, _ = guarded
    for k in range(6):  # six finished uploads of two parts each: acks of the last two are kept
        transfer = start(guard, app.gui.form.gui_upload, f"c{k}.txt", PART_BYTES + 1)
        send(guard, app.gui.form.gui_upload, transfer, 0, b"\n" * PART_BYTES)
        send(guard, app.gui.form.gui_upload, transfer, 1, b"\n")
    assert len(acks(app)) == 2
    # one page cannot hold more than two unfinished uploads: the oldest is dropped
    transfers = [start(guard, app.gui.gui_open, f"p{k}.txt", 2 * PART_BYTES) for k in range(3)]
    for transfer in transfers:
        send(guard, app.gui.gui_open, transfer, 0, b"1" * PART_BYTES)
    assert set(buffered(app)) == set(transfers[1:])
    assert "replaced it" in app.gui.gui_message.content
