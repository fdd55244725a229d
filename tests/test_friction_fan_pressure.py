"""Friction law (Eq. 3-5), fan load (Eq. 6) and the pressure strategies (Eq. 20)."""

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import clutchjax as cj
from clutchjax.model.friction import effective_radius_m, smooth_clip


def test_uniform_pressure_torque_matches_quadrature_of_eq3(params):
    c = params.clutch
    r = np.linspace(float(c.radius_inner_m), float(c.radius_outer_m), 20001)
    pressure, slip = 4.0e5, 50.0
    mu = float(cj.stribeck_mu(c, slip))
    integrand = 2 * math.pi * r**2  # ∫0^2π dθ ∫ P r² dr, per unit P
    quad = float(c.n_pairs) * mu * pressure * np.trapezoid(integrand, r)
    assert float(cj.sliding_torque_Nm(c, pressure, slip)) == pytest.approx(quad, rel=1e-8)


def test_capacity_is_n_us_force_times_effective_radius(params):
    c = params.clutch
    pressure = 7.5e5
    force = pressure * math.pi * (float(c.radius_outer_m) ** 2 - float(c.radius_inner_m) ** 2)
    expected = float(c.n_pairs) * float(c.mu_static) * force * float(effective_radius_m(c))
    assert float(cj.capacity_Nm(c, pressure)) == pytest.approx(expected, rel=1e-12)
    assert float(cj.sliding_torque_Nm(c, pressure, 0.0)) == pytest.approx(expected, rel=1e-12)


def test_stribeck_limits_and_gradient_at_zero_slip(params):
    c = params.clutch
    assert float(cj.stribeck_mu(c, 0.0)) == pytest.approx(float(c.mu_static))
    assert float(cj.stribeck_mu(c, 1e4)) == pytest.approx(float(c.mu_coulomb), abs=1e-12)
    g = jax.grad(lambda s: cj.stribeck_mu(c, s))(0.0)
    assert np.isfinite(g)
    # Eq. 4 at one slip, by hand, with γ2 = 1.5
    c2 = type(c)(**{**c.__dict__, "stribeck_exponent": 1.5})
    s = 20.0
    hand = float(c.mu_coulomb) + (float(c.mu_static) - float(c.mu_coulomb)) * math.exp(-((s / float(c.stribeck_speed_rad_s)) ** 1.5))
    assert float(cj.stribeck_mu(c2, -s)) == pytest.approx(hand, rel=1e-12)


def test_smooth_clip():
    x = jnp.linspace(-5.0, 5.0, 101)
    y = smooth_clip(x, 2.0, 1e-3)
    assert np.allclose(y, np.clip(x, -2, 2), atol=1e-3)
    assert float(smooth_clip(1.0, 2.0, 1e-3)) == pytest.approx(1.0, rel=1e-6)  # identity inside the band
    assert float(smooth_clip(3.0, 0.0, 1e-6)) == 0.0  # zero capacity: no torque
    assert np.all(np.isfinite(jax.vmap(jax.grad(lambda v: smooth_clip(v, 2.0, 1e-3)))(x)))
    # the deviation inside the band is the stated w²x/(2(L²−x²))
    x0, L, w = 0.5, 1.0, 1e-2
    dev = x0 - float(smooth_clip(x0, L, w))
    assert dev == pytest.approx(w**2 * x0 / (2 * (L**2 - x0**2)), rel=1e-3)


def test_fan_load_eq6(params):
    f = params.fan
    w0 = cj.rpm_to_rad_s(8500.0)
    # docs/MODEL.md §9: ω_0 = 8500 r/min gives the paper's 526.45 N·m at 6000 r/min
    assert float(cj.fan_load_Nm(f, cj.rpm_to_rad_s(6000.0))) == pytest.approx(526.45, abs=0.1)
    assert float(cj.fan_load_Nm(f, 0.1 * w0)) == 0.0
    at = 92.14025 * math.exp(0.5 / 0.36064) - 125.92074
    assert float(cj.fan_load_Nm(f, 0.5 * w0)) == pytest.approx(at, rel=1e-12)
    # continuous at the cut-in (the printed branches meet within 0.02 N·m)
    below, above = (float(cj.fan_load_Nm(f, r * w0)) for r in (0.1126 - 1e-9, 0.1126 + 1e-6))
    assert abs(above - below) < 0.02
    assert float(cj.fan_load_Nm(f, -0.5 * w0)) == pytest.approx(-at)


def _eq6_closed_form(fan, speed_rad_s):
    """a·exp(ω/(b·ω_0)) − c of Eq. 6 in plain math, the constants from the parameter set."""
    a, b, c = float(fan.load_scale_Nm), float(fan.load_rate), float(fan.load_offset_Nm)
    omega0 = float(fan.reference_speed_rpm) * 2.0 * math.pi / 60.0
    return a * math.exp(speed_rad_s / (b * omega0)) - c


def _fan_speeds(fan):
    """ω_0, the cut-in speed, ω* = b·ω_0·ln(c/a) (where the printed curve crosses zero) and a
    dense grid from 0 to 2·ω_0 that also resolves the narrow band [cut-in, ω*] (0.04 rad/s
    wide in the default set, below the spacing of the main grid)."""
    omega0 = float(fan.reference_speed_rpm) * 2.0 * math.pi / 60.0
    cut = float(fan.cut_in_ratio) * omega0
    star = float(fan.load_rate) * omega0 * math.log(float(fan.load_offset_Nm) / float(fan.load_scale_Nm))
    grid = np.unique(np.concatenate([np.linspace(0.0, 2.0 * omega0, 20001), np.linspace(cut * (1 - 1e-6), star * (1 + 1e-6), 2001), [cut, star]]))
    return omega0, cut, star, grid


def test_fan_load_is_non_negative_and_odd(params):
    f = params.fan
    _, _, _, grid = _fan_speeds(f)
    load = np.asarray(cj.fan_load_Nm(f, jnp.asarray(grid)))
    assert np.all(load >= 0.0), f"negative fan load {load.min()} N·m at {grid[np.argmin(load)]} rad/s"
    np.testing.assert_array_equal(np.asarray(cj.fan_load_Nm(f, -jnp.asarray(grid))), -load)  # odd: T(−ω) = −T(ω)
    assert float(cj.fan_load_Nm(f, 0.0)) == 0.0


def test_fan_load_is_zero_below_and_at_the_cut_in(params):
    f = params.fan
    _, cut, star, _ = _fan_speeds(f)
    below = np.linspace(0.0, cut * (1 - 1e-9), 5001)
    assert np.all(np.asarray(cj.fan_load_Nm(f, jnp.asarray(below))) == 0.0)
    # at the cut-in the printed exponential is negative (−0.015 N·m): the floor makes it exactly 0
    assert -0.02 < _eq6_closed_form(f, cut) < -0.01
    for w in (cut, cut * (1 + 1e-9)):
        assert _eq6_closed_form(f, w) < 0.0
        assert float(cj.fan_load_Nm(f, w)) == 0.0 and float(cj.fan_load_Nm(f, -w)) == 0.0
    # the cut-in on its own: without the offset c the curve is positive everywhere, and the
    # load is still 0 just below the cut-in and the curve just above it
    g = dataclasses.replace(f, load_offset_Nm=0.0)
    assert float(cj.fan_load_Nm(g, cut * (1 - 1e-9))) == 0.0 and _eq6_closed_form(g, cut * (1 - 1e-9)) > 90.0
    assert float(cj.fan_load_Nm(g, cut * (1 + 1e-9))) == pytest.approx(_eq6_closed_form(g, cut * (1 + 1e-9)), rel=1e-12)


def test_fan_load_is_the_closed_form_where_it_is_positive(params):
    f = params.fan
    _, cut, _, grid = _fan_speeds(f)
    load = np.asarray(cj.fan_load_Nm(f, jnp.asarray(grid)))
    closed = np.array([_eq6_closed_form(f, w) for w in grid])
    exp_term = closed + float(f.load_offset_Nm)  # a·exp(...): the scale of the round-off of the difference
    on = (grid >= cut) & (closed > 0.0)
    assert on.sum() > 15000
    np.testing.assert_array_less(np.abs(load[on] - closed[on]), 1e-13 * exp_term[on])
    assert np.all(load[~on] == 0.0)


def test_the_fan_floor_stops_biting_at_the_closed_form_speed(params):
    """ω* = b·ω_0·ln(c/a), where a·exp(ω/(b·ω_0)) = c: the load is 0 just below, positive just above."""
    f = params.fan
    omega0, cut, star, _ = _fan_speeds(f)
    assert cut < star < omega0  # the floor acts on [cut-in, ω*]: a band 0.04 rad/s wide here
    assert _eq6_closed_form(f, star) == pytest.approx(0.0, abs=1e-12)
    assert float(cj.fan_load_Nm(f, star * (1 - 1e-9))) == 0.0
    above = float(cj.fan_load_Nm(f, star * (1 + 1e-9)))
    assert above > 0.0
    # the slope there is c/(b·ω_0), so 1e-9·ω* above ω* the load is c·1e-9·ln(c/a), 3.9e-8 N·m
    assert above == pytest.approx(_eq6_closed_form(f, star * (1 + 1e-9)), rel=1e-5)
    assert above == pytest.approx(float(f.load_offset_Nm) * 1e-9 * math.log(float(f.load_offset_Nm) / float(f.load_scale_Nm)), rel=1e-5)


def test_paper_strategies():
    p_max = 1e6
    P = lambda prof, t: float(cj.pressure_Pa(prof, t, p_max))  # noqa: E731
    lin, sig, exp, qua = (cj.strategy(n) for n in ("linear", "sigmoid", "exponential", "quartic"))
    assert P(lin, 1.26) == pytest.approx(p_max, rel=1e-3) and P(lin, 2.0) == p_max and P(lin, 0.5) == pytest.approx(396812.7, rel=1e-6)
    assert P(qua, 1.26) == pytest.approx(p_max, rel=2e-3) and P(qua, 3.0) == p_max
    assert P(sig, 0.5) == pytest.approx(p_max / 2) and P(sig, 0.0) == pytest.approx(p_max / (1 + math.exp(5)))
    assert P(exp, 0.0) == 0.0 and P(exp, 1.0) == pytest.approx(p_max * (1 - math.exp(-6.0323)))
    assert P(lin, -1.0) == 0.0  # clipped to [0, P_max]
    with pytest.raises(cj.ParameterError, match="unknown strategy 'cubic'"):
        cj.strategy("cubic")


def test_user_profiles():
    tab = cj.Tabulated(jnp.array([0.0, 1.0, 2.0]), jnp.array([0.0, 5e5, 2e6]))
    assert float(cj.pressure_Pa(tab, 0.5, 1e6)) == pytest.approx(2.5e5)
    assert float(cj.pressure_Pa(tab, 1.8, 1e6)) == 1e6  # clipped to P_max
    g = jax.grad(lambda v: cj.pressure_Pa(cj.Tabulated(jnp.array([0.0, 1.0, 2.0]), v), 0.5, 1e6))(jnp.array([0.0, 5e5, 2e6]))
    assert np.allclose(g, [0.5, 0.5, 0.0])
    fn = cj.FunctionProfile(lambda t: 3e5 * t)
    assert float(cj.pressure_Pa(fn, 1.0, 1e6)) == pytest.approx(3e5)
    with pytest.raises(cj.ParameterError, match="strictly increasing"):
        cj.Tabulated(np.array([0.0, 0.0, 1.0]), np.array([0.0, 1.0, 2.0]))
    with pytest.raises(cj.ParameterError, match="shape"):
        cj.Tabulated(np.array([0.0, 1.0]), np.array([0.0, 1.0, 2.0]))
    with pytest.raises(cj.ParameterError, match="finite"):
        cj.Tabulated(np.array([0.0, 1.0]), np.array([0.0, np.nan]))
