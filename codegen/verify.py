"""Back-to-back verification: the compiled C against the double model and the golden model.

:func:`envelope` sweeps every one of the 65536 u codes against a pressure grid (stated in
:func:`pressure_grid`) and reports the error in LSB of Q15 where the double result lies inside
(-1, 1), and whether the C saturates exactly (to +-32767) where it does not. It also compares
every vector with the golden integer model; with an oil-temperature schedule it repeats the
sweep (p1 coarser) at every temperature of the table, each edge against its own double
model. `ehss verify` prints the table and fails when the
error bound of the design (and the 1 LSB budget) is broken or any vector differs from the
golden model.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, cast

import numpy as np
from numpy.typing import NDArray
from rich.console import RenderableType

from . import golden, model
from .design import CompSet, Design
from .qformat import Q15_ONE, TOL_BACK_TO_BACK_LSB, q15_to_frac
from ehss.config.tables import key_values, pct, plain

ALL_U = np.arange(-32768, 32768, dtype=np.int64)


@dataclass
class Grid:
    p1: NDArray[np.int64]
    ps: NDArray[np.int64]
    pr: NDArray[np.int64]
    text: str


def pressure_grid(d: Design, n_p1: int = 64) -> Grid:
    """p1: n_p1 counts evenly from 0 to full scale (inversions P_1 > P_S and P_1 < P_R
    included); ps: the nominal supply and full scale; pr: the nominal tank and 0."""
    pmax = d.p_max_counts
    lsb = d.pressure_lsb_pa
    p1 = np.unique(np.round(np.linspace(0, pmax, n_p1)).astype(np.int64))
    ps = np.unique(np.array([min(pmax, round(d.supply_pa / lsb)), pmax], dtype=np.int64))
    pr = np.unique(np.array([0, min(pmax, round(d.tank_pa / lsb))], dtype=np.int64))
    text = (f"all 65536 u codes x p1 {len(p1)} values 0..{pmax} counts "
            f"x ps {[int(v) for v in ps]} x pr {[int(v) for v in pr]} "
            f"({65536 * len(p1) * len(ps) * len(pr):,} vectors)")
    return Grid(p1=p1, ps=ps, pr=pr, text=text)


def edge_table(d: Design) -> list[tuple[str, int, int, int, int]]:
    """The labelled edge cases of the compensator, (label, u, p1, ps, pr): demands 0, +-1,
    +-2 LSB, half and full scale and -32768, each at half supply, zero drop, an inversion,
    a drop of D_min, the sensors at 0 and at full scale, and the full drop."""
    pmax = d.p_max_counts
    ps = min(pmax, round(d.supply_pa / d.pressure_lsb_pa))
    pr = min(pmax, round(d.tank_pa / d.pressure_lsb_pa))
    mid = (ps + pr) // 2
    rows = []
    for u in (0, 1, -1, 2, -2, 16384, -16384, 32766, -32766, 32767, -32767, -32768):
        rows += [
            (f"u={u} at half supply", u, mid, ps, pr),
            (f"u={u} dp=0", u, ps if u >= 0 else pr, ps, pr),
            (f"u={u} dp<0 (inversion)", u, min(pmax, ps + 40) if u >= 0 else 0, ps,
             min(pmax, pr + 40)),
            (f"u={u} dp=D_min", u, ps - d.d_min if u >= 0 else pr + d.d_min, ps, pr),
            (f"u={u} sensors at 0", u, 0, 0, 0),
            (f"u={u} sensors at full scale", u, pmax, pmax, pmax),
            (f"u={u} full drop", u, 0 if u >= 0 else pmax, pmax, 0),
        ]
    return rows


def double_reference(d: Design, u: NDArray[np.int64], p1: NDArray[np.int64],
                     ps: NDArray[np.int64], pr: NDArray[np.int64],
                     k: CompSet | None = None) -> NDArray[np.float64]:
    """The double model's u' in LSB of Q15 (unrounded) at the same quantised inputs, each
    edge with its own parameters at the set's temperature (``k``, default the design's):
    P->A for u >= 0, A->T for u < 0.

    The drop is capped at the sensor's full scale as the C does (D_cap); within the sensor
    range that cap never acts."""
    k = d.design if k is None else k
    lsb = d.pressure_lsb_pa
    dp_counts = np.where(u < 0, p1 - pr, ps - p1)
    dp = np.minimum(dp_counts, d.d_cap) * lsb
    uf = q15_to_frac(u)
    return np.where(u < 0, model.compensate(k.edges[1].params, uf, dp),
                    model.compensate(k.edges[0].params, uf, dp)) * Q15_ONE


@dataclass
class Report:
    grid: str
    vectors: int
    inside: int
    max_err_lsb: float
    mean_err_lsb: float
    saturated_share: float
    sat_mismatches: int
    golden_mismatches: int
    bound_lsb: float
    worst: tuple[int, int, int, int]
    temperatures_c: tuple[float, ...] = ()   # the sets swept: the design's, then the table's
    worst_temp_c: float = 0.0

    @property
    def ok(self) -> bool:
        return (self.max_err_lsb <= min(self.bound_lsb, TOL_BACK_TO_BACK_LSB)
                and self.sat_mismatches == 0 and self.golden_mismatches == 0)

    def rows(self) -> list[tuple[str, str]]:
        """The report as what/value lines, for people (``--json`` has the values in full)."""
        return [
            ("grid", self.grid),
            ("vectors", f"{self.vectors:,}"),
            ("unsaturated (double inside (-1, 1))", f"{self.inside:,}"),
            ("max |C - double|", f"{self.max_err_lsb:.4f} LSB"),
            ("mean |C - double|", f"{self.mean_err_lsb:.4f} LSB"),
            ("error bound (design)", f"{self.bound_lsb:.4f} LSB (budget "
             f"{TOL_BACK_TO_BACK_LSB:g} LSB; 0.5 is correct rounding)"),
            ("share of the envelope saturated", pct(self.saturated_share, 2)),
            ("saturated but not exactly +-32767", f"{self.sat_mismatches}"),
            ("C != golden integer model", f"{self.golden_mismatches}"),
            ("constant sets (oil temperature)", self._sets_text()),
            ("worst vector (u, p1, ps, pr)", f"{self.worst} at {self.worst_temp_c:g} degC"),
            ("result", "PASS" if self.ok else "FAIL"),
        ]

    def _sets_text(self) -> str:
        t = self.temperatures_c
        if len(t) <= 1:
            return f"{t[0]:g} degC (the design's)" if t else "-"
        return (f"{t[0]:g} degC (the design's), then the table's {len(t) - 1}: {t[1]:g} to "
                f"{t[-1]:g} degC")

    def rich_table(self, title: str | None = None) -> RenderableType:
        return key_values(self.rows(), title=title)

    def table(self) -> str:
        """The report as plain text."""
        return plain(self.rich_table())


def compare(d: Design, c_out: NDArray[np.int64], u: NDArray[np.int64], p1: NDArray[np.int64],
            ps: NDArray[np.int64], pr: NDArray[np.int64],
            k: CompSet | None = None) -> dict[str, object]:
    """Error statistics of one batch of C results (computed with the set ``k``)."""
    ref = double_reference(d, u, p1, ps, pr, k)
    inside = np.abs(ref) < Q15_ONE
    err = np.abs(c_out - ref)
    err_in = np.where(inside, err, 0.0)
    sat_bad = (~inside) & (c_out != np.sign(ref) * Q15_ONE)
    gold = golden.compensate(d, u, p1, ps, pr, k)
    i = int(np.argmax(err_in))
    return dict(n=len(u), inside=int(inside.sum()), max=float(err_in.max(initial=0.0)),
                sum=float(err_in.sum()), sat=int((~inside).sum()), sat_bad=int(sat_bad.sum()),
                gold_bad=int((gold != c_out).sum()),
                worst=(int(u[i]), int(p1[i]), int(ps[i]), int(pr[i])))


def envelope(d: Design, compensate: Callable[..., NDArray[np.int64]],
             grid: Grid | None = None, *,
             progress: Callable[[int, int], None] | None = None,
             table_grid: Grid | None = None) -> Report:
    """Run ``compensate(u, p1, ps, pr) -> int array`` (the C's ehss_compensate) over the
    whole envelope; with a temperature schedule also ``compensate(u, p1, ps, pr,
    oil_temp_dc=t)`` (ehss_compensate_with(ehss_comp_for_temp(t))) at every table entry, on
    ``table_grid`` (default: the grid with p1 at 8 values). ``progress(vectors done, vectors in
    all)`` is called after each batch."""
    grid = grid or pressure_grid(d)
    sweeps: list[tuple[CompSet, int | None, Grid]] = [(d.design, None, grid)]
    if d.schedule.on:
        tg = table_grid or pressure_grid(d, n_p1=8)
        sweeps += [(k, d.schedule.min_dc + i * d.schedule.step_dc, tg)
                   for i, k in enumerate(d.sets[:d.schedule.count])]
    n_all = sum(len(ALL_U) * len(g.p1) * len(g.ps) * len(g.pr) for _k, _t, g in sweeps)
    tot = dict(n=0, inside=0, max=0.0, sum=0.0, sat=0, sat_bad=0, gold_bad=0)
    worst = (0, 0, 0, 0)
    worst_t = d.design.temp_c
    for k, t_dc, g in sweeps:
        kw = {} if t_dc is None else {"oil_temp_dc": t_dc}
        for ps in g.ps:
            for pr in g.pr:
                uu, pp = np.meshgrid(ALL_U, g.p1, indexing="ij")
                u, p1 = uu.ravel(), pp.ravel()
                psv = np.full_like(u, ps)
                prv = np.full_like(u, pr)
                r = compare(d, compensate(u, p1, psv, prv, **kw), u, p1, psv, prv, k)
                r_max = cast(float, r["max"])
                if r_max >= tot["max"]:
                    worst = r["worst"]  # type: ignore[assignment]
                    worst_t = k.temp_c
                for key in ("n", "inside", "sum", "sat", "sat_bad", "gold_bad"):
                    tot[key] += r[key]  # type: ignore[operator]
                tot["max"] = max(tot["max"], r_max)
                if progress is not None:
                    progress(int(tot["n"]), n_all)
    text = grid.text if len(sweeps) == 1 else (
        f"{grid.text}; and at each of the {d.schedule.count} table temperatures: "
        f"{sweeps[1][2].text}")
    return Report(grid=text, vectors=int(tot["n"]), inside=int(tot["inside"]),
                  max_err_lsb=float(tot["max"]),
                  mean_err_lsb=float(tot["sum"]) / max(1, int(tot["inside"])),
                  saturated_share=int(tot["sat"]) / max(1, int(tot["n"])),
                  sat_mismatches=int(tot["sat_bad"]), golden_mismatches=int(tot["gold_bad"]),
                  bound_lsb=d.error_bound_lsb, worst=worst,
                  temperatures_c=tuple(k.temp_c for k, _t, _g in sweeps), worst_temp_c=worst_t)
