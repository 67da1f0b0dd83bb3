"""The firmware benchmark (`make bench`) runs and prints every table; numbers are not asserted
beyond what must hold whatever the code (benchmarks are not tests)."""

from __future__ import annotations

from pathlib import Path

import pytest

from ehss.bench import firmware as bench_firmware
from ehss import config
from ehss.config.tables import plain


def test_bench_tables(bench_cfg: config.Config, tmp_path: Path) -> None:
    rows = [bench_firmware.measure(bench_cfg, t, 400, tmp_path) for t in
            ("cortex-m0plus", "cortex-m4f")]
    text = plain(*bench_firmware.tables(rows))
    for needle in ("ehss_compensate", "float anchor", "Worst case from the code",
                   "Flash and RAM", "Worst-case stack", "cortex-m0plus", "cortex-m4f",
                   "by function"):
        assert needle in text
    for r in rows:
        lo, mean, hi = r["comp"]
        assert 0 < lo <= mean <= hi
        if r["static"]["ehss_compensate"] is not None:
            assert hi <= r["static"]["ehss_compensate"]
        assert r["stack_loop_seen"] <= r["stack_loop"]
        # the by-function profile (same 400 calls) accounts for every instruction
        assert sum(r["profile"].values()) == pytest.approx(mean, rel=1e-9)
