"""Limits on file uploads (the *Upload cluster file* and *Open pile file* buttons).

viser's upload buttons receive a file as a start message (name, declared size, part count) and
parts of 512 KiB, buffer every part in memory until all have come, and acknowledge each part with
a message it broadcasts and keeps for clients that connect later. Unchecked, that lets one tab
fill the server's memory: a huge declared size, an upload never finished, acknowledgements piling
up. `UploadGuard` sits in front of viser's two handlers and

- refuses an upload declared larger than ``max_bytes`` (or inconsistent) before a byte is kept,
- drops an upload not finished within ``timeout`` seconds, or sending more than it declared,
- keeps at most ``per_client`` uploads of one client and ``max_bytes`` x ``in_flight`` bytes
  in flight over all clients,
- keeps only the last acknowledgement of the ``kept_acks`` latest uploads,
- says in the page why an upload was refused or dropped (``notify``), including one whose
  parts did not add up to its declared size (viser only warns on the server's console).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

from viser._messages import FileTransferPart, FileTransferPartAck, FileTransferStartUpload

from sdbd.config import size_text

MAX_UPLOAD_BYTES = 64 * 2**20
"""Largest upload: a gzipped positions file of about a million spheres, or its pile file."""
UPLOAD_TIMEOUT = 120.0
"""Seconds an upload may take from its start message to its last part."""
PART_BYTES = 512 * 1024
"""Size of the parts viser's client sends (the last one shorter)."""


@dataclass
class _Transfer:
    client: int
    name: str
    declared: int
    parts: int
    started: float
    received: int = 0


class UploadGuard:
    """Bounds viser's upload buffering on ``server`` (see the module docstring).

    ``install`` puts the guard in front of viser's handlers; ``sweep`` (run every second by the
    thread ``start`` launches, and at every upload message) drops expired uploads; ``close``
    stops the thread.
    """

    def __init__(
        self,
        server,
        notify: Callable[[str], None],
        *,
        max_bytes: int = MAX_UPLOAD_BYTES,
        timeout: float = UPLOAD_TIMEOUT,
        per_client: int = 2,
        in_flight: int = 4,
        kept_acks: int = 8,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.server = server
        self.notify = notify
        self.max_bytes = int(max_bytes)
        self.timeout = float(timeout)
        self.per_client = int(per_client)
        self.in_flight = int(in_flight)
        self.kept_acks = int(kept_acks)
        self.clock = clock
        self.transfers: dict[str, _Transfer] = {}
        self.finished: list[str] = []  # uploads whose last acknowledgement is still kept
        self._lock = threading.RLock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        gui = server.gui
        self._interface = gui._websock_interface
        self._viser_states = gui._current_file_upload_states
        self._viser_start = gui._handle_file_transfer_start
        self._viser_part = gui._handle_file_transfer_part

    # ---- wiring ------------------------------------------------------------------------------

    def install(self) -> "UploadGuard":
        """Replace viser's upload handlers by the guarded ones."""
        interface = self._interface
        interface.unregister_handler(FileTransferStartUpload, self._viser_start)
        interface.unregister_handler(FileTransferPart, self._viser_part)
        interface.register_handler(FileTransferStartUpload, self.on_start)
        interface.register_handler(FileTransferPart, self.on_part)
        return self

    def start(self) -> "UploadGuard":
        """Sweep expired uploads every second in a daemon thread."""
        def loop() -> None:
            while not self._stop.wait(1.0):
                self.sweep()

        self._thread = threading.Thread(target=loop, name="sdbd-uploads", daemon=True)
        self._thread.start()
        return self

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)

    # ---- the guarded handlers ----------------------------------------------------------------

    def on_start(self, client_id, message: FileTransferStartUpload) -> None:
        self.sweep()
        name, size, parts = message.filename, message.size_bytes, message.part_count
        with self._lock:
            if not (isinstance(size, int) and isinstance(parts, int) and 0 <= size and 0 <= parts):
                self.notify(f"Upload **{name}** refused: it declared a size of {size} bytes in {parts} parts.")
                return
            if size > self.max_bytes:
                self.notify(
                    f"Upload **{name}** refused: {size_text(size)}, more than the {size_text(self.max_bytes)} "
                    "allowed. Compress a positions file with gzip, or save the pile as .npz.")
                return
            if parts != -(-size // PART_BYTES) and not (size == 0 and parts == 0):
                self.notify(f"Upload **{name}** refused: {parts} parts do not fit its {size} bytes.")
                return
            mine = [uuid for uuid, t in self.transfers.items() if t.client == client_id]  # oldest first
            for uuid in mine[: max(0, len(mine) - self.per_client + 1)]:
                self._drop(uuid, "a newer upload of the same page replaced it")
            pending = sum(t.declared - t.received for t in self.transfers.values())
            if pending + size > self.max_bytes * self.in_flight:
                self.notify(f"Upload **{name}** refused: the server is receiving other uploads; try again.")
                return
            self.transfers[message.transfer_uuid] = _Transfer(client_id, name, size, parts, self.clock())
            self._viser_start(client_id, message)  # under the lock: the sweep thread waits
            self._after(message.transfer_uuid)

    def on_part(self, client_id, message: FileTransferPart) -> None:
        self.sweep()
        uuid = message.transfer_uuid
        with self._lock:
            transfer = self.transfers.get(uuid)
            if transfer is None or transfer.client != client_id:
                return  # refused, dropped, or not this client's: nothing is kept
            transfer.received += len(message.content)
            if transfer.received > transfer.declared:
                self._drop(uuid, f"it sent more than the {transfer.declared} bytes it declared")
                return
            self._viser_part(client_id, message)
            self._after(uuid)

    def sweep(self) -> None:
        """Drop the uploads not finished within the timeout."""
        now = self.clock()
        with self._lock:
            for uuid, transfer in list(self.transfers.items()):
                if now - transfer.started > self.timeout:
                    self._drop(uuid, f"not finished within {self.timeout:g} s "
                                     f"({size_text(transfer.received)} of {size_text(transfer.declared)} came)")

    # ---- internals ---------------------------------------------------------------------------

    def _after(self, uuid: str) -> None:
        """After viser handled a message: note a finished upload, keep acknowledgements bounded."""
        with self._lock:
            transfer = self.transfers.get(uuid)
            if transfer is None:
                return
            if uuid not in self._viser_states:  # viser assembled it (or dropped it)
                del self.transfers[uuid]
                if transfer.received != transfer.declared:
                    self.notify(f"Upload **{transfer.name}** dropped: {transfer.received} bytes came, "
                                f"{transfer.declared} were declared. Try again.")
                self.finished.append(uuid)
            self._prune_acks(uuid, transfer.received)
            while len(self.finished) > self.kept_acks:
                self._prune_acks(self.finished.pop(0), None)

    def _drop(self, uuid: str, reason: str) -> None:
        transfer = self.transfers.pop(uuid, None)
        self._viser_states.pop(uuid, None)  # frees the parts viser buffered
        self._prune_acks(uuid, None)
        if transfer is not None:
            self.notify(f"Upload **{transfer.name}** dropped: {reason}.")

    def _prune_acks(self, uuid: str, keep_bytes: int | None) -> None:
        """Remove the kept acknowledgements of upload ``uuid`` but the one for ``keep_bytes``
        (all of them when None)."""
        def match(message) -> bool:
            return (isinstance(message, FileTransferPartAck) and message.transfer_uuid == uuid
                    and message.transferred_bytes != keep_bytes)

        self._interface.get_message_buffer().remove_from_buffer(match)
