"""The modal thermal solver: exact in time against the matrix exponential of the explicit
stencil's own operator, convergent to the explicit solver as its step shrinks, the heat
balance closed, the truncation rule within its tolerance, gradients through the
eigen-decomposition against finite differences, and jit/vmap agreement."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import clutchjax as cj
from clutchjax.model import modal
from clutchjax.model import thermal as th
from clutchjax.model.metrics import line_indices


def _sub(params, sub, **kw):
    return dataclasses.replace(params, **{sub: dataclasses.replace(getattr(params, sub), **kw)})


SMALL = dict(n_radial=21, n_axial=11, t_end_s=1.5, save_dt_s=1e-2, snapshot_times_s=(0.5, 1.5))


def _run(params, solver, profile="sigmoid", **kw):
    config = cj.SimConfig(**{**SMALL, **kw}, thermal_solver=solver)
    return jax.block_until_ready(cj.simulate(params, profile, config))


def _stencil_operator(grid, r1, r2, h_in, h_out, ambient):
    """The explicit step as an affine map T → T + dt·(A·T + b), read off thermal.step by
    applying it to unit fields (a different code path from the modal eigen-decomposition)."""
    nr, nz = grid.capacity_J_K.shape
    n = nr * nz
    zero = jnp.zeros((nr, nz))

    def rate(field, face_heat, h1, h2):
        return th.step(grid, field, 1.0, face_heat, h1, h2, r1, r2, ambient)[0] - field

    base = rate(zero, 0.0, h_in, h_out)
    a = jax.vmap(lambda e: (rate(e.reshape(nr, nz), 0.0, h_in, h_out) - base).ravel(), out_axes=1)(jnp.eye(n))
    face = rate(zero, 1.0, 0.0, 0.0).ravel()
    return a, base.ravel(), face  # per unit dt: A, the rim term at T = 0, the face heat per watt


def test_modal_step_is_the_exact_solution_of_the_stencil_operator(params):
    """Without convection and with every radial mode kept, modal steps of any length reproduce
    T(t) = e^{At}·T0 + A⁺-part for constant face heat, to round-off: exact in time."""
    p = _sub(params, "thermal", air_conductivity_W_m_K=0.0)
    nr, nz = 9, 7
    grid = th.make_grid(p.clutch, p.thermal, nr, nz)
    a, _, face = _stencil_operator(grid, p.clutch.radius_inner_m, p.clutch.radius_outer_m, 0.0, 0.0, 30.0)
    op = modal.modal_operator(p, nr, nz, nr, (nr - 1, nz - 1))
    q, dt, steps = 2.0e3, 0.05, 8
    state = modal.initial_modes(op, jnp.full((nr, nz), 30.0), 30.0)
    factors = modal.modal_factors(op, dt)
    for _ in range(steps):
        state, _, _ = modal.modal_step(op, state, factors, dt, q, 0.0, 0.0)
    field = np.asarray(modal.full_field(op, state, 30.0)).ravel()
    # the exact solution of dT/dt = A·T + q·f from T = 30 °C (A·const = 0), by the matrix
    # exponential of the augmented system
    n = nr * nz
    aug = jnp.zeros((n + 1, n + 1)).at[:n, :n].set(a).at[:n, n].set(q * face)
    x = jax.scipy.linalg.expm(aug * dt * steps) @ jnp.concatenate([jnp.zeros(n), jnp.ones(1)])
    np.testing.assert_allclose(field, 30.0 + np.asarray(x[:n]), rtol=0, atol=1e-9 * float(np.max(np.abs(x[:n]))))


@pytest.mark.parametrize("nr,nz", [(7, 6), (5, 9)])
def test_the_cooling_modes_diagonalise_the_stencil_operator(params, nr, nz):
    """Every product of a radial mode and an axial mode of ``cooling_operator`` (the axial
    ones in closed form, the discrete cosine transform) is an eigenvector of the explicit
    stencil's own operator (read off ``thermal.step``) at the rate λ_i + μ_m, and to_modes
    inverts from_modes; on an even and an odd number of axial nodes."""
    p = _sub(params, "thermal", air_conductivity_W_m_K=0.0)
    grid = th.make_grid(p.clutch, p.thermal, nr, nz)
    a, _, _ = _stencil_operator(grid, p.clutch.radius_inner_m, p.clutch.radius_outer_m, 0.0, 0.0, 0.0)
    a = np.asarray(a)
    cool = th.cooling_operator(p, nr, nz)
    vectors = np.kron(np.asarray(cool.from_modes_r), np.asarray(cool.from_modes_z))  # column i·nz + m
    rates = (np.asarray(cool.rate_r_per_s)[:, None] + np.asarray(cool.rate_z_per_s)[None, :]).ravel()
    scale = np.max(np.abs(a))
    np.testing.assert_allclose(a @ vectors, -vectors * rates[None, :], rtol=0, atol=1e-11 * scale * np.max(np.abs(vectors)))
    np.testing.assert_allclose(np.kron(np.asarray(cool.to_modes_r), np.asarray(cool.to_modes_z)) @ vectors, np.eye(nr * nz), rtol=0, atol=1e-12)
    assert np.all(np.diff(np.asarray(cool.rate_z_per_s)) > 0) and float(cool.rate_z_per_s[0]) == 0.0
    # the even modes (those th.even_axial_modes keeps) are symmetric about the mid-plane
    z = np.asarray(cool.from_modes_z)
    for m in range(nz):
        np.testing.assert_allclose(z[::-1, m], z[:, m] * (-1) ** m, rtol=0, atol=1e-12 * np.max(np.abs(z)))


def test_modal_with_convection_converges_at_first_order_in_the_step(params):
    """The rim sink is held over a step (exponential Euler): with convection the modal step's
    error against the exact solution falls by about 2 when the step halves."""
    p = _sub(params, "thermal", air_conductivity_W_m_K=2.0)  # a strong sink, so its error shows
    nr, nz = 9, 7
    r1, r2 = p.clutch.radius_inner_m, p.clutch.radius_outer_m
    grid = th.make_grid(p.clutch, p.thermal, nr, nz)
    h = 500.0
    a, rim, face = _stencil_operator(grid, r1, r2, h, h, 0.0)
    op = modal.modal_operator(p, nr, nz, nr, (nr - 1, nz - 1))
    q, total = 2.0e3, 0.4
    n = nr * nz
    aug = jnp.zeros((n + 1, n + 1)).at[:n, :n].set(a).at[:n, n].set(q * face + rim)
    exact = np.asarray((jax.scipy.linalg.expm(aug * total) @ jnp.concatenate([jnp.zeros(n), jnp.ones(1)]))[:n])
    errors = []
    for steps in (8, 16, 32):
        dt = total / steps
        state = modal.initial_modes(op, jnp.zeros((nr, nz)), 0.0)
        factors = modal.modal_factors(op, dt)
        for _ in range(steps):
            state, _, _ = modal.modal_step(op, state, factors, dt, q, h, h)
        errors.append(float(np.max(np.abs(np.asarray(modal.full_field(op, state, 0.0)).ravel() - exact))))
    assert errors[0] > 0
    ratios = [errors[i] / errors[i + 1] for i in range(2)]
    assert all(1.7 < r < 2.3 for r in ratios), (errors, ratios)


FADE = dict(fade_temperatures_C=(0.0, 50.0, 80.0, 200.0), fade_factors=(1.0, 1.0, 0.9, 0.7))
CASE = dict(SMALL, thermal_dt_s=2e-3)


def _explicit_pair(params, start):
    """The explicit solver on CASE's macro steps with 1 and 2 thermal sub-steps (the same
    forcing and sampling), and their Richardson extrapolation for its first order in time."""
    config = cj.SimConfig(**CASE, thermal_solver="explicit")
    plan = cj.thermal_plan(params, config)
    runs = [jax.block_until_ready(cj.rollout(params, cj.strategy("sigmoid"), config, dataclasses.replace(plan, substeps=s, dt_s=plan.dt_s / s), initial_state=start)) for s in (1, 2)]
    return runs, (lambda get: 2 * np.asarray(get(runs[1])) - np.asarray(get(runs[0])))


def _check_against_reference(params, start):
    """Modal against the extrapolated explicit solver: within 1e-3 K where the explicit
    solver at its step is off by 1e-2–1e-1 K; and the explicit solver first order."""
    sim = cj.Simulation(params, cj.SimConfig(**CASE, thermal_solver="modal"))
    m = jax.block_until_ready(sim("sigmoid", initial_state=start))
    (e1, e2), ref = _explicit_pair(params, start)
    for key, tol in [("peak_temperature_C", 1e-3), ("peak_temperature_smooth_C", 1e-3), ("max_axial_delta_C", 1e-3), ("max_radial_delta_C", 1e-3), ("uniformity_axial_max", 1e-5), ("uniformity_radial_max", 1e-6)]:
        get = lambda r: getattr(r.thermal.metrics, key)  # noqa: E731
        assert abs(float(get(m)) - float(ref(get))) < tol, (key, float(get(m)), float(ref(get)))
    # the explicit solver's own error halves with its step (first order), so the reference is one
    get = lambda r: r.thermal.metrics.max_axial_delta_C  # noqa: E731
    ratio = abs(float(get(e1)) - float(ref(get))) / abs(float(get(e2)) - float(ref(get)))
    assert 1.8 < ratio < 2.2, ratio
    for key in ("radial_line_C", "axial_line_C", "min_temperature_C", "peak_temperature_C"):
        np.testing.assert_allclose(getattr(m.thermal.history, key), ref(lambda r: getattr(r.thermal.history, key)), rtol=0, atol=2e-3, err_msg=key)
    np.testing.assert_allclose(m.thermal.field_C, ref(lambda r: r.thermal.field_C), rtol=0, atol=2e-3)
    np.testing.assert_allclose(m.final_state.field_C, ref(lambda r: r.final_state.field_C), rtol=0, atol=2e-3)
    mm = m.thermal.metrics
    assert abs(float(mm.thermal_energy_residual_J)) < 1e-9 * float(mm.heat_in_J)
    return m, e1


@pytest.mark.slow  # 32 s (one-way) and 45 s (two-way) on 2 cores; the default suite checks the modal step against the stencil exactly
@pytest.mark.parametrize("coupling", ["one-way", "two-way"])
def test_modal_agrees_with_the_converged_explicit_solver(params, coupling):
    """Every thermal metric, the saved lines and snapshots against the explicit solver
    extrapolated to a zero step; the heat balance closes to round-off; with one-way coupling
    the driveline is the same to the last bit, with the fade it follows the field."""
    p = _sub(params, "thermal", coupling=coupling, **FADE)
    m, e = _check_against_reference(p, cj.Simulation(p, cj.SimConfig(**CASE)).initial_state())
    if coupling == "one-way":
        assert float(m.metrics.friction_work_J) == float(e.metrics.friction_work_J)
    else:  # the fade acts (the face passes 50 °C) and the friction work follows the field
        assert float(m.metrics.friction_work_J) != float(e.metrics.friction_work_J)
        assert abs(float(m.metrics.friction_work_J / e.metrics.friction_work_J) - 1) < 1e-4


@pytest.mark.slow  # 30 s on 2 cores: three more compilations
def test_a_run_continued_from_a_heated_field_agrees_with_the_explicit_solver(params):
    """From a heated, non-uniform field (the final state of an engagement): the modal solver
    projects it on its modes and still agrees with the converged explicit solver."""
    sim = cj.Simulation(params, cj.SimConfig(**CASE, thermal_solver="modal"))
    heated = sim("sigmoid", initial_state=sim.initial_state()).final_state
    _check_against_reference(params, heated)


@pytest.mark.slow  # 25–40 s on 2 cores: two runs on a 101-node grid
def test_truncation_rule_keeps_the_error_below_its_tolerance(params):
    """K from choose_modes (with the quasi-static correction) against every mode kept, on a
    grid where the rule truncates: the face temperatures within the rule's tolerance."""
    config = dict(n_radial=101, n_axial=21, t_end_s=1.5, save_dt_s=1e-2, snapshot_times_s=())
    k = th.choose_modes(params, 101, 21)
    assert 8 <= k < 101
    full, cut = _run(params, "modal", thermal_modes=101, **config), _run(params, "modal", **config)
    assert cj.thermal_plan(params, cj.SimConfig(**config, thermal_solver="modal")).modes == k
    for key in ("peak_temperature_C", "peak_temperature_smooth_C", "max_radial_delta_C"):
        assert abs(float(getattr(cut.thermal.metrics, key) - getattr(full.thermal.metrics, key))) < th.MODE_TOLERANCE_K, key


@pytest.mark.slow  # 70-85 s: the default suite stays under 10 min on 2 cores
def test_gradient_through_the_eigen_decomposition_matches_finite_differences(params):
    """d(smooth peak)/d(λ, η, H_f, r2) through eigh against central differences."""
    config = cj.SimConfig(**{**SMALL, "snapshot_times_s": ()}, thermal_solver="modal")
    sim = cj.Simulation(params, config)
    paths = ["thermal.conductivity_W_m_K", "thermal.heat_partition", "thermal.thickness_m", "clutch.radius_outer_m"]
    x0 = jnp.array([float(cj.get_param(params, k)) for k in paths])

    def f(x):
        p = params
        for k, v in zip(paths, x):
            p = cj.set_param(p, k, v)
        return sim("sigmoid", p).thermal.metrics.peak_temperature_smooth_C

    g = np.asarray(jax.grad(f)(x0))
    ff = jax.jit(f)
    for i in range(len(paths)):
        h = 1e-4 * float(x0[i])
        e = jnp.zeros(len(paths)).at[i].set(h)
        fd = float((ff(x0 + e) - ff(x0 - e)) / (2 * h))
        assert abs(g[i] - fd) <= 3e-5 * abs(fd) + 1e-9, (paths[i], g[i], fd)


@pytest.mark.slow  # 70-85 s: the default suite stays under 10 min on 2 cores
def test_jit_vmap_and_plain_calls_agree(params):
    config = cj.SimConfig(**{**SMALL, "snapshot_times_s": ()}, thermal_solver="modal")
    sim = cj.Simulation(params, config)
    lams = jnp.array([0.8, 1.2]) * params.thermal.conductivity_W_m_K
    batch = jax.vmap(lambda lam: sim("sigmoid", cj.set_param(params, "thermal.conductivity_W_m_K", lam)).thermal.metrics.peak_temperature_C)(lams)
    for i, lam in enumerate(lams):
        one = sim("sigmoid", cj.set_param(params, "thermal.conductivity_W_m_K", float(lam))).thermal.metrics.peak_temperature_C
        assert abs(float(batch[i]) - float(one)) < 1e-9


@pytest.mark.parametrize(
    "field, value, message",
    [
        ("thermal_solver", "implicit", "config.thermal_solver = 'implicit' must be 'modal' or 'explicit'"),
        ("thermal_solver", 3, "config.thermal_solver = 3 must be 'modal' or 'explicit'"),
        ("thermal_modes", 0, "config.thermal_modes = 0 must be None or an integer in [1, 401]"),
        ("thermal_modes", 402, "config.thermal_modes = 402 must be None or an integer in [1, 401]"),
        ("thermal_modes", 2.5, "config.thermal_modes = 2.5 must be None or an integer in [1, 401]"),
    ],
)
def test_solver_settings_are_validated(field, value, message):
    with pytest.raises(cj.ParameterError) as err:
        cj.SimConfig(**{field: value})
    assert message in str(err.value)


def test_modal_allows_a_thermal_step_above_the_explicit_bound(params):
    """Exact in time: thermal_dt_s past Eq. 18's bound is refused for the explicit solver and
    runs for the modal one, close to the run at the default step."""
    kw = dict(n_radial=21, n_axial=11, t_end_s=1.0, save_dt_s=0.1, snapshot_times_s=())
    stable = th.stable_step_s(params, 21, 11)
    big = 0.1
    assert big > stable
    with pytest.raises(cj.ParameterError, match="exceeds the stable explicit step"):
        cj.thermal_plan(params, cj.SimConfig(**kw, thermal_dt_s=big, thermal_solver="explicit"))
    coarse = _run(params, "modal", thermal_dt_s=big, **kw)
    fine = _run(params, "modal", **kw)
    assert abs(float(coarse.thermal.metrics.peak_temperature_C - fine.thermal.metrics.peak_temperature_C)) < 1.0


def test_operator_rows_are_the_full_field_rows(params):
    """The face, mid-plane and axial-line weights give the same rows as the whole field."""
    nr, nz = 21, 11
    lines = line_indices(cj.SimConfig(n_radial=nr, n_axial=nz))
    op = modal.modal_operator(params, nr, nz, 12, lines)
    key = jax.random.PRNGKey(0)
    coeffs = jax.random.normal(key, op.rate_per_s.shape)
    state = modal.ModalState(coeffs, jnp.asarray(3.0e3), jnp.asarray(jax.random.normal(key, (2, op.from_z.shape[1]))))
    field = np.asarray(modal.full_field(op, state, 30.0))
    face = modal.rows_from_features(op.face_weights, modal.face_features(op, state, op.from_z[0]), 30.0)
    mid = modal.rows_from_features(op.mid_weights, modal.face_features(op, state, op.from_z[nz // 2]), 30.0)
    np.testing.assert_allclose(face, field[:, 0], atol=1e-10)
    np.testing.assert_allclose(face, field[:, -1], atol=1e-10)
    np.testing.assert_allclose(mid, field[:, nz // 2], atol=1e-10)
    np.testing.assert_allclose(modal.axial_line(op, state, 30.0), field[lines[0], :], atol=1e-10)


@pytest.mark.slow  # 70-85 s: the default suite stays under 10 min on 2 cores
def test_a_simulation_keeps_its_own_operator_and_builds_any_other(params):
    """Called with its own parameters, a Simulation passes the operator it computed once
    (no eigen-decomposition in the program); any other set, concrete, traced or given to a
    compiled run, gets its own operator: each agrees with a run that builds it in the program."""
    config = cj.SimConfig(**{**SMALL, "snapshot_times_s": (1.0,)}, thermal_solver="modal")
    sim = cj.Simulation(params, config)
    assert "eigh" not in sim.lower("sigmoid").as_text().lower()
    assert "eigh" in sim.lower("sigmoid", params=cj.set_param(params, "thermal.conductivity_W_m_K", params.thermal.conductivity_W_m_K)).as_text().lower()
    other = cj.set_param(params, "thermal.conductivity_W_m_K", 1.3 * params.thermal.conductivity_W_m_K)

    def numbers(result):
        return np.concatenate([np.ravel(result.thermal.field_C), np.ravel(result.final_state.field_C), np.ravel(result.thermal.history.radial_line_C)])

    own = numbers(sim("sigmoid"))
    built = numbers(cj.Simulation(params, config)("sigmoid", params=jax.tree_util.tree_map(lambda x: x, params)))
    np.testing.assert_allclose(own, built, rtol=1e-12, atol=1e-9)
    run = sim.compile("sigmoid")
    np.testing.assert_allclose(numbers(run("sigmoid")), own, rtol=1e-12, atol=1e-9)
    theirs = numbers(cj.Simulation(other, config)("sigmoid", params=jax.tree_util.tree_map(lambda x: x, other)))
    assert np.max(np.abs(theirs - own)) > 1e-2  # the conductivity matters
    np.testing.assert_allclose(numbers(run("sigmoid", params=other)), theirs, rtol=1e-12, atol=1e-9)
    traced = jax.jit(lambda lam: sim("sigmoid", cj.set_param(params, "thermal.conductivity_W_m_K", lam)).thermal.metrics.peak_temperature_C)
    assert abs(float(traced(1.3 * params.thermal.conductivity_W_m_K)) - float(cj.Simulation(other, config)("sigmoid").thermal.metrics.peak_temperature_C)) < 1e-9
