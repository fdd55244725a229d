"""Thermal field: analytic solutions, conservation, grid convergence, gradients, coupling."""

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import clutchjax as cj
from clutchjax.model import thermal as th
from clutchjax.model.thermal import thermal_plan


def _replace(obj, **kw):
    return dataclasses.replace(obj, **kw)


def _sub(params, sub, **kw):
    return dataclasses.replace(params, **{sub: dataclasses.replace(getattr(params, sub), **kw)})


def _march(grid, field, dt, n, face_heat, h_in, h_out, r1, r2, amb_in, amb_out=None):
    def body(f, _):
        f, _, _ = th.step(grid, f, dt, face_heat, h_in, h_out, r1, r2, amb_in, amb_out)
        return f, None

    return jax.lax.scan(body, field, None, length=n)[0]


def _numpy_step(grid, t, dt, face_heat, h_in, h_out, r1, r2, amb):
    """The finite-volume step written out node by node from the per-node conductances and
    capacities (the form in thermal.py's docstring), in NumPy."""
    g_r, g_z, cap = (np.asarray(x) for x in (grid.g_r, grid.g_z, grid.capacity_J_K))
    rim = np.asarray(grid.rim_area_m2)
    nr, nz = t.shape
    net = np.zeros_like(t)
    for j in range(nr):
        for k in range(nz):
            if j + 1 < nr:
                net[j, k] += g_r[j, k] * (t[j + 1, k] - t[j, k])
            if j > 0:
                net[j, k] += g_r[j - 1, k] * (t[j - 1, k] - t[j, k])
            if k + 1 < nz:
                net[j, k] += g_z[j, k] * (t[j, k + 1] - t[j, k])
            if k > 0:
                net[j, k] += g_z[j, k - 1] * (t[j, k - 1] - t[j, k])
            if k in (0, nz - 1):
                net[j, k] += face_heat[j]
            if j == 0:
                net[j, k] -= h_in * r1 * rim[k] * (t[j, k] - amb)
            if j == nr - 1:
                net[j, k] -= h_out * r2 * rim[k] * (t[j, k] - amb)
    return t + dt * net / cap


def test_step_equals_the_node_by_node_finite_volume_stencil(params):
    """thermal.step uses conductance/capacity per radial and per axial index (the grid is
    separable); the result must be the node-by-node stencil's, to round-off."""
    clutch, therm = params.clutch, params.thermal
    nr, nz = 9, 7
    grid = th.make_grid(clutch, therm, nr, nz)
    r1, r2 = float(clutch.radius_inner_m), float(clutch.radius_outer_m)
    rng = np.random.default_rng(3)
    field = 30.0 + 80.0 * rng.random((nr, nz))
    face = 1e3 * rng.random(nr)
    h_in, h_out, amb = 120.0, 300.0, 25.0
    dt = 0.5 * float(1.0 / th._max_rate(grid, h_in, h_out, r1, r2))
    ours = _march(grid, jnp.asarray(field), dt, 20, jnp.asarray(face), h_in, h_out, r1, r2, amb)
    ref = field
    for _ in range(20):
        ref = _numpy_step(grid, ref, dt, face, h_in, h_out, r1, r2, amb)
    np.testing.assert_allclose(np.asarray(ours), ref, rtol=1e-13)
    assert np.ptp(ref) > 1.0  # the field still varies: the comparison is not of a flat field


def test_slab_with_flux_on_both_faces_matches_carslaw_jaeger(params):
    """A slab heated by the same uniform flux on both faces (insulated edges) against the
    series solution (Carslaw and Jaeger §3.9). The scheme is second order in space at a
    fixed ratio α·Δt/Δz² (Δt scaled with Δz²), so halving Δz must divide the error of the
    face and of the mid-plane temperature by 4 (3.5–4.5 allows the next term); the error
    itself is then bounded by that of the coarser grid over 3.5, not by a measured number."""
    clutch, therm = params.clutch, params.thermal
    r1, r2 = float(clutch.radius_inner_m), float(clutch.radius_outer_m)
    lam = float(therm.conductivity_W_m_K)
    alpha = lam / float(therm.density_kg_m3 * therm.specific_heat_J_kg_K)
    half = float(therm.thickness_m) / 2
    q = 2.0e5  # W/m², uniform over each face (insulated edges: h = 0)
    nr = 5
    dt61 = 0.9 * th.stable_step_s(params, nr, 61, speed_rad_s=0.0)
    errors = {}
    for nz in (31, 61):
        grid = th.make_grid(clutch, therm, nr, nz)
        r, half_dr = np.asarray(grid.r_m), 0.5 * (r2 - r1) / (nr - 1)
        area = np.pi * (np.minimum(r + half_dr, r2) ** 2 - np.maximum(r - half_dr, r1) ** 2)
        dt = dt61 * (60 / (nz - 1)) ** 2
        n = int(round(0.6 / dt))
        field = _march(grid, jnp.full((nr, nz), 30.0), dt, n, jnp.asarray(q * area), 0.0, 0.0, r1, r2, 30.0)
        fo = alpha * n * dt / half**2
        series = sum(math.exp(-((k * math.pi) ** 2) * fo) / k**2 for k in range(1, 200))
        face_rise = q * half / lam * (fo + 1 / 3 - 2 / math.pi**2 * series)
        mid_rise = q * half / lam * (fo - 1 / 6 - 2 / math.pi**2 * sum((-1) ** k * math.exp(-((k * math.pi) ** 2) * fo) / k**2 for k in range(1, 200)))
        errors[nz] = ((float(field[2, 0]) - 30.0) / face_rise - 1, (float(field[2, nz // 2]) - 30.0) / mid_rise - 1)
        assert np.allclose(field[:, 0], field[:, -1], rtol=1e-12)  # symmetric faces
        assert np.ptp(np.asarray(field[:, 0])) < 1e-9 * (float(field[2, 0]) - 30.0)  # radially uniform: no spurious r-dependence
    for coarse, fine in zip(errors[31], errors[61]):
        assert 3.5 < coarse / fine < 4.5, errors  # second order
        assert abs(fine) < abs(coarse) / 3.5
    assert abs(errors[61][0]) < 1e-3 and abs(errors[61][1]) < 2e-2  # and small on the paper's 61 axial nodes


def _annulus(params, r1, r2, thickness):
    clutch = _replace(params.clutch, radius_inner_m=r1, radius_outer_m=r2)
    return clutch, _replace(params.thermal, thickness_m=thickness)


def test_steady_radial_conduction_is_logarithmic(params):
    """Insulated faces, convection to 100 °C inside and 0 °C outside: T = A + B ln r."""
    r1, r2, h = 0.01, 0.05, 400.0
    clutch, therm = _annulus(params, r1, r2, 0.01)
    nr, nz = 81, 3
    grid = th.make_grid(clutch, therm, nr, nz)
    lam = float(therm.conductivity_W_m_K)
    dt = 0.9 / float(th._max_rate(grid, h, h, r1, r2))
    field = _march(grid, jnp.full((nr, nz), 20.0), dt, int(3000.0 / dt), 0.0, h, h, r1, r2, 100.0, 0.0)
    # λB/r1 = h(A + B ln r1 − 100);  −λB/r2 = h(A + B ln r2 − 0)
    mat = np.array([[h, h * np.log(r1) - lam / r1], [h, h * np.log(r2) + lam / r2]])
    a, b = np.linalg.solve(mat, [h * 100.0, 0.0])
    r = np.asarray(grid.r_m)
    exact = a + b * np.log(r)
    ours = np.asarray(field[:, 1])
    assert np.max(np.abs(ours - exact)) < 2e-3 * np.ptp(exact)
    # without the (1/r) term the profile would be linear between the same end values
    linear = exact[0] + (exact[-1] - exact[0]) * (r - r1) / (r2 - r1)
    assert np.max(np.abs(linear - exact)) > 50 * np.max(np.abs(ours - exact))


def test_thin_ring_cools_like_the_lumped_exponential(params):
    r1, r2, h = 0.099, 0.1, 50.0
    clutch, therm = _annulus(params, r1, r2, 0.01)
    lam = float(therm.conductivity_W_m_K)
    assert h * (r2 - r1) / lam < 2e-3  # Bi ≪ 1
    nr, nz = 5, 3
    grid = th.make_grid(clutch, therm, nr, nz)
    rho_c = float(therm.density_kg_m3 * therm.specific_heat_J_kg_K)
    dt = 0.9 / float(th._max_rate(grid, h, h, r1, r2))
    n = int(30.0 / dt)
    field = _march(grid, jnp.full((nr, nz), 100.0), dt, n, 0.0, h, h, r1, r2, 30.0)
    tau = rho_c * (r2**2 - r1**2) / (2 * h * (r1 + r2))
    expected = 30.0 + 70.0 * math.exp(-n * dt / tau)
    assert float(jnp.mean(field)) == pytest.approx(expected, rel=1e-4)


def test_convection_coefficient_eq13(params):
    therm = params.thermal
    w, r = 400.0, 0.1
    re = w * r**2 / float(therm.air_viscosity_m2_s)
    assert re > 2.4e5
    assert float(th.convection_coefficient(therm, w, r)) == pytest.approx(0.35 * 0.0263 / r * re**0.55, rel=1e-12)
    w = 100.0
    re = w * 0.06**2 / float(therm.air_viscosity_m2_s)
    assert re < 2.4e5
    assert float(th.convection_coefficient(therm, w, 0.06)) == pytest.approx(0.02 * 0.0263 / 0.06 * re**0.8, rel=1e-12)
    assert float(th.convection_coefficient(therm, 0.0, 0.06)) == 0.0
    assert np.isfinite(float(jax.grad(lambda s: th.convection_coefficient(therm, s, 0.06))(0.0)))


def test_stable_step_matches_eq18(params):
    ours = th.stable_step_s(params, 401, 61, speed_rad_s=0.0)
    paper = th.paper_stable_step_s(params, 401, 61)
    assert ours == pytest.approx(paper, rel=2e-3)  # differs only by the r-variation of the cells next to r1


@pytest.fixture(scope="module")
def paper_case(params):
    return cj.simulate(params, "sigmoid", cj.SimConfig())


def test_conservation_over_the_paper_case(params, paper_case):
    m, tm = paper_case.metrics, paper_case.thermal.metrics
    # the heat entering the disc is the friction work times partition, over N/2 discs
    expected_in = float(m.friction_work_J) * 2 * float(params.thermal.heat_partition) / float(params.clutch.n_pairs)
    assert float(tm.heat_in_J) == pytest.approx(expected_in, rel=1e-12)
    # ρc∫(T − T0)dV = ∫∫q dA dt − convective loss
    assert abs(float(tm.thermal_energy_residual_J)) < 1e-10 * float(tm.heat_in_J)


def test_paper_case_field_shape(params, paper_case):
    r = paper_case.thermal
    snaps = np.asarray(r.field_C)
    assert np.allclose(np.asarray(r.snapshot_times_s), [0.1, 0.4, 0.6, 1.0, 2.0, 3.0])
    for i in (1, 2, 3):  # while slipping: hottest near r2, at the faces
        j, k = np.unravel_index(np.argmax(snaps[i]), snaps[i].shape)
        assert j > 0.9 * (snaps[i].shape[0] - 1) and k in (0, snaps[i].shape[1] - 1)
    assert np.allclose(snaps[3], snaps[3][:, ::-1], rtol=0, atol=1e-9)  # symmetric about the midplane
    tm = r.metrics
    t_lock = float(paper_case.metrics.engagement_time_s)
    assert float(tm.peak_temperature_time_s) < t_lock  # the peak comes while sliding
    assert float(tm.final_peak_temperature_C) < float(tm.peak_temperature_C)  # cooling after lock-up
    hist = r.history
    after = np.asarray(paper_case.history.time_s) > t_lock + 0.1
    assert np.all(np.diff(np.asarray(hist.peak_temperature_C)[after]) <= 1e-12)  # only cools once locked
    assert np.asarray(hist.radial_line_C).shape == (3001, 401) and np.asarray(hist.axial_line_C).shape == (3001, 61)
    # the metrics are the maxima of their own histories (saved every 1 ms, metrics every step)
    assert float(tm.max_axial_delta_C) >= np.max(np.asarray(hist.max_axial_delta_C)) - 1e-9
    assert float(tm.max_axial_delta_C) == pytest.approx(np.max(np.asarray(hist.max_axial_delta_C)), rel=1e-3)
    assert float(tm.uniformity_radial_max) == pytest.approx(np.max(np.asarray(hist.uniformity_radial)), rel=1e-3)
    lines = np.asarray(hist.radial_line_C)
    u = lines.std(axis=1, ddof=1) / lines.mean(axis=1)
    assert np.allclose(u, np.asarray(hist.uniformity_radial), rtol=1e-10)  # Eq. 19 with n − 1


@pytest.mark.slow
def test_grid_convergence_of_peak_temperature(params):
    """Peak temperature on 201×31, 401×61 (default) and 801×121 nodes, same thermal step (one
    per driveline step: the default modal solver is exact in time and stable on every grid)."""
    peaks = []
    for nr, nz in ((201, 31), (401, 61), (801, 121)):
        cfg = cj.SimConfig(t_end_s=1.0, n_radial=nr, n_axial=nz, thermal_dt_s=1e-4, save_dt_s=1e-2, snapshot_times_s=())
        peaks.append(float(cj.simulate(params, "sigmoid", cfg).thermal.metrics.peak_temperature_C))
    d1, d2 = peaks[0] - peaks[1], peaks[1] - peaks[2]
    order = math.log2(abs(d1 / d2))
    default_error = abs(d2) / (2**order - 1)  # Richardson estimate for the default grid
    assert 1.5 < order < 3.5, (peaks, order)  # second-order scheme (measured 1.8 on the default set)
    assert default_error < 0.5e-2 * peaks[1], (peaks, default_error)


def _small(t_end=1.2, **kw):
    return cj.SimConfig(t_end_s=t_end, n_radial=41, n_axial=9, save_dt_s=1e-2, snapshot_times_s=(), **kw)


@pytest.mark.slow  # 18 s: three sharpnesses, each its own compilation
def test_smooth_peak_converges_to_true_peak(params):
    gaps = []
    for beta in (1.0, 10.0, 100.0):
        tm = cj.simulate(params, "sigmoid", _small(peak_sharpness_per_K=beta)).thermal.metrics
        gap = float(tm.peak_temperature_smooth_C) - float(tm.peak_temperature_C)
        count = 2 * 41 * int(tm.thermal_steps)
        assert 0 <= gap <= math.log(count) / beta
        gaps.append(gap)
    assert gaps[0] > gaps[1] > gaps[2]


@pytest.mark.slow  # the default suite checks the thermal gradients in test_thermal_independent.py
def test_peak_temperature_gradient_matches_finite_differences(params):
    cfg = _small()
    plan = thermal_plan(params, cfg)

    def peak(rate):
        return cj.rollout(params, cj.Sigmoid(rate_per_s=rate), cfg, plan).thermal.metrics.peak_temperature_smooth_C

    g = float(jax.grad(peak)(10.0))
    h = 1e-4
    fd = float((peak(10.0 + h) - peak(10.0 - h)) / (2 * h))
    assert np.isfinite(g) and g != 0
    assert g == pytest.approx(fd, rel=1e-4)


@pytest.mark.slow  # 25 s; tests/test_batch.py checks batched = looped by default
def test_vmap_over_speeds_equals_loop_coupled(params):
    cfg = _small()
    plan = thermal_plan(params, cfg)
    speeds = jnp.array([4000.0, 6000.0])
    batched = jax.vmap(lambda s: cj.rollout(_sub(params, "engine", speed_rpm=s), cj.Sigmoid(), cfg, plan).thermal.metrics)(speeds)
    for i, s in enumerate(speeds):
        single = cj.rollout(_sub(params, "engine", speed_rpm=float(s)), cj.Sigmoid(), cfg, plan).thermal.metrics
        assert float(batched.peak_temperature_C[i]) == pytest.approx(float(single.peak_temperature_C), rel=1e-12)
    assert float(batched.peak_temperature_C[1]) > float(batched.peak_temperature_C[0])  # faster: hotter


def test_two_way_coupling(params):
    cfg = _small(t_end=1.5)
    one = cj.simulate(params, "sigmoid", cfg)
    neutral = cj.simulate(_sub(params, "thermal", coupling="two-way", fade_factors=(1.0, 1.0, 1.0, 1.0)), "sigmoid", cfg)
    # A fade of 1 everywhere is the one-way physics, run by the coupled scan (macro_step);
    # the one-way run is the two-scan form (driveline, then the field it drives). The same
    # arithmetic in another order: every metric, history and the field agree to round-off.
    for part in ("metrics", "history"):
        for key, a in one.metrics_dict().items() if part == "metrics" else vars(one.history).items():
            b = neutral.metrics_dict()[key] if part == "metrics" else getattr(neutral.history, key)
            np.testing.assert_allclose(np.asarray(b, float), np.asarray(a, float), rtol=1e-12, atol=1e-9, err_msg=key)
    for key, a in vars(one.thermal.history).items():
        np.testing.assert_allclose(np.asarray(getattr(neutral.thermal.history, key)), np.asarray(a), rtol=1e-12, atol=1e-12, err_msg=key)
    np.testing.assert_allclose(np.asarray(neutral.final_state.field_C), np.asarray(one.final_state.field_C), rtol=1e-13)
    np.testing.assert_allclose(np.asarray(neutral.thermal.field_C), np.asarray(one.thermal.field_C), rtol=1e-13)
    # strong fade from 100 °C: less friction, later lock-up, and the fade limits the peak temperature
    fade = _sub(params, "thermal", coupling="two-way", fade_temperatures_C=(0.0, 100.0, 200.0, 400.0), fade_factors=(1.0, 1.0, 0.7, 0.5))
    faded = cj.simulate(fade, "sigmoid", cfg)
    assert float(faded.metrics.engagement_time_s) > float(one.metrics.engagement_time_s) + 0.01
    assert float(faded.thermal.metrics.peak_temperature_C) < float(one.thermal.metrics.peak_temperature_C)


# slow (21 s on 2 cores): keeps the default suite under its 10 minutes
@pytest.mark.slow
def test_sub_cycling_when_the_thermal_step_is_the_smaller(params):
    # 1001 radial nodes make the radial spacing, not the axial one, set the stable step
    # (6.5e-5 s < dt = 1e-4 s); 5 axial nodes keep the run cheap
    cfg = cj.SimConfig(t_end_s=0.3, n_radial=1001, n_axial=5, save_dt_s=1e-2, snapshot_times_s=(), thermal_solver="explicit")
    plan = thermal_plan(params, cfg)
    assert plan.every == 1 and plan.substeps == 2 and plan.dt_s == pytest.approx(5e-5)
    tm = cj.simulate(params, "sigmoid", cfg).thermal.metrics
    assert abs(float(tm.thermal_energy_residual_J)) < 1e-10 * float(tm.heat_in_J)
    assert int(tm.thermal_steps) == 6000 and float(tm.thermal_node_updates) == 6000 * 1001 * 5


def test_unstable_or_misaligned_thermal_step_is_an_error(params):
    stable = th.stable_step_s(params, 401, 61)
    with pytest.raises(cj.ParameterError, match="exceeds the stable explicit step"):
        cj.simulate(params, "sigmoid", cj.SimConfig(thermal_dt_s=4e-4, thermal_solver="explicit"))
    assert stable < 4e-4
    with pytest.raises(cj.ParameterError, match="whole multiple or a whole fraction"):
        cj.simulate(params, "sigmoid", cj.SimConfig(thermal_dt_s=1.5e-4))
    with pytest.raises(cj.ParameterError, match="must divide the save interval"):
        cj.simulate(params, "sigmoid", cj.SimConfig(t_end_s=0.1, n_radial=41, n_axial=9, thermal_dt_s=3e-4))


@pytest.mark.slow  # 40 s: four compilations of the long run; a memory property, kept out of the default suite
def test_forward_memory_does_not_grow_with_steps(params):
    """The field is carried, never stacked, in the single coupled scan (two-way coupling) and
    in the one-way run's two scans. Between 0.5 s and 2 s the temporary memory may grow by
    what is saved per saved point (the history rows and the two lines, every 0.1 s here) and,
    one-way, by the field's two inputs per macro step (mean friction power, disc speed) that
    the first scan saves for the second; by far less than a field per step. The bound, 1/100
    of a field per extra macro step, fails if anything of the field's size, or even one face
    row (1/61 of it), were kept per step."""
    field_bytes = 401 * 61 * 8
    for coupling in ("two-way", "one-way"):
        p = _sub(params, "thermal", coupling=coupling)
        sizes, macro = [], []
        for t_end in (0.5, 2.0):
            cfg = cj.SimConfig(t_end_s=t_end, save_dt_s=0.1, snapshot_times_s=())
            sim = cj.Simulation(p, cfg)
            analysis = sim.lower(cj.Sigmoid()).compile().memory_analysis()
            if analysis is None:
                pytest.skip("memory analysis not available on this backend")
            sizes.append(analysis.temp_size_in_bytes)
            macro.append(cfg.n_steps // sim.plan.every)
        assert sizes[1] - sizes[0] <= (macro[1] - macro[0]) * field_bytes / 100, (coupling, sizes, macro)
        assert sizes[0] < 50 * field_bytes  # a few copies of the field, not one per step


def test_snapshot_requests_share_slots_and_start_from_the_initial_field(params):
    cfg = cj.SimConfig(t_end_s=0.3, n_radial=41, n_axial=9, snapshot_times_s=(0.0, 0.1, 0.1, 0.1001, 5.0))
    r = cj.simulate(params, "exponential", cfg).thermal
    assert np.allclose(np.asarray(r.snapshot_times_s), [0.0, 0.1, 0.101])  # 5 s is past the end: not saved
    fields = np.asarray(r.field_C)
    assert np.all(fields[0] == 30.0)  # the initial field
    assert np.all(fields[1:] > 30.0) and fields[2].max() > fields[1].max()  # heated, never an empty slot


def test_thermal_step_covers_the_tail(params):
    """1.5 ms = 15 driveline steps; the thermal step must divide them, so that the coupled
    run advances the driveline exactly as the driveline-only run does (one-way coupling)."""
    cfg = dict(t_end_s=0.0015, save_dt_s=1e-3, snapshot_times_s=(), n_radial=41, n_axial=9)
    coupled = cj.simulate(params, "sigmoid", cj.SimConfig(**cfg))
    alone = cj.simulate(params, "sigmoid", cj.SimConfig(thermal=False, **cfg))
    assert float(coupled.metrics.friction_work_J) == pytest.approx(float(alone.metrics.friction_work_J), rel=1e-12)
    share = float(params.thermal.heat_partition) * 2 / float(params.clutch.n_pairs)
    assert float(coupled.thermal.metrics.heat_in_J) == pytest.approx(float(alone.metrics.friction_work_J) * share, rel=1e-12)


def test_friction_discs_need_an_even_number_of_pairs(params):
    odd = _sub(params, "clutch", n_pairs=3.0)
    with pytest.raises(cj.ParameterError, match="clutch.n_pairs = 3 must be an even whole number"):
        cj.simulate(odd, "sigmoid", _small())
    cj.simulate(odd, "sigmoid", cj.SimConfig(thermal=False, t_end_s=0.01))  # the driveline alone is fine


@pytest.mark.parametrize("n_radial,t_end_s,every", [(41, 3.0, 10), (401, 3.0, 2), (41, 3.0002, 2)])
def test_the_plan_takes_the_longest_stable_step_that_divides_the_saves(params, n_radial, t_end_s, every):
    """Without a thermal_dt_s the plan takes k driveline steps per thermal step, k the largest
    whole number with k·dt ≤ the stable step (Eq. 18) that divides both the save interval
    (10 steps) and the tail after the last saved point: all of it on 41 radial nodes
    (stable 2.6e-3 s), 2 on the paper's 401 (3.5e-4 s), and 2 on 41 nodes when the run ends
    2 steps after a save. Written out here from the rule, not read from the plan."""
    cfg = cj.SimConfig(n_radial=n_radial, n_axial=61, t_end_s=t_end_s)
    stable = th.stable_step_s(params, n_radial, 61)
    tail = cfg.n_steps % cfg.save_every
    want = max(k for k in range(1, cfg.save_every + 1) if cfg.save_every % k == 0 and tail % k == 0 and k * cfg.dt_s <= stable)
    assert want == every
    plan = thermal_plan(params, cfg)
    assert (plan.every, plan.substeps) == (every, 1) and plan.dt_s == pytest.approx(every * cfg.dt_s, rel=1e-15)
