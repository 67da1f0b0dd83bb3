"""A datasheet's points as the points of single edges (docs/flowtest.md, "A datasheet").

A datasheet gives the flow through the valve, not through one edge: along a path of two
edges in series under the total valve drop (``PA-BT``: P->A, the load ports joined, B->T;
``PB-AT``), and the null leakage from P to T with the ports A and B blocked (``PT``). With the
edges of a path alike (the symmetric valve a datasheet describes, "3.5 MPa per edge" at a 7 MPa
valve drop), each of them passes the path's flow at half its drop; and at null, with all four
alike, each of the two paths P->A->T and P->B->T carries half the leakage at half the supply
drop per edge. So:

* a path row (s, dp, q) is a point (s, dp / 2, q) of each of its two edges;
* a leakage row (0, dp, q) is a point (0, dp / 2, q / 2) of every edge.

Each such point keeps the CSV line of its row, and says where it came from (``source``).
"""

from __future__ import annotations

import numpy as np

from ehss.config.flowtest import EDGES, LEAK, PATHS, EdgePoints, FlowTest


def _derived(pts: EdgePoints, source: str, q_factor: float) -> EdgePoints:
    return EdgePoints(spool=pts.spool, dp_pa=0.5 * pts.dp_pa, q_m3s=q_factor * pts.q_m3s,
                      temp_c=pts.temp_c, lines=pts.lines,
                      source=np.full(len(pts.lines), source))


def _join(parts: list[EdgePoints]) -> EdgePoints:
    if len(parts) == 1:
        return parts[0]
    temps = [p.temp_c for p in parts if p.temp_c is not None]
    return EdgePoints(spool=np.concatenate([p.spool for p in parts]),
                      dp_pa=np.concatenate([p.dp_pa for p in parts]),
                      q_m3s=np.concatenate([p.q_m3s for p in parts]),
                      temp_c=np.concatenate(temps) if len(temps) == len(parts) else None,
                      lines=np.concatenate([p.lines for p in parts]),
                      source=np.concatenate([p.sources for p in parts]))


def edge_points(test: FlowTest) -> dict[str, EdgePoints]:
    """Every edge's points: its own rows, then those of the datasheet's rows (module
    docstring), in the order of EDGES; only the edges with points."""
    parts: dict[str, list[EdgePoints]] = {e: [] for e in EDGES}
    for edge, pts in test.edges.items():
        parts[edge].append(pts)
    for path, pts in test.datasheet.items():
        if path == LEAK:
            for edge in EDGES:
                parts[edge].append(_derived(pts, LEAK, 0.5))
        else:
            for edge in PATHS[path]:
                parts[edge].append(_derived(pts, path, 1.0))
    return {e: _join(p) for e, p in parts.items() if p}
