"""The run's CAN log: every frame on the bus, in the format of ``--log-format``, each with its
direction as the host sees it.

Formats (python-can's writers; ``can.LogReader`` reads each back):

* ``log``: ``can.log``, candump -L text (:class:`can.CanutilsLogWriter`; ``R``/``T`` after
  each frame; ``cantools decode`` and can-utils read it);
* ``asc``: ``can.asc``, Vector ASCII (:class:`can.ASCWriter`; ``Rx``/``Tx``);
* ``blf``: ``can.blf``, Vector binary logging (:class:`can.BLFWriter`; its direction flag).

The log listens on a Bus of its own, so it sees every party's frames; which of them the bus
calls "received" depends on the bus (python-can's virtual bus: all of them; SocketCAN: none,
each came from a socket of this host). The direction is therefore the host's: a frame whose
identifier the host sends (``host_tx_ids``: the setpoint) is TX, every other one (the plant's
sensors and position, the node's commands and status) RX.

A log that cannot be written (a full disk, an I/O error) stops logging at the first failed
write, without a traceback from the listener's thread: :attr:`CanLog.failure` says which file
and why, and the run ends marked incomplete (``ehss.hil.rig.hil_run``).
"""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any, Iterable

import can

from ehss.config.errors import EhssError, IOFailure

WRITERS: dict[str, type[can.io.generic.MessageWriter]] = {
    "log": can.CanutilsLogWriter, "asc": can.ASCWriter, "blf": can.BLFWriter}
LOG_FORMATS = tuple(WRITERS)


class LogFailed(IOFailure):
    """The run's CAN log could not be written (its message: "PATH: cannot write: REASON");
    ``result`` is the run (:class:`ehss.hil.rig.hil_run.HilResult`), its summary marked
    ``"complete": false`` with the reason; the torn log is removed, and its run written
    without it."""

    result: Any = None


def log_path(out_dir: Path, fmt: str) -> Path:
    """Where the log of format ``fmt`` goes in a run's folder (``can.log``, ``can.asc``, ...)."""
    if fmt not in WRITERS:
        raise EhssError(f"--log-format: got {fmt!r}; allowed: {', '.join(LOG_FORMATS)}")
    return Path(out_dir) / f"can.{fmt}"


class HostDirection(can.Listener):
    """Hands each frame to ``writer`` with ``is_rx`` from the host's point of view (a copy: on
    the virtual bus the other parties receive the same Message object)."""

    def __init__(self, writer: can.Listener, host_tx_ids: Iterable[int], path: Path) -> None:
        self.writer = writer
        self.tx_ids = frozenset(host_tx_ids)
        self.path = path
        self.failure: str | None = None     # the first failed write: "PATH: cannot write: ..."

    def _failed(self, e: OSError) -> None:
        if self.failure is None:
            self.failure = f"{self.path}: cannot write: {e.strerror or e}"

    def on_message_received(self, msg: can.Message) -> None:
        if self.failure is not None:
            return
        out = copy.copy(msg)
        out.is_rx = msg.arbitration_id not in self.tx_ids
        try:
            self.writer.on_message_received(out)
        except OSError as e:
            self._failed(e)

    def stop(self) -> None:
        try:
            self.writer.stop()           # the last flush, and the close
        except OSError as e:
            self._failed(e)


class CanLog:
    """The log of one run: a Notifier on ``bus`` (which it shuts down in :meth:`stop`)
    writing every frame to ``path`` in ``fmt``."""

    def __init__(self, bus: Any, out_dir: Path, fmt: str, host_tx_ids: Iterable[int]) -> None:
        self.bus = bus
        try:
            self.path = log_path(out_dir, fmt)
            self._listener = HostDirection(WRITERS[fmt](str(self.path)), host_tx_ids, self.path)
            self._notifier = can.Notifier(bus, [self._listener], timeout=0.05)
        except OSError as e:
            bus.shutdown()
            raise IOFailure(f"{self.path}: cannot write: {e.strerror or e}") from None
        except BaseException:
            bus.shutdown()
            raise

    @property
    def failure(self) -> str | None:
        """The log's first failed write ("PATH: cannot write: REASON"), or None."""
        return self._listener.failure

    def stop(self) -> None:
        """Write out what is queued, close the file (the Notifier stops its listeners) and
        the bus."""
        try:
            self._notifier.stop(timeout=2.0)
        finally:
            self.bus.shutdown()
