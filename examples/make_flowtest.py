"""Regenerate the example flow test, examples/flowtest.csv (docs/plant.md, "The example flow
test")::

    python -m ehss.examples.make_flowtest [OUT.csv]

It samples the plant of examples/flowtest-plant.toml (law pcr, C_dt 0.66 on P->A and 0.58 on
A->T, p_cr 0.35 MPa, underlap 0.015, leakage 1e-13 m^3/(s Pa) on every edge) with
:func:`ehss.hil.sim.flow_sample.sample_flowtest` at the spool positions ``SPOOLS`` and the drops
``DPS_PA``, with 1.5 % relative Gaussian noise (seed ``SEED``), then spoils ``OUTLIERS`` rows
(picked by the same generator) by a factor each, as a misread gauge would. Without OUT it
writes examples/flowtest.csv; the tests check that the shipped file is what this writes.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from ehss import config
from ehss.config import flowtest
from ehss.hil.sim.flow_sample import Row, sample_flowtest

HERE = Path(__file__).resolve().parent
CONFIG = HERE / "flowtest-plant.toml"
CSV = HERE / "flowtest.csv"
_NEAR = (0.0, 0.005, 0.01, 0.02, 0.03, 0.05, 0.075, 0.1, 0.15)
SPOOLS = tuple(sorted({*(-s for s in _NEAR), *_NEAR, *(sg * s for sg in (-1, 1)
                                                      for s in (0.2, 0.3, 0.4, 0.6, 0.8, 1.0))}))
DPS_PA = (0.05e6, 0.1e6, 0.2e6, 0.35e6, 0.5e6, 0.75e6, 1e6, 1.5e6, 2e6, 3e6, 4e6, 5e6)
NOISE = 0.015
SEED = 20261215
OUTLIERS = (1.4, 0.6, 1.25)       # the factors of the spoiled rows


def rows() -> list[Row]:
    """The example's rows: the sampled flow test with its outliers."""
    cfg = config.load(CONFIG)
    out = sample_flowtest(cfg, spools=SPOOLS, dps_pa=DPS_PA, noise=NOISE, seed=SEED)
    rng = np.random.default_rng(SEED + 1)
    for i, factor in zip(rng.choice(len(out), size=len(OUTLIERS), replace=False), OUTLIERS):
        edge, s, dp, q, t = out[int(i)]
        out[int(i)] = (edge, s, dp, q * factor, t)
    return out


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    path = Path(args[0]) if args else CSV
    data = rows()
    flowtest.write(path, data)
    print(f"wrote {path}: {len(data)} points")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
