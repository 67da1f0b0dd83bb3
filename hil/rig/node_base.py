"""The interface the host uses of a running controller node, whichever profile and host:
:class:`Node` (the ehss profile's python and native nodes,
:mod:`ehss.hil.rig.controller_nodes`; the CANopen device, :mod:`ehss.hil.rig.canopen_node`)."""

from __future__ import annotations

from typing import Any


class Node:
    """A running controller node (base: the interface the host uses)."""

    kind = ""

    def start(self) -> None: ...

    def alive(self) -> str | None:
        """None while running, else why it stopped."""
        return None

    def stop(self) -> dict[str, Any]:
        return {}
