"""What a HIL run gives back and how one ends early: :class:`HilResult` (the record, the CAN
log and the peers' counters), :class:`Interrupted` (SIGINT/SIGTERM, raised by
:func:`signals_end_the_run`) and the peer timeout a run waits before it calls a peer lost
(:func:`default_peer_timeout`). Shared by the runs of both CAN profiles
(:mod:`ehss.hil.rig.hil_run`, :mod:`ehss.hil.rig.canopen_run`).
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import signal
from pathlib import Path
from typing import Any, Iterator

from ..sim.records import Record


def default_peer_timeout() -> float:
    """Seconds without an answer that mean a lost peer (longer inside the slow VM)."""
    env = os.environ.get("EHSS_PEER_TIMEOUT_S")
    if env:
        return float(env)
    return 30.0 if os.environ.get("EHSS_IN_VM") else 5.0


@dataclasses.dataclass
class HilResult:
    """One run over CAN: its record, its candump log and the plant's and node's counters."""

    record: Record
    log_path: Path
    plant: dict[str, Any]
    node: dict[str, Any]


class Interrupted(BaseException):
    """SIGINT or SIGTERM ended the run (raised in the main thread by
    :func:`signals_end_the_run`'s handler); ``result`` is the run so far, once recorded."""

    def __init__(self, signum: int) -> None:
        self.signum = signum
        self.name = signal.Signals(signum).name
        self.result: HilResult | None = None
        super().__init__(f"interrupted by {self.name}")


@contextlib.contextmanager
def signals_end_the_run() -> Iterator[None]:
    """While inside: SIGINT and SIGTERM raise :class:`Interrupted` in the main thread (once;
    a second signal during the clean-up is ignored), so the run ends its peers at once,
    flushes its log and writes what it recorded, marked incomplete."""
    def handler(signum: int, frame: Any) -> None:
        for s in (signal.SIGINT, signal.SIGTERM):
            signal.signal(s, signal.SIG_IGN)
        raise Interrupted(signum)

    old = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)
