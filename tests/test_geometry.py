"""What the disc pack's geometry implies (clutchjax/model/geometry.py): masses and inertias
against integrals over the ring done here by quadrature, the capacity against Eq. 3 integrated
over the annulus, gradients against central differences, and a design at the start's own
geometry returning the start unchanged."""

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import clutchjax as cj
from clutchjax.model import geometry as g

P = cj.default_params()


def _quad(f, a, b, n=20001):
    """Trapezoid rule on n points (independent of the closed forms under test)."""
    x = np.linspace(a, b, n)
    y = f(x)
    return float(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(x)))


def test_masses_and_inertias_of_the_default_pack_by_quadrature():
    r1, r2 = P.clutch.radius_inner_m, P.clutch.radius_outer_m
    h, rho = P.thermal.thickness_m, P.thermal.density_kg_m3
    # one friction disc (two pairs): dm = ρ·h·2πr dr, dI = r²·dm
    m_disc = _quad(lambda r: rho * h * 2 * math.pi * r, r1, r2)
    i_disc = _quad(lambda r: rho * h * 2 * math.pi * r**3, r1, r2)
    assert float(g.friction_discs_mass_kg(P)) == pytest.approx(m_disc, rel=1e-8)
    assert float(g.friction_discs_inertia_kg_m2(P)) == pytest.approx(i_disc, rel=1e-8)
    assert float(g.friction_discs_mass_kg(P)) == pytest.approx(2.7046, abs=1e-4)  # the docstring's numbers
    assert float(P.clutch.inertia_driven_kg_m2 - g.friction_discs_inertia_kg_m2(P)) == pytest.approx(0.00375, abs=1e-5)
    # two 4 mm steel plates of 7850 kg/m³
    m_plate = _quad(lambda r: 7850.0 * 0.004 * 2 * math.pi * r, r1, r2)
    i_plate = _quad(lambda r: 7850.0 * 0.004 * 2 * math.pi * r**3, r1, r2)
    assert float(g.steel_plates_mass_kg(P)) == pytest.approx(2 * m_plate, rel=1e-8)
    assert float(g.steel_plates_inertia_kg_m2(P)) == pytest.approx(2 * i_plate, rel=1e-8)
    assert float(g.pack_mass_kg(P)) == pytest.approx(m_disc + 2 * m_plate, rel=1e-8)
    assert float(g.pack_inertia_kg_m2(P)) == pytest.approx(i_disc + 2 * i_plate, rel=1e-8)
    assert float(g.pack_heat_capacity_J_K(P)) == pytest.approx(m_disc * P.thermal.specific_heat_J_kg_K, rel=1e-8)


@pytest.mark.parametrize("n_pairs,discs,plates", [(2.0, 1, 2), (4.0, 2, 3), (8.0, 4, 5)])
def test_counts_follow_the_number_of_pairs(n_pairs, discs, plates):
    p = cj.set_param(P, "clutch.n_pairs", n_pairs)
    assert float(g.friction_discs_mass_kg(p)) == pytest.approx(discs * float(g.friction_discs_mass_kg(P)), rel=1e-14)
    assert float(g.steel_plates_mass_kg(p)) == pytest.approx(plates / 2 * float(g.steel_plates_mass_kg(P)), rel=1e-14)


def test_capacity_and_axial_force_by_integration_over_the_annulus():
    """T = N·∫ u_s·P·r·dA and F = ∫ P·dA over r1..r2 (uniform pressure), at P_max and at a given pressure."""
    c = P.clutch
    for pressure in (c.pressure_max_Pa, 0.37e6):
        torque = c.n_pairs * _quad(lambda r: c.mu_static * pressure * r * 2 * math.pi * r, c.radius_inner_m, c.radius_outer_m)
        force = _quad(lambda r: pressure * 2 * math.pi * r + 0 * r, c.radius_inner_m, c.radius_outer_m)
        given = None if pressure == c.pressure_max_Pa else pressure
        assert float(g.torque_capacity_Nm(P, given)) == pytest.approx(torque, rel=1e-8)
        assert float(g.axial_force_N(P, given)) == pytest.approx(force, rel=1e-8)
    # the capacity is the sliding torque at zero slip (Eq. 3 with f_c = u_s)
    assert float(g.torque_capacity_Nm(P)) == pytest.approx(float(cj.model.friction.sliding_torque_Nm(c, c.pressure_max_Pa, 0.0)), rel=1e-14)


def test_a_design_at_the_starts_own_geometry_is_the_start_bit_for_bit():
    c = P.clutch
    same = g.with_geometry(P, radius_inner_m=c.radius_inner_m, radius_outer_m=c.radius_outer_m, thickness_m=P.thermal.thickness_m, n_pairs=c.n_pairs)
    assert jax.tree.leaves(same) == jax.tree.leaves(P)
    assert g.with_geometry(P) == P


def test_a_design_moves_each_sides_inertia_by_its_rings_and_keeps_the_hub_allowance():
    q = g.with_geometry(P, radius_inner_m=0.05, radius_outer_m=0.09, thickness_m=0.012, n_pairs=4.0, pressure_max_Pa=1.5e6)
    assert (q.clutch.radius_inner_m, q.clutch.radius_outer_m, q.thermal.thickness_m, q.clutch.n_pairs, q.clutch.pressure_max_Pa) == (0.05, 0.09, 0.012, 4.0, 1.5e6)
    hub_driven = P.clutch.inertia_driven_kg_m2 - float(g.friction_discs_inertia_kg_m2(P))
    hub_driving = P.clutch.inertia_driving_kg_m2 - float(g.steel_plates_inertia_kg_m2(P))
    # two discs of 12 mm, three plates of 4 mm, on 50-90 mm
    i_disc = 2 * 0.5 * P.thermal.density_kg_m3 * math.pi * (0.09**2 - 0.05**2) * 0.012 * (0.09**2 + 0.05**2)
    i_plates = 3 * 0.5 * 7850.0 * math.pi * (0.09**2 - 0.05**2) * 0.004 * (0.09**2 + 0.05**2)
    assert float(q.clutch.inertia_driven_kg_m2) == pytest.approx(hub_driven + i_disc, rel=1e-12)
    assert float(q.clutch.inertia_driving_kg_m2) == pytest.approx(hub_driving + i_plates, rel=1e-12)
    # the pressure alone moves no inertia
    only_p = g.with_geometry(P, pressure_max_Pa=2e6)
    assert only_p.clutch.inertia_driven_kg_m2 == P.clutch.inertia_driven_kg_m2 and only_p.clutch.pressure_max_Pa == 2e6
    assert cj.validate(q) is not None


def _design_metrics(x):
    r1, r2, h, pmax = x[0], x[1], x[2], x[3]
    q = g.with_geometry(P, radius_inner_m=r1, radius_outer_m=r2, thickness_m=h, pressure_max_Pa=pmax)
    return jnp.stack([g.pack_mass_kg(q), g.pack_inertia_kg_m2(q), g.torque_capacity_Nm(q), g.axial_force_N(q), g.pack_heat_capacity_J_K(q), q.clutch.inertia_driven_kg_m2, q.clutch.inertia_driving_kg_m2])


def test_gradients_with_respect_to_r1_r2_thickness_and_pressure_match_central_differences():
    x0 = jnp.array([P.clutch.radius_inner_m, P.clutch.radius_outer_m, P.thermal.thickness_m, P.clutch.pressure_max_Pa])
    jac = np.asarray(jax.jacfwd(_design_metrics)(x0))
    np.testing.assert_allclose(jac, np.asarray(jax.jacrev(_design_metrics)(x0)), rtol=1e-12, atol=0)
    for j in range(4):
        step = 1e-6 * float(x0[j])
        e = jnp.zeros(4).at[j].set(step)
        fd = (np.asarray(_design_metrics(x0 + e)) - np.asarray(_design_metrics(x0 - e))) / (2 * step)
        np.testing.assert_allclose(jac[:, j], fd, rtol=1e-7, atol=1e-12 * np.abs(fd).max())
    # the signs a designer expects: a wider ring is heavier and holds more; the pressure moves no mass
    assert jac[0, 0] < 0 < jac[0, 1] and jac[0, 2] > 0 and jac[0, 3] == 0
    assert jac[2, 0] < 0 < jac[2, 1] and jac[2, 3] > 0


def test_the_steel_plates_are_a_pytree_with_traceable_values():
    grads = jax.grad(lambda pl: g.steel_plates_mass_kg(P, pl))(g.Plates())
    assert float(grads.thickness_m) == pytest.approx(float(g.steel_plates_mass_kg(P)) / 0.004, rel=1e-12)
    assert dataclasses.is_dataclass(grads)


@pytest.mark.slow  # two compilations of a small thermal run and its reverse pass (about 40 s)
def test_a_runs_gradients_follow_the_geometry_through_the_grid():
    """The thermal grid follows r1, r2 and H_f as traced values: the gradients of the friction
    work and of the smooth peak temperature of one engagement (small grid) with respect to the
    geometry, through with_geometry (so through the inertias too), match central differences."""
    config = cj.SimConfig(t_end_s=1.5, save_dt_s=1e-2, n_radial=11, n_axial=7, snapshot_times_s=())
    sim = cj.Simulation(P, config)

    def metrics(x):
        q = g.with_geometry(P, radius_inner_m=x[0], radius_outer_m=x[1], thickness_m=x[2], pressure_max_Pa=x[3])
        r = sim("sigmoid", q)
        return jnp.stack([r.metrics.friction_work_J, r.thermal.metrics.peak_temperature_smooth_C])

    x0 = np.array([P.clutch.radius_inner_m, P.clutch.radius_outer_m, P.thermal.thickness_m, P.clutch.pressure_max_Pa])
    jac = np.asarray(jax.jit(jax.jacrev(metrics))(jnp.asarray(x0)))
    f = jax.jit(metrics)
    for j in range(4):
        step = 1e-4 * x0[j]
        e = np.zeros(4)
        e[j] = step
        fd = (np.asarray(f(jnp.asarray(x0 + e))) - np.asarray(f(jnp.asarray(x0 - e)))) / (2 * step)
        np.testing.assert_allclose(jac[:, j], fd, rtol=2e-3, err_msg=f"d/d{['r1', 'r2', 'H_f', 'P_max'][j]}")
    assert np.all(np.isfinite(jac)) and jac[1, 2] < 0  # a thicker disc runs cooler
