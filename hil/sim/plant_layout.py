"""The layout of the plant's state and parameter vectors: the one definition that the numpy plant
(:mod:`.plant`), its C core (``plant_core.c``), the loop in C (``loop_in_c.c``) and the native
plant's C (``hil/native/``) all index by.

Python reads the tuples here; C includes ``plant_layout.h``, which :func:`header_text` writes from
the same tuples (``python -m ehss.hil.sim.plant_layout`` rewrites it; a test checks that the
file in the package is current). Each C name is its Python name upper-cased behind a prefix
that says which vector it indexes: ``ST_`` the state, ``K_`` the scalar parameters, ``E_`` the
fields of one edge's block, ``EDGE_`` the edges, ``LAW_`` the law codes.

The parameter vector is the scalars, then one block of :data:`EDGE_FIELDS` per edge of
:data:`~ehss.config.PLANT_EDGES` (PA, AT, PB, BT), from ``K_EDGES`` on.
"""

from __future__ import annotations

import sys
from pathlib import Path

from ehss.config import PLANT_EDGES
from ehss.config.resources import package_dir

# (name, meaning) in vector order
STATE_FIELDS = (
    ("xv", "spool position, fraction of L"), ("vv", "spool velocity, 1/s"),
    ("y", "piston position from the rodless end, m"), ("v", "piston velocity, m/s"),
    ("m1", "oil in chamber A as a volume at zero pressure, m^3"),
    ("m2", "oil in chamber B as a volume at zero pressure, m^3"),
    ("mL1", "oil in load chamber 1, m^3"), ("mL2", "oil in load chamber 2, m^3"),
    ("qA", "net flow into chamber A, integrated, m^3"),
    ("qB", "net flow into chamber B, integrated, m^3"),
    ("temp_c", "oil temperature, degC"))
SCALAR_FIELDS = (
    ("walther_A", "Walther law constant A"), ("walther_B", "Walther law constant B"),
    ("nu", "kinematic viscosity, m^2/s"), ("rho", "oil density, kg/m^3"),
    ("w", "area gradient, m"), ("L", "maximum opening, m"),
    ("nu_walther", "1: viscosity from the Walther law at the state's temperature"),
    ("lap_sharp", "1: sharp underlap edges"), ("P_S", "supply pressure, Pa"),
    ("P_R", "tank pressure, Pa"), ("wv", "spool natural frequency, rad/s"),
    ("zeta", "spool damping ratio"), ("A1", "rodless piston area, m^2"),
    ("A2", "rod-side piston area, m^2"), ("stroke", "stroke, m"),
    ("Vh", "hose volume per chamber, m^3"), ("beta", "bulk modulus, Pa"),
    ("M", "moving mass, kg"), ("b", "viscous friction coefficient, N s/m"),
    ("Fc", "Coulomb friction, N"), ("vc", "Coulomb friction smoothing velocity, m/s"),
    ("Cl", "cross-port leakage, m^3/(s Pa)"), ("AL1", "load cylinder piston area, m^2"),
    ("AL2", "load cylinder annulus area, m^2"),
    ("VLh", "load cylinder hose volume per chamber, m^3"),
    ("Krv", "relief valve flow gain, m^3/(s Pa)"),
    ("Kck", "check valve flow gain, m^3/(s Pa)"),
    ("Pc", "load charge pressure, Pa"),
    ("relief_ext", "relief setting of load chamber 1 (extending), Pa"),
    ("relief_ret", "relief setting of load chamber 2 (retracting), Pa"),
    ("F_ext", "external force, positive opposes extension, N"),
    ("temp_rate", "oil warming rate, degC/s"),
    ("temp_end", "oil temperature where its profile ends, degC"))
EDGE_FIELD_MEANINGS = (
    ("law", "law code (LAW_*)"), ("C_dt", "turbulent discharge coefficient"),
    ("R_c", "laminar resistance coefficient"), ("p_cr", "critical pressure of law pcr, Pa"),
    ("underlap", "underlap (overlap < 0), fraction of L"),
    ("leakage", "laminar leakage, m^3/(s Pa)"), ("table_at", "start of its grid in the table"))
LAWS = ("paper", "pcr", "table")          # law codes 0, 1, 2

STATE = tuple(n for n, _ in STATE_FIELDS)
SCALARS = tuple(n for n, _ in SCALAR_FIELDS)
EDGE_FIELDS = tuple(n for n, _ in EDGE_FIELD_MEANINGS)
PARAMS = SCALARS + tuple(f"{e}_{f}" for e in PLANT_EDGES for f in EDGE_FIELDS)

HEADER = "plant_layout.h"


def _enum(prefix: str, fields: tuple[tuple[str, str], ...], count: str, what: str) -> list[str]:
    width = max(len(prefix + n) for n, _ in fields) + len(" = 00,")
    lines = [f"/* {what} */", "enum {"]
    for i, (name, meaning) in enumerate(fields):
        item = f"    {prefix}{name.upper()} = {i},"
        lines.append(f"{item:<{width + 4}} /* {meaning} */")
    lines += [f"    {count} = {len(fields)}", "};", ""]
    return lines


def header_text() -> str:
    """``plant_layout.h`` from the tuples above (byte-stable)."""
    lines = [
        "/* plant_layout.h - the indices of the plant's state and parameter vectors.",
        " *",
        " * Generated from hil/sim/plant_layout.py (python -m ehss.hil.sim.plant_layout); do not",
        " * edit. The parameter vector is the K_ scalars, then one block of E_FIELDS numbers",
        " * per edge (EDGE_*) from K_EDGES on: field f of edge e is at K_EDGES + e * E_FIELDS + f.",
        " */",
        "#ifndef EHSS_PLANT_LAYOUT_H",
        "#define EHSS_PLANT_LAYOUT_H",
        "",
        *_enum("ST_", STATE_FIELDS, "EHSS_PLANT_NSTATE", "The state vector."),
        *_enum("K_", SCALAR_FIELDS, "K_EDGES", "The scalar parameters; the edge blocks follow."),
        *_enum("E_", EDGE_FIELD_MEANINGS, "E_FIELDS", "The fields of one edge's block."),
        *_enum("EDGE_", tuple((e, f"edge {e.upper()}") for e in PLANT_EDGES), "EDGE_COUNT",
               "The edges, in the order of their blocks."),
        *_enum("LAW_", tuple((law, f"law {law}") for law in LAWS), "LAW_COUNT",
               "The law codes of E_LAW."),
        "/* Numbers in the parameter vector. */",
        f"#define EHSS_PLANT_NPARAMS {len(PARAMS)}",
        "",
        "#endif",
        "",
    ]
    return "\n".join(lines)


def header_path() -> Path:
    return package_dir("ehss.hil.sim") / HEADER


def rewrite_header(path: Path, text: str, argv: list[str] | None = None) -> int:
    """Write a generated header's ``text`` to ``path`` (``--check`` in ``argv``, the command
    line by default: write nothing, exit status 1 if the file is not ``text``)."""
    args = sys.argv[1:] if argv is None else argv
    if args == ["--check"]:
        return 0 if path.read_text() == text else 1
    path.write_text(text)
    return 0


def main(argv: list[str] | None = None) -> int:
    """Rewrite ``plant_layout.h`` in the package folder (``--check``: exit 1 if it is stale)."""
    return rewrite_header(header_path(), header_text(), argv)


if __name__ == "__main__":
    raise SystemExit(main())
