"""The oil's kinematic viscosity as a function of its temperature (docs/oil.md).

``law = "fixed"`` (``[oil.viscosity]``): ``oil.nu_m2_s`` at every temperature.
``law = "walther"``: the Walther equation of ASTM D341,

    log10(log10(Z)) = A - B log10(T),   Z = nu + 0.7 + exp(-1.47 - 1.84 nu - 0.51 nu^2),

nu in mm^2/s (cSt), T in kelvin, through two points: given as (t1_c, nu1_m2_s) and
(t2_c, nu2_m2_s), or derived from an ISO VG grade and its viscosity index.

An ISO VG grade (ISO 3448) is the kinematic viscosity at 40 degC in mm^2/s. The viscosity
index of ASTM D2270 is a function of the viscosities at 40 degC (U) and 100 degC (Y):
VI = 100 (L - U) / (L - H) where U > H (procedure A), and VI = (10^N - 1) / 0.00715 + 100 with
N = (log H - log U) / log Y where U <= H (procedure B); L and H are the 40 degC viscosities of
the reference oils of VI 0 and VI 100 that have the same Y, read from the standard's Table 1
(linear interpolation) for Y from 2 to 70 mm^2/s and from its quadratics above 70 mm^2/s.
D2270 defines no VI for Y below 2 mm^2/s.

Source of L and H: ``chemicals.viscosity.viscosity_index`` of the Chemical Engineering Design
Library (the ``chemicals`` package), which carries Table 1 and the quadratics of ASTM
D2270-10(2016) (doi:10.1520/D2270-10R16) and is the forward function here. The procedure and
its worked examples are as reproduced at dgaequipment.com (ASTM D2270 sections 5 and 6):
U = 73.30, Y = 8.86 mm^2/s, with L = 119.94 and H = 69.48 from Table 1, gives VI = 92.43;
U = 22.83, Y = 5.05 mm^2/s, with H = 28.97, gives VI = 156.37; tests/test_oil.py checks both
(and the ASTM D341 examples that docs/oil.md cites). :func:`kv100_from_vi` inverts the index
for Y at U = the grade (``scipy.optimize.brentq``); the Walther line then goes through
(40 degC, VG) and (100 degC, Y).
"""

from __future__ import annotations

import functools
import math
from typing import Any

import numpy as np

# scipy and chemicals are imported by the functions of the Walther law and the ISO VG grade
# that use them: a config with the fixed law (the default) never loads them, which halves the
# start of every command that generates the C (ehss node on a small Linux controller above all)
from ehss.config import Oil
from ehss.config.errors import ConfigError

KELVIN = 273.15
CST = 1e-6          # m^2/s per mm^2/s
GRADE_T_C = 40.0    # ISO 3448: the grade is the viscosity at 40 degC
KV100_T_C = 100.0   # ASTM D2270's second temperature
KV100_MIN_CST = 2.0  # ASTM D2270 defines no viscosity index below this viscosity at 100 degC


def _z(nu_cst: float) -> float:
    """ASTM D341's Z of a viscosity (mm^2/s)."""
    return nu_cst + 0.7 + math.exp(-1.47 - 1.84 * nu_cst - 0.51 * nu_cst * nu_cst)


def _nu_from_z(z: Any) -> Any:
    """The inverse of :func:`_z` (elementwise; Newton's method, which converges in a few steps
    from nu = Z - 0.7 since the small-viscosity correction is smooth and below 0.2 mm^2/s)."""
    z = np.asarray(z, dtype=np.float64)

    def excess(nu: Any) -> Any:
        return nu + 0.7 + np.exp(-1.47 - 1.84 * nu - 0.51 * nu * nu) - z

    def slope(nu: Any) -> Any:
        return 1.0 - (1.84 + 1.02 * nu) * np.exp(-1.47 - 1.84 * nu - 0.51 * nu * nu)

    from scipy.optimize import newton
    return newton(excess, z - 0.7, fprime=slope, tol=1e-14, rtol=1e-14, maxiter=50)


def _z_is_one() -> float:
    """The viscosity (mm^2/s) where Z = 1, by bisection on [0, 1] (Z rises with the viscosity
    there: 0.93 at 0, 1.7 at 1) down to adjacent doubles."""
    lo, hi = 0.0, 1.0
    while True:
        mid = 0.5 * (lo + hi)
        if mid in (lo, hi):
            return hi
        if _z(mid) < 1.0:
            lo = mid
        else:
            hi = mid


# Below this viscosity Z <= 1 and the double logarithm of Walther's law is undefined.
WALTHER_NU_MIN_CST = _z_is_one()


def walther_constants(t1_c: float, nu1: float, t2_c: float, nu2: float) -> tuple[float, float]:
    """(A, B) of the Walther line through two points (degC, m^2/s)."""
    y1 = math.log10(math.log10(_z(nu1 / CST)))
    y2 = math.log10(math.log10(_z(nu2 / CST)))
    x1, x2 = math.log10(t1_c + KELVIN), math.log10(t2_c + KELVIN)
    b = (y1 - y2) / (x2 - x1)
    return y1 + b * x1, b


def vi_of(kv40_cst: float, kv100_cst: float) -> float:
    """ASTM D2270 viscosity index of an oil of these viscosities at 40 and 100 degC (mm^2/s;
    ``kv100_cst`` at least 2)."""
    from chemicals.viscosity import viscosity_index
    vi = viscosity_index(kv40_cst * CST, kv100_cst * CST)
    if vi is None:
        raise ValueError(f"vi_of: {kv100_cst:g} mm^2/s at 100 degC is below ASTM D2270's "
                         f"{KV100_MIN_CST:g}")
    return float(vi)


@functools.lru_cache(maxsize=64)
def kv100_from_vi(kv40_cst: float, vi: float) -> float:
    """The viscosity at 100 degC (mm^2/s) of the oil of viscosity ``kv40_cst`` at 40 degC
    and viscosity index ``vi`` (the inverse of :func:`vi_of` in its second argument).

    The index rises with the 100 degC viscosity at a fixed 40 degC one, from its value at
    D2270's lower end (2 mm^2/s) to its value at the 40 degC viscosity itself (a flat line);
    a ``vi`` outside that range has no oil: a ConfigError naming what this grade allows."""
    key = "oil.viscosity.viscosity_index"
    if kv40_cst <= KV100_MIN_CST:
        raise ConfigError("oil.viscosity.iso_vg", f"got {kv40_cst:g}; ASTM D2270 defines a "
                          f"viscosity index only for a 100 degC viscosity of at least "
                          f"{KV100_MIN_CST:g} mm^2/s, below the 40 degC one; allowed: a grade "
                          f"above {KV100_MIN_CST:g}, or the two points nu1_m2_s, nu2_m2_s")
    lo, hi = vi_of(kv40_cst, KV100_MIN_CST), vi_of(kv40_cst, kv40_cst)
    if not lo <= vi < hi:
        raise ConfigError(key, f"got {vi:g} with iso_vg = {kv40_cst:g}, which no oil has "
                          f"(ASTM D2270, 100 degC viscosity from {KV100_MIN_CST:g} mm^2/s to "
                          f"below the grade); allowed for this grade: {lo:.4g} <= "
                          f"viscosity_index < {hi:.4g}, or the two points nu1_m2_s, nu2_m2_s")
    from scipy.optimize import brentq
    return float(brentq(lambda y: vi_of(kv40_cst, y) - vi, KV100_MIN_CST, kv40_cst,
                        xtol=1e-12, rtol=1e-12))


def viscosity_points(oil: Oil) -> tuple[float, float, float, float]:
    """The two (degC, m^2/s) points the Walther law of ``oil`` goes through: the configured
    points, or (40 degC, the grade) and (100 degC, the viscosity its index gives)."""
    v = oil.viscosity
    if v.iso_vg:
        for name, t_c, fixed in (("t1_c", v.t1_c, GRADE_T_C), ("t2_c", v.t2_c, KV100_T_C)):
            if t_c != fixed:
                raise ConfigError(f"oil.viscosity.{name}", f"got {t_c:g} degC with iso_vg; "
                                  f"allowed: {fixed:g} or left out (a grade and its index fix "
                                  f"the points at {GRADE_T_C:g} and {KV100_T_C:g} degC)")
        kv100 = kv100_from_vi(v.iso_vg, v.viscosity_index)
        return GRADE_T_C, v.iso_vg * CST, KV100_T_C, kv100 * CST
    for name in ("nu1_m2_s", "nu2_m2_s"):
        if getattr(v, name) <= WALTHER_NU_MIN_CST * CST:
            raise ConfigError(f"oil.viscosity.{name}", f"got {getattr(v, name):g} m^2/s, where "
                              f"the Walther law (ASTM D341) is undefined; allowed: above "
                              f"{WALTHER_NU_MIN_CST * CST:.4g} m^2/s")
    return v.t1_c, v.nu1_m2_s, v.t2_c, v.nu2_m2_s


def nu_at(oil: Oil, temp_c: Any) -> Any:
    """Kinematic viscosity (m^2/s) of ``oil`` at ``temp_c`` (degC; a scalar or an array)."""
    if oil.viscosity.law == "fixed":
        return oil.nu if np.ndim(temp_c) == 0 else np.full(np.shape(temp_c), oil.nu)
    a, b = walther_constants(*viscosity_points(oil))
    t = np.asarray(temp_c, dtype=np.float64) + KELVIN
    nu = _nu_from_z(10.0 ** (10.0 ** (a - b * np.log10(t)))) * CST
    return float(nu) if np.ndim(temp_c) == 0 else nu


def design_nu(oil: Oil) -> float:
    """The viscosity the fixed-temperature design is for: at ``oil.temperature_c``."""
    return float(nu_at(oil, oil.temperature_c))
