"""What a benchmark returns: its numbers (for ``ehss bench --json`` and bench.json) and its
tables (for people; :meth:`Result.text` is the plain text of bench.txt)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from rich.console import RenderableType

from ehss.config.tables import plain


@dataclass
class Result:
    data: Any
    tables: list[RenderableType] = field(default_factory=list)

    def text(self) -> str:
        return plain(*self.tables)
