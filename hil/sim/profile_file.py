"""Time series from a CSV file: the reference (and force) of a ``profile`` scenario, or the
force of any scenario's ``force_profile`` (docs/scenarios.md).

The file is read whole but bounded (at most :data:`MAX_BYTES` bytes and :data:`MAX_ROWS` rows),
UTF-8, comma-separated, its first line naming the columns; lines starting with ``#`` and blank
lines are skipped. Every value must be a finite number, the times strictly increasing, and at
least two rows given. Anything else is an :class:`~ehss.config.errors.EhssError` naming the
file, the line and the column.
"""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path
from typing import Sequence

from ehss.config.errors import EhssError

MAX_BYTES = 64 << 20
MAX_ROWS = 2_000_000


def read_series(path: Path, what: str, required: Sequence[str],
                optional: Sequence[str] = ()) -> dict[str, tuple[float, ...]]:
    """The columns of the CSV at ``path`` (``required`` first, then those of ``optional`` it
    has), by name; ``what`` names the file in errors (``scenario NAME: profile_file``)."""
    try:
        with path.open("rb") as fh:
            raw = fh.read(MAX_BYTES + 1)
    except OSError as e:
        raise EhssError(f"{what}: cannot read {path}: {e.strerror or e}") from None
    if len(raw) > MAX_BYTES:
        raise EhssError(f"{what}: {path} is larger than {MAX_BYTES >> 20} MiB; allowed: at most "
                        f"{MAX_BYTES >> 20} MiB")
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        raise EhssError(f"{what}: {path} is not UTF-8 text (byte {e.start})") from None
    lines = [(i + 1, ln) for i, ln in enumerate(text.splitlines())
             if ln.strip() and not ln.lstrip().startswith("#")]
    allowed = ",".join(required) + "".join(f"[,{c}]" for c in optional)
    if not lines:
        raise EhssError(f"{what}: {path} is empty; expected the header {allowed} and rows")
    header = [h.strip() for h in next(csv.reader([lines[0][1]]))]
    names = list(required) + [c for c in optional if c in header]
    if header != names:
        raise EhssError(f"{what}: {path} line {lines[0][0]}: header {','.join(header)!r}; "
                        f"expected {allowed}")
    if len(lines) - 1 > MAX_ROWS:
        raise EhssError(f"{what}: {path} has {len(lines) - 1} rows; allowed: at most {MAX_ROWS}")
    if len(lines) < 3:
        raise EhssError(f"{what}: {path} has {len(lines) - 1} row(s); allowed: at least 2")
    cols: list[list[float]] = [[] for _ in names]
    for (lineno, line), row in zip(lines[1:], csv.reader(io.StringIO(
            "\n".join(ln for _, ln in lines[1:])))):
        if len(row) != len(names):
            raise EhssError(f"{what}: {path} line {lineno}: {len(row)} values; expected "
                            f"{len(names)} ({','.join(names)})")
        for name, c, cell in zip(names, cols, row):
            try:
                v = float(cell)
            except ValueError:
                v = math.nan
            if not math.isfinite(v):
                raise EhssError(f"{what}: {path} line {lineno}, {name}: got "
                                f"{cell.strip()!r}; expected a finite number")
            c.append(v)
        t = cols[0]
        if len(t) > 1 and not t[-1] > t[-2]:
            raise EhssError(f"{what}: {path} line {lineno}, t_s: {t[-1]:g} after {t[-2]:g}; "
                            "allowed: strictly increasing times")
    return {n: tuple(c) for n, c in zip(names, cols)}
