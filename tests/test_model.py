"""The double-precision model: the physics every other part relies on."""

from __future__ import annotations

import numpy as np
import pytest

from ehss import config
from ehss.codegen import model


@pytest.fixture(scope="module")
def p(bench_cfg: config.Config) -> model.CompensatorParams:
    return model.compensator_from_config(bench_cfg)


def test_flow_solves_the_quadratic(p: model.CompensatorParams) -> None:
    o = p.orifice
    x = np.linspace(0, o.L, 101)[:, None]
    dp = np.linspace(0, 5e6, 51)[None, :]
    q = model.orifice_flow(o, x, dp)
    resid = 2 * q ** 2 + o.R_c * (o.w + x) * o.nu * q - 4 * (o.C_dt * o.w * x) ** 2 * dp / o.rho
    scale = 4 * (o.C_dt * o.w * x) ** 2 * dp / o.rho + 1e-30
    assert np.max(np.abs(resid) / scale) < 1e-12


def test_flow_is_signed_and_zero_when_closed(p: model.CompensatorParams) -> None:
    o = p.orifice
    assert model.orifice_flow(o, 0.0, 3e6) == 0.0
    assert model.orifice_flow(o, 1e-4, 0.0) == 0.0
    assert model.orifice_flow(o, 1e-4, -2e6) == -model.orifice_flow(o, 1e-4, 2e6)


def test_turbulent_and_laminar_limits(p: model.CompensatorParams) -> None:
    o = p.orifice
    turb = model.Orifice(C_dt=o.C_dt, R_c=1e-6, nu=o.nu, rho=o.rho, w=o.w, L=o.L)
    x, dp = 2e-4, 3e6
    ideal = o.C_dt * o.w * x * np.sqrt(2 * dp / o.rho)
    assert model.orifice_flow(turb, x, dp) == pytest.approx(ideal, rel=1e-6)
    # laminar: at tiny drops the flow is linear in dp
    q1, q2 = model.orifice_flow(o, x, 1.0), model.orifice_flow(o, x, 2.0)
    assert q2 / q1 == pytest.approx(2.0, rel=1e-4)


def test_cd_collapses_at_small_openings(p: model.CompensatorParams) -> None:
    """docs/math.md: at 5 % opening and 2.5 MPa, C_d is about 0.13, not 0.61."""
    o = p.orifice
    cd = model.discharge_coefficient(o, 0.05 * o.L, 2.5e6)
    assert 0.12 < cd < 0.14
    assert model.discharge_coefficient(o, o.L, 5e6) > model.discharge_coefficient(o, 0.01 * o.L,
                                                                                   5e6)
    assert model.discharge_coefficient(o, 0.0, 1e6) == 0.0


def test_bench_constants(p: model.CompensatorParams) -> None:
    assert p.lam == pytest.approx(338.7, abs=0.05)
    assert p.mu == pytest.approx(18.46)


def test_compensated_flow_equals_expected_flow(p: model.CompensatorParams) -> None:
    """Q(u' L, dp) == Q_exp(u L) wherever the compensator is not saturated (rel < 1e-9)."""
    u = np.linspace(-1, 1, 401)[:, None]
    dp_mpa = np.concatenate([np.linspace(0.1, 0.5, 9), np.linspace(0.5, 5, 46)])
    dp = dp_mpa[None, :] * 1e6
    up = model.compensate(p, u, dp)
    unsat = (np.abs(up) < 1.0) & (u != 0)
    q = np.sign(up) * np.abs(model.orifice_flow(p.orifice, np.abs(up) * p.orifice.L, dp))
    qe = model.expected_flow(p, u)
    rel = np.abs(q - qe) / np.abs(np.where(qe == 0, 1, qe))
    assert unsat.sum() > 10000
    assert np.max(rel[unsat]) < 1e-9


def test_stable_form_equals_eq14(p: model.CompensatorParams) -> None:
    u = np.linspace(0.001, 1, 500)[:, None]
    delta = (np.linspace(0.05, 5, 200) * 1e6 / p.dp_nominal)[None, :]
    a = model.compensate_unsat(p, u, delta)
    b = model.compensate_eq14(p, u, delta)
    assert np.max(np.abs(a - b) / b) < 1e-12


def test_reference_values(p: model.CompensatorParams) -> None:
    got = [float(model.compensate(p, 0.05, dp)) for dp in (0.5e6, 1e6, 2.5e6, 4e6)]
    assert got == pytest.approx([0.260, 0.184, 0.116, 0.092], abs=0.0006)


def test_edges(p: model.CompensatorParams) -> None:
    assert model.compensate(p, 0.0, 2e6) == 0.0
    assert model.compensate(p, 1.0, 1e6) == 1.0          # saturates at small drops
    assert model.compensate(p, -1.0, 1e6) == -1.0
    assert model.compensate(p, 1.0, 4.5e6) < 1.0
    # the drop is clamped at delta_min: dp = 0 and dp < 0 act like dp = delta_min (P_S - P_R)
    dmin = p.delta_min * p.dp_nominal
    assert model.compensate(p, 0.001, 0.0) == model.compensate(p, 0.001, dmin)
    assert model.compensate(p, 0.001, -1e6) == model.compensate(p, 0.001, dmin)
    # tends to the turbulent-only inverse a / sqrt(2 delta) as lambda grows
    big = model.CompensatorParams(
        orifice=model.Orifice(C_dt=0.61, R_c=1e-3, nu=1e-9, rho=850, w=9.23e-3, L=5e-4),
        dp_nominal=5e6, delta_min=0.01)
    assert model.compensate(big, 0.1, 2.5e6) == pytest.approx(0.1 / np.sqrt(1.0), rel=1e-3)


def test_active_edge() -> None:
    assert model.active_drop(0.3, 2e6, 5e6, 0.0) == 3e6
    assert model.active_drop(-0.3, 2e6, 5e6, 0.1e6) == 1.9e6
