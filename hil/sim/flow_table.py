"""The plant's law ``table``: a measured flow map (a flow-test CSV, :mod:`ehss.config.flowtest`)
as a regular grid per edge, evaluated bilinearly (docs/plant.md, "The law table").

:func:`load_grids` reads ``plant.flow_table`` once (a regular file of at most
:data:`~ehss.config.files.FLOW_TABLE_BYTES_MAX` bytes, checked before it is read, and of at
most ``flowtest.MAX_ROWS`` points, checked row by row as it is parsed; an error names the key
and quotes nothing of the file) and builds one :class:`EdgeGrid` for every edge whose law is
``table``.
The grid's nodes are the edge's spool positions s (the signed spool
position of the CSV's ``spool`` column, a fraction of x_max) and the square roots r of its drops
(in r = sqrt(dp) the flow of an orifice is smooth: linear where it is turbulent, quadratic where
it is laminar):

- the axes are the distinct measured values (at most :data:`AXIS_MAX` each; beyond that, that
  many evenly spread among them), points with dp = 0 left out (their flow is 0 by the
  extrapolation below), repeated points averaged;
- the flow at a node is the linear interpolation over the Delaunay triangulation of the points
  in (s, r), both axes scaled to their range (``scipy.interpolate.griddata``); a node outside
  the points' convex hull takes the flow of the nearest point. A flow test on a lattice of
  spool positions x drops (every drop measured at every spool position) is the grid itself.

Between the nodes the flow is bilinear in (s, r). Outside the measured range:

- spool: clamped to the measured range (the flow at the nearest measured spool position);
- below the smallest drop dp_0: laminar, linear in dp down to 0: q(s, dp_0) dp / dp_0;
- above the largest drop dp_1: turbulent, q(s, dp_1) sqrt(dp / dp_1);
- a negative drop reverses the flow: q(s, -dp) = -q(s, dp).

The same grid, packed by :meth:`EdgeGrid.packed` (``[ns, nd, s..., r..., q...]``, q row by row
of s), is evaluated by ``table_flow`` in ``hil/sim/plant_core.c`` with the same arithmetic as
:meth:`EdgeGrid.flow`.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ehss.config import flowtest
from ehss.config import PLANT_EDGES, Config, input_path
from ehss.config.errors import EhssError, InputFileError
from ehss.config.files import FLOW_TABLE_BYTES_MAX, read_bytes
from ehss.codegen.model import plant_edges

Array = NDArray[np.float64]

# nodes per axis (hil/sim/plant_core.h: EHSS_PLANT_TABLE_MAX holds 4 such grids)
AXIS_MAX = 128


@dataclass(frozen=True)
class EdgeGrid:
    """One edge's flow map: q[i, j] (m^3/s) at spool position spool[i] and drop r[j]^2 (Pa)."""

    spool: Array      # (ns,), strictly increasing
    r: Array          # (nd,), strictly increasing, r[0] > 0 (sqrt of Pa)
    q: Array          # (ns, nd), >= 0

    def packed(self) -> Array:
        """The grid as ``hil/sim/plant_core.c`` reads it: ns, nd, the spool axis, the r axis, q."""
        return np.concatenate(([len(self.spool), len(self.r)], self.spool, self.r,
                               self.q.ravel()))

    def flow(self, s: ArrayLike, dp: ArrayLike) -> Array:
        """Signed flow (m^3/s) at spool position s (fraction of x_max) and drop dp (Pa)."""
        s = np.asarray(s, dtype=np.float64)
        dp = np.asarray(dp, dtype=np.float64)
        sa, ra, q = self.spool, self.r, self.q
        adp = np.abs(dp)
        r = np.sqrt(adp)
        sc = np.minimum(np.maximum(s, sa[0]), sa[-1])
        rc = np.minimum(np.maximum(r, ra[0]), ra[-1])
        i = np.clip(np.searchsorted(sa, sc, side="right") - 1, 0, len(sa) - 2)
        j = np.clip(np.searchsorted(ra, rc, side="right") - 1, 0, len(ra) - 2)
        ts = (sc - sa[i]) / (sa[i + 1] - sa[i])
        tr = (rc - ra[j]) / (ra[j + 1] - ra[j])
        lo = q[i, j] * (1.0 - tr) + q[i, j + 1] * tr
        hi = q[i + 1, j] * (1.0 - tr) + q[i + 1, j + 1] * tr
        out = lo * (1.0 - ts) + hi * ts
        out = np.where(r < ra[0], out * (adp / (ra[0] * ra[0])), out)
        out = np.where(r > ra[-1], out * (r / ra[-1]), out)
        return np.where(dp < 0.0, -out, out)


def _axis(values: Array) -> Array:
    """The distinct values, or AXIS_MAX of them evenly spread when there are more."""
    u = np.unique(values)
    if len(u) > AXIS_MAX:
        u = u[np.round(np.linspace(0, len(u) - 1, AXIS_MAX)).astype(int)]
    return u


def grid_from_points(spool: ArrayLike, dp_pa: ArrayLike, q_m3s: ArrayLike, *,
                     what: str) -> EdgeGrid:
    """The regular grid of one edge's scattered points (see the module docstring); ``what``
    names the edge in the error for points that span no area."""
    from scipy.interpolate import griddata  # type: ignore[import-untyped]
    from scipy.spatial import QhullError  # type: ignore[import-untyped]

    s = np.asarray(spool, dtype=np.float64)
    dp = np.asarray(dp_pa, dtype=np.float64)
    q = np.asarray(q_m3s, dtype=np.float64)
    keep = dp > 0.0
    s, r, q = s[keep], np.sqrt(dp[keep]), q[keep]
    pts, inv = np.unique(np.column_stack((s, r)), axis=0, return_inverse=True)
    inv = inv.ravel()
    qm = np.bincount(inv, weights=q) / np.bincount(inv)
    sa, ra = _axis(pts[:, 0]), _axis(pts[:, 1])
    if len(sa) < 2 or len(ra) < 2:
        raise EhssError(f"{what}: points at {len(sa)} spool position(s) and {len(ra)} drop(s) "
                        "above 0; the law table needs at least 2 of each")
    if len(pts) == len(sa) * len(ra) == len(np.unique(pts[:, 0])) * len(np.unique(pts[:, 1])):
        # a lattice: every node is a point (np.unique sorted them spool-major)
        return EdgeGrid(spool=sa, r=ra, q=qm.reshape(len(sa), len(ra)))
    gs, gr = np.meshgrid(sa, ra, indexing="ij")
    try:
        g = griddata(pts, qm, (gs, gr), method="linear", rescale=True)
    except QhullError:
        raise EhssError(f"{what}: the points lie on one line in (spool, drop); the law table "
                        "needs points that span an area") from None
    out = np.isnan(g)
    if out.any():
        g[out] = griddata(pts, qm, (gs[out], gr[out]), method="nearest", rescale=True)
    return EdgeGrid(spool=sa, r=ra, q=g)


# the grids of the last flow tests read, by (path, sha256 of the content, edges): a steady
# test builds a plant per point, and reads its table once for all of them
_GRIDS: dict[tuple[Path, str, tuple[str, ...]], dict[str, EdgeGrid]] = {}
_GRIDS_KEPT = 8


def _grids_of_file(path: Path, raw: bytes, edges: tuple[str, ...]) -> dict[str, EdgeGrid]:
    """The grids of ``edges`` of the flow test ``raw`` read from ``path``, parsed once per
    content."""
    key = (path, hashlib.sha256(raw).hexdigest(), edges)
    if key not in _GRIDS:
        if len(_GRIDS) >= _GRIDS_KEPT:
            del _GRIDS[next(iter(_GRIDS))]
        _GRIDS[key] = _grids(path, raw, edges)
    return _GRIDS[key]


def _grids(path: Path, raw: bytes, edges: tuple[str, ...]) -> dict[str, EdgeGrid]:
    try:
        ft = flowtest.parse(raw, path)
    except EhssError as err:        # its message names the file and never quotes it
        raise EhssError(f"plant.flow_table: {err}") from None
    out = {}
    for e in edges:
        pts = ft.edges.get(e.upper())
        if pts is None:
            raise EhssError(f"plant.flow_table: {path} has no points for edge {e.upper()}, whose "
                            f"law is table (plant.{e}.law or plant.law); allowed: a flow test "
                            f"with rows for {e.upper()}, or another law for that edge")
        out[e] = grid_from_points(pts.spool, pts.dp_pa, pts.q_m3s,
                                  what=f"plant.flow_table: {path}: edge {e.upper()}")
    return out


def load_grids(cfg: Config) -> dict[str, EdgeGrid]:
    """The grid of every edge whose law is table, from ``plant.flow_table``."""
    laws = plant_edges(cfg)
    names = tuple(e for e in PLANT_EDGES if laws[e].law == "table")
    if not names:
        return {}
    path = input_path(cfg, cfg.plant.flow_table)
    try:
        raw = read_bytes(path, FLOW_TABLE_BYTES_MAX)
    except InputFileError as e:
        raise EhssError(f"plant.flow_table: {path}: {e.detail}") from None
    return dict(_grids_of_file(path, raw, names))
