"""Tables for people: rich tables, numbers with sensible digits, and their plain text.

The console (``ehss.cli.console``) prints the :class:`rich.table.Table` objects built here
with colour on a terminal; the text files (``size.txt``, ``stack.txt``) and the string forms
of the reports are :func:`plain`: the same table rendered without colour at a fixed width, so
the files are byte-stable.
"""

from __future__ import annotations

import io
import math
from typing import Any, Iterable, Sequence

from rich import box
from rich.console import Console, Group, RenderableType
from rich.table import Table
from rich.text import Text

# the width of the plain text renderings (files, reports as strings)
PLAIN_WIDTH = 160


def sig(x: float | None, digits: int = 3) -> str:
    """``x`` to ``digits`` significant digits, trailing zeros kept, without an exponent for
    ordinary magnitudes (12345 -> "12345", 0.8123 -> "0.812", 3 -> "3.00"); "-" for None,
    "nan"/"inf" as they are."""
    if x is None:
        return "-"
    if not math.isfinite(x):
        return str(x)
    if x == 0 or abs(x) >= 10 ** (digits - 1):
        return f"{x:.0f}"
    return f"{x:#.{digits}g}" if abs(x) >= 1e-4 else f"{x:.{digits - 1}e}"


def pct(share: float | None, decimals: int = 1) -> str:
    """A share (0..1) as a percentage with ``decimals`` decimals."""
    return "-" if share is None else f"{100 * share:.{decimals}f} %"


def table(columns: Sequence[str], rows: Iterable[Sequence[Any]], *, title: str | None = None,
          caption: str | None = None, numeric_from: int = 1,
          right: Iterable[int] | None = None, widths: Sequence[int | None] | None = None,
          show_header: bool = True) -> RenderableType:
    """A table of ``rows`` (cells converted with str) under ``columns``, its title line above
    it; the columns of the numbers are right-aligned: those at the indices ``right``, or all
    from ``numeric_from`` on. ``widths`` fixes column widths (None: measured), so that tables
    printed one after another (a stream, without the header after the first) line up."""
    right = set(right) if right is not None else set(range(numeric_from, len(columns)))
    t = Table(caption=caption, box=box.SIMPLE_HEAD, caption_justify="left", show_edge=False,
              pad_edge=False, show_header=show_header)
    for i, c in enumerate(columns):
        t.add_column(Text(c), justify="right" if i in right else "left",
                     width=widths[i] if widths else None)
    for r in rows:
        t.add_row(*(Text("-" if v is None else str(v)) for v in r))
    return _titled(title, t)


def _titled(title: str | None, t: Table) -> RenderableType:
    """The table under its title line (a rich title would wrap at the table's width)."""
    return t if title is None else Group(Text(title, style="bold"), t)


def key_values(rows: Iterable[tuple[str, Any]], *, title: str | None = None) -> RenderableType:
    """A two-column table of what/value lines, no header, its title line above it."""
    t = Table(box=None, show_header=False, pad_edge=False)
    t.add_column("what", style="bold")
    t.add_column("value")
    for k, v in rows:
        t.add_row(Text(k), Text(str(v)))
    return _titled(title, t)


def plain(*renderables: RenderableType, width: int = PLAIN_WIDTH) -> str:
    """The renderables as plain text (no colour, no terminal codes), each line stripped of
    trailing blanks, ending in a newline."""
    buf = io.StringIO()
    con = Console(file=buf, width=width, color_system=None, force_terminal=False,
                  highlight=False, emoji=False, markup=False, soft_wrap=False)
    for r in renderables:
        con.print(r)
    return "\n".join(line.rstrip() for line in buf.getvalue().splitlines()) + "\n"
