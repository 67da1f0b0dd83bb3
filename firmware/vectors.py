"""Canned inputs for the ARM runs: compensator and loop-step vectors, their C header, and the
design constants of the float anchor.

:func:`comp_vectors` (the labelled edge table, then seeded random ones) and
:func:`step_vectors` feed Unicorn and the benchmark; a selection of them is compiled into the
QEMU image as ``ehss_vectors.h`` (:func:`vectors_header`, from ``templates/ehss_vectors.h.j2``).
:func:`float_defines` gives ``bench/comp_float.c`` the design's constants.
"""

from __future__ import annotations

import numpy as np

from ehss import __version__
from ehss.config import Config, config_sha256
from ehss.codegen.model import compensator_from_config
from ehss.codegen.qformat import Q15_ONE
from ehss.codegen.templating import banner_lines, environment

COMP_DTYPE = np.dtype([("u", "<i2"), ("p1", "<u2"), ("ps", "<u2"), ("pr", "<u2")])
STEP_DTYPE = np.dtype([("ref", "<i4"), ("pos", "<i4"), ("p1", "<u2"), ("ps", "<u2"),
                       ("pr", "<u2")])


def float_defines(cfg: Config) -> list[str]:
    """-D flags giving comp_float.c the design's constants (as float literals)."""
    p = compensator_from_config(cfg)
    dn_counts = p.dp_nominal / cfg.sensors.pressure.lsb_pa
    kp_counts = cfg.controller.K_p * cfg.sensors.position.lsb_m

    def lit(x: float) -> str:
        return f"{float(x):.9e}f"

    return [f"-DEHSS_F_LAMBDA={lit(p.lam)}", f"-DEHSS_F_MU={lit(p.mu)}",
            f"-DEHSS_F_INV_DN={lit(1.0 / dn_counts)}", f"-DEHSS_F_DELTA_MIN={lit(p.delta_min)}",
            f"-DEHSS_F_KP_COUNTS={lit(kp_counts)}",
            f"-DEHSS_F_U_LIMIT={lit(cfg.controller.u_limit)}"]


def edge_comp_vectors(cfg: Config) -> np.ndarray:
    """The labelled edge table for ehss_compensate: demand extremes and +-1 LSB around zero and
    half scale, against pressure triples at zero, full scale, the counter limit, equal
    pressures (no drop), reversed drops, and the nominal supply."""
    pmax = int(cfg.sensors.pressure.max_counts)
    lsb = cfg.sensors.pressure.lsb_pa
    ps_nom = min(int(round(cfg.supply.P_S / lsb)), 65535)
    pr_nom = min(int(round(cfg.supply.P_R / lsb)), 65535)
    us = [0, 1, -1, 2, -2, 100, -100, 16383, 16384, -16384, Q15_ONE - 1, -(Q15_ONE - 1),
          Q15_ONE, -Q15_ONE, -32768]
    pvals = sorted({0, 1, ps_nom // 50, ps_nom // 2, ps_nom - 1, ps_nom, ps_nom + 1, pmax,
                    min(pmax + 1, 65535), 65535, pr_nom})
    rows = []
    for u in us:
        for p1 in pvals:
            for ps in (0, ps_nom, pmax, 65535, p1):
                for pr in (0, pr_nom, p1, 65535):
                    rows.append((u, p1, ps, pr))
    arr = np.array(sorted(set(rows)), dtype=np.int64)
    out = np.zeros(len(arr), dtype=COMP_DTYPE)
    for i, k in enumerate(("u", "p1", "ps", "pr")):
        out[k] = arr[:, i]
    return out


def comp_vectors(cfg: Config, n: int, seed: int = 5) -> np.ndarray:
    """At least ``n`` compensator inputs: the edge table, then seeded random ones (half over the
    sensors' range, half over the whole uint16 range)."""
    edge = edge_comp_vectors(cfg)
    rng = np.random.default_rng(seed)
    m = max(n - len(edge), 0)
    pmax = int(cfg.sensors.pressure.max_counts)
    rnd = np.zeros(m, dtype=COMP_DTYPE)
    rnd["u"] = rng.integers(-32768, 32768, m)
    half = m // 2
    for k in ("p1", "ps", "pr"):
        rnd[k][:half] = rng.integers(0, pmax + 1, half)
        rnd[k][half:] = rng.integers(0, 65536, m - half)
    # a quarter of the in-range ones with a realistic supply and tank
    lsb = cfg.sensors.pressure.lsb_pa
    q = half // 2
    rnd["ps"][:q] = np.clip(rng.normal(cfg.supply.P_S / lsb, 0.05 * cfg.supply.P_S / lsb, q),
                            0, pmax).astype(np.uint16)
    rnd["pr"][:q] = np.clip(rng.normal(cfg.supply.P_R / lsb, 200.0, q), 0, pmax).astype(
        np.uint16)
    return np.concatenate([edge, rnd])


def step_vectors(cfg: Config, n: int, seed: int = 7) -> np.ndarray:
    """A loop-step sequence: a position trajectory (steps and ramps near the reference, then
    far errors and the int32 extremes) with pressures that move and sometimes fault."""
    rng = np.random.default_rng(seed)
    pos_max = int(cfg.sensors.position.max_counts)
    pmax = int(cfg.sensors.pressure.max_counts)
    lsb = cfg.sensors.pressure.lsb_pa
    out = np.zeros(n, dtype=STEP_DTYPE)
    t = np.arange(n)
    ref = (pos_max // 2 + (pos_max // 40) * np.sin(2 * np.pi * t / 500.0)).astype(np.int64)
    pos = ref + rng.integers(-3000, 3001, n)
    k = n // 5
    pos[k:2 * k] = rng.integers(0, pos_max + 1, k)
    ref[2 * k:3 * k] = rng.integers(-(2 ** 31), 2 ** 31, k)
    pos[2 * k:3 * k] = rng.integers(-(2 ** 31), 2 ** 31, k)
    edge = np.array([0, 1, -1, pos_max, -pos_max, 2 ** 31 - 1, -(2 ** 31)], dtype=np.int64)
    e = min(len(edge) ** 2, n - 3 * k)
    ref[3 * k:3 * k + e] = np.repeat(edge, len(edge))[:e]
    pos[3 * k:3 * k + e] = np.tile(edge, len(edge))[:e]
    out["ref"] = ref
    out["pos"] = pos
    ps = np.clip(rng.normal(cfg.supply.P_S / lsb, 0.02 * cfg.supply.P_S / lsb, n), 0, pmax)
    p1 = np.clip(ps * (0.4 + 0.45 * np.sin(2 * np.pi * t / 300.0) ** 2), 0, pmax)
    pr = np.clip(rng.normal(cfg.supply.P_R / lsb + 100.0, 50.0, n), 0, pmax)
    out["ps"] = ps.astype(np.uint16)
    out["p1"] = p1.astype(np.uint16)
    out["pr"] = pr.astype(np.uint16)
    # faults: a stretch of P_1 at full scale under a lost supply (above the bound the
    # cylinder's force balance allows, where the config's check can fire), and raw uint16
    # garbage
    j = 4 * k
    f = max(1, min(50, (n - j) // 3))
    out["p1"][j:j + f] = pmax
    out["ps"][j:j + f] = 0
    g0 = j + 2 * f
    if g0 < n:
        g = rng.integers(0, 65536, (3, n - g0))
        out["p1"][g0:], out["ps"][g0:], out["pr"][g0:] = g
    return out


def _i16(v: int) -> str:
    """An int16 as a C literal (INT16_MIN has no literal of its own type)."""
    return "INT16_MIN" if v == -32768 else str(v)


def _i32(v: int) -> str:
    return "INT32_MIN" if v == -(2 ** 31) else str(v)


def vectors_header(cfg: Config, comp: np.ndarray, steps: np.ndarray) -> str:
    """ehss_vectors.h for main_qemu.c: the canned inputs as C tables (each row's initializer
    is formatted here; the template lays the file out)."""
    comp_rows = [f"{{{_i16(int(r['u']))}, {int(r['p1'])}u, {int(r['ps'])}u, {int(r['pr'])}u}}"
                 for r in comp]
    step_rows = [f"{{{_i32(int(r['ref']))}, {_i32(int(r['pos']))}, {int(r['p1'])}u, "
                 f"{int(r['ps'])}u, {int(r['pr'])}u}}" for r in steps]
    return environment().get_template("ehss_vectors.h.j2").render(
        banner=banner_lines(__version__, config_sha256(cfg)), n_comp=len(comp),
        n_step=len(steps), comp=comp_rows, steps=step_rows)
