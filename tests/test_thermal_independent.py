"""Independent checks of the thermal model inside the coupled run (issue 20, part B).

Every expected value here is computed in plain NumPy from the equations of docs/MODEL.md §6–§7
and from what a run saves (history rows, saved lines, field snapshots); nothing on the expected
side calls clutchjax.model.thermal or clutchjax.model.metrics. What is checked: the line metrics and peaks
recomputed from the saved data (Eq. 19 with n − 1), the face flux of Eq. 11 after one step
(size, η, N, the ∝ r shape, the half cells), its integral over the face, the rim convection of
Eq. 13 inside the coupled run for both ``thermal.disc_speed`` options, the heat balance, a whole
independent finite-volume march, and the gradients of every thermal metric the optimiser
(peak_temperature_smooth_C) and the calibration (peak temperature, line differences,
uniformity coefficients, peak at a saved time) use.

When each metric is taken (clutchjax/model/metrics.py, docs/MODEL.md §7): the four line metrics, the
face-node peak and the smooth peak after every thermal step (the running tally); the whole-field
peak, the history rows and the lines at the saved points only. The runs here save every
driveline step (save_dt_s = dt_s), take one thermal step per driveline step (plan.every = 1,
asserted) and ask for a field snapshot at every saved point, so the saved rows hold every
thermal step: each metric is then exactly a maximum over the saved rows, and the comparisons are
at round-off.

The case (``_case_params``): N = 4 friction pairs (two discs), so that a flux split by N and one
split by N/2 or by the number of discs give different numbers (at N = 2 some of them agree);
η = 0.304 (the default, not 1); P_max = 5 MPa reached by a 50 1/s exponential ramp, so that on the
11 × 7 grid a 70 ms run slips, locks at about 51 ms and cools for 19 ms: the maxima in time are
inside the run, and both sides of lock-up are seen.
"""

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import clutchjax as cj

NR, NZ = 11, 7
DT = 1e-4
T_END = 0.07
N_STEPS = 700
EPS = np.finfo(np.float64).eps
# The explicit stencil, marched again here node by node: the modal solver, the default, is
# checked against the explicit one in tests/test_modal.py.
CONFIG = cj.SimConfig(t_end_s=T_END, save_dt_s=DT, n_radial=NR, n_axial=NZ, snapshot_times_s=tuple(i * DT for i in range(N_STEPS + 1)), thermal_solver="explicit")
RATE_PER_S = 50.0
PROFILE = cj.Exponential(rate_per_s=RATE_PER_S)  # P = P_max·(1 − exp(−50 t))
# The thermal metrics the optimiser (objectives.py: the smooth peak) and the calibration
# (paper.TARGETS: the hard peak, both line differences, both uniformity coefficients, the hottest
# node at a saved time) read; the last is the history's hottest node at the final saved point.
GRADIENT_KEYS = (
    "peak_temperature_smooth_C",
    "peak_temperature_C",
    "max_axial_delta_C",
    "uniformity_axial_max",
    "max_radial_delta_C",
    "uniformity_radial_max",
    "final_saved_peak_C",
)


def _sub(params, sub, **kw):
    return dataclasses.replace(params, **{sub: dataclasses.replace(getattr(params, sub), **kw)})


def _case_params(params):
    return _sub(params, "clutch", n_pairs=4.0, pressure_max_Pa=5e6)


@dataclasses.dataclass(frozen=True)
class _Run:
    """One run and its saved data as NumPy arrays (rows: t = 0, Δt, 2Δt, ...)."""

    params: object
    sim: object
    result: object

    @property
    def time(self):
        return np.asarray(self.result.history.time_s)

    @property
    def fields(self):
        return np.asarray(self.result.thermal.field_C)

    def history(self, name):
        return np.asarray(getattr(self.result.history, name))

    def lines(self, name):
        return np.asarray(getattr(self.result.thermal.history, name))

    def metric(self, name):
        return float(getattr(self.result.thermal.metrics, name))


def _run(params):
    sim = cj.Simulation(params, CONFIG)
    assert sim.plan.every == 1 and sim.plan.substeps == 1 and sim.plan.dt_s == DT  # one thermal step per saved row
    return _Run(params, sim, sim(PROFILE))


@pytest.fixture(scope="module")
def driven(params):
    return _run(_case_params(params))


@pytest.fixture(scope="module")
def driving(params):
    return _run(_sub(_case_params(params), "thermal", disc_speed="driving"))


# -- The independent side: the disc's finite volumes, Eq. 11 and Eq. 13 in NumPy.


@dataclasses.dataclass(frozen=True)
class _Disc:
    r1: float
    r2: float
    dr: float
    dz: float
    r: np.ndarray  # node radii (NR,)
    area: np.ndarray  # face area of each node's annular cell (NR,) [m²]
    hz: np.ndarray  # cell heights (NZ,) [m]
    cap: np.ndarray  # ρc·V (NR, NZ) [J/K]
    face_integral: np.ndarray  # ∫ r·2πr dr over each node's face cell (NR,) [m³]
    lam: float
    rho_c: float


def _disc(p) -> _Disc:
    """The node-centred finite volumes of docs/MODEL.md §6, from the grid spacing: node j at
    r1 + jΔr, k at kΔz; half cells on r1, r2 and on both faces."""
    r1, r2 = float(p.clutch.radius_inner_m), float(p.clutch.radius_outer_m)
    h = float(p.thermal.thickness_m)
    dr, dz = (r2 - r1) / (NR - 1), h / (NZ - 1)
    r = r1 + dr * np.arange(NR)
    # The annulus between the midpoints: 2π·r·Δr inside; the half cells at r1 and r2 are
    # 2π·(r1 + Δr/4)·Δr/2 and 2π·(r2 − Δr/4)·Δr/2 (their centroid radius, not the node's).
    area = 2 * np.pi * r * dr
    area[0] = 2 * np.pi * (r1 + dr / 4) * (dr / 2)
    area[-1] = 2 * np.pi * (r2 - dr / 4) * (dr / 2)
    hz = np.full(NZ, dz)
    hz[0] = hz[-1] = dz / 2
    rho_c = float(p.thermal.density_kg_m3) * float(p.thermal.specific_heat_J_kg_K)
    # ∫ r·2πr dr over the cell (Eq. 11: q ∝ r): 2π(r²Δr + Δr³/12) inside, the exact cubes on the half cells.
    face_integral = 2 * np.pi * (r**2 * dr + dr**3 / 12)
    face_integral[0] = 2 * np.pi / 3 * ((r1 + dr / 2) ** 3 - r1**3)
    face_integral[-1] = 2 * np.pi / 3 * (r2**3 - (r2 - dr / 2) ** 3)
    return _Disc(r1, r2, dr, dz, r, area, hz, rho_c * area[:, None] * hz[None, :], face_integral, float(p.thermal.conductivity_W_m_K), rho_c)


def _h_eq13(p, speed_rad_s, radius_m):
    """Rotating-disc convection coefficient, Eq. 13–14 as printed (docs/MODEL.md §6) [W/(m²·K)]."""
    lam_air, nu = float(p.thermal.air_conductivity_W_m_K), float(p.thermal.air_viscosity_m2_s)
    re = np.abs(np.asarray(speed_rad_s, float)) * radius_m**2 / nu
    nusselt = np.where(re < 2.4e5, 0.02 * re**0.8, 0.35 * re**0.55)
    return lam_air / radius_m * nusselt


def _disc_speed(run):
    """The speed each thermal step convects at: the named disc's speed at the end of the
    driveline step (rows 1..N)."""
    name = "speed_driven_rad_s" if run.params.thermal.disc_speed == "driven" else "speed_driving_rad_s"
    return run.history(name)[1:]


def _step_losses(run, speed):
    """Heat convected from r1 and r2 in each thermal step [J] (N,): explicit, at the start
    field (rows 0..N−1) and the step's disc speed."""
    p, d = run.params, _disc(run.params)
    t_amb = float(p.thermal.ambient_temperature_C)
    f = run.fields[:-1]
    inner = _h_eq13(p, speed, d.r1) * 2 * np.pi * d.r1 * ((f[:, 0, :] - t_amb) @ d.hz)
    outer = _h_eq13(p, speed, d.r2) * 2 * np.pi * d.r2 * ((f[:, -1, :] - t_amb) @ d.hz)
    return DT * (inner + outer)


def _uniformity(lines):
    """Eq. 19 along each row of ``lines``: sample standard deviation (n − 1) over the mean, in °C."""
    return lines.std(axis=1, ddof=1) / lines.mean(axis=1)


def _assert_within(ours, expected, tol, what=""):
    """|ours − expected| ≤ tol elementwise (tol may be an array), with the worst ratio in the message."""
    err = np.abs(np.asarray(ours) - np.asarray(expected))
    ratio = np.max(err / tol)
    assert ratio <= 1.0, f"{what}: largest |error|/tolerance = {ratio:.3g} (largest error {err.max():.3g})"


def _line_index(grid_m, target_m):
    return int(np.argmin(np.abs(grid_m - target_m)))


def _lines(run):
    """The axial line (nodes nearest r1 + fraction·(r2 − r1), every z) and the radial line
    (nodes nearest fraction·H_f, every r), read from the snapshots."""
    d = _disc(run.params)
    j = _line_index(d.r, d.r1 + CONFIG.axial_line_r_fraction * (d.r2 - d.r1))
    k = _line_index(d.dz * np.arange(NZ), CONFIG.radial_line_z_fraction * float(run.params.thermal.thickness_m))
    return j, k, run.fields[:, j, :], run.fields[:, :, k]


def _smooth_peak(fields, beta):
    """(1/β)·log Σ exp(β·T) over both faces and every thermal step (rows 1..N)."""
    faces = np.concatenate([fields[1:, :, 0], fields[1:, :, -1]], axis=1).ravel()
    top = faces.max()
    return top + np.log(np.sum(np.exp(beta * (faces - top)))) / beta, faces.size


# -- 1. Every metric recomputed from the saved data.


def test_saved_rows_hold_every_thermal_step(driven):
    run = driven
    assert run.time.shape == (N_STEPS + 1,) and run.fields.shape == (N_STEPS + 1, NR, NZ)
    np.testing.assert_array_equal(np.asarray(run.result.thermal.snapshot_times_s), run.time)
    np.testing.assert_allclose(run.time, DT * np.arange(N_STEPS + 1), rtol=1e-12, atol=0)  # products (b+1)·Δt
    assert int(run.result.thermal.metrics.thermal_steps) == N_STEPS
    j, k, axial, radial = _lines(run)
    assert (j, k) == (NR - 1, NZ - 1)  # on 11 nodes the node nearest 0.995 of the width is r2; the radial line is the face
    # the saved lines are those nodes of the field, bit for bit
    np.testing.assert_array_equal(run.lines("axial_line_C"), axial)
    np.testing.assert_array_equal(run.lines("radial_line_C"), radial)
    d = _disc(run.params)
    assert run.metric("axial_line_r_m") == pytest.approx(d.r[j], rel=1e-15)
    assert run.metric("radial_line_z_m") == pytest.approx(float(run.params.thermal.thickness_m), rel=1e-15)
    assert np.all(run.fields[0] == float(run.params.thermal.initial_temperature_C))


def _argmax_checked(values, tol):
    """First index of the maximum, after checking that no other row is within ``tol`` of it
    (else a round-off difference could pick another row and the time check would be moot)."""
    i = int(np.argmax(values))
    others = np.delete(values, i)
    assert values[i] - others.max() > 2 * tol, "two saved rows tie within round-off; choose another case"
    return i


def test_line_metrics_and_peaks_recomputed_from_the_saved_lines(driven):
    """Eq. 19 (°C, n − 1), max − min along each line, the hottest node and the smooth peak, in
    NumPy from the saved lines and snapshots, against the running metrics of the tally and the
    history columns.

    Tolerances. Temperature differences: max − min of stored values is one rounding on either
    side: ε·T_max. Uniformity: the deviations T_i − mean carry an absolute error of about
    n·ε·T_max (the mean's sum), the square root halves the relative error of the sum of squares,
    and the division adds ε: |ΔU| ≤ (n + 4)·ε·T_max/mean_min. Times are the same products
    (b + 1)·Δt formed in two places (an off-by-one step would be 1/700 of the run): 1e-12
    relative. The smooth peak: the streaming sum of m = 2·NR·N_steps exponentials carries a
    relative error ≤ m·ε, i.e. m·ε/β in the log, and a few roundings of the result: 8ε·|S|."""
    run = driven
    t_max = run.fields.max()
    _, _, axial, radial = _lines(run)
    delta_tol = EPS * t_max
    u_tol = (NR + 4) * EPS * t_max / min(axial.mean(axis=1).min(), radial.mean(axis=1).min())
    time_rtol = 1e-12
    for name, values, tol in (
        ("max_axial_delta_C", np.ptp(axial, axis=1), delta_tol),
        ("max_radial_delta_C", np.ptp(radial, axis=1), delta_tol),
        ("uniformity_axial_max", _uniformity(axial), u_tol),
        ("uniformity_radial_max", _uniformity(radial), u_tol),
    ):
        i = _argmax_checked(values, tol)
        assert 0 < i < N_STEPS, name  # the maximum is inside the run, not at its ends
        assert run.metric(name) == pytest.approx(values[i], rel=0, abs=tol), name
        time_name = name.removesuffix("_C") + "_time_s"
        assert run.metric(time_name) == pytest.approx(run.time[i], rel=time_rtol), name
    # the history columns, row by row
    np.testing.assert_allclose(run.lines("max_axial_delta_C"), np.ptp(axial, axis=1), rtol=0, atol=delta_tol)
    np.testing.assert_allclose(run.lines("max_radial_delta_C"), np.ptp(radial, axis=1), rtol=0, atol=delta_tol)
    np.testing.assert_allclose(run.lines("uniformity_axial"), _uniformity(axial), rtol=0, atol=u_tol)
    np.testing.assert_allclose(run.lines("uniformity_radial"), _uniformity(radial), rtol=0, atol=u_tol)
    # hottest node: the running peak (faces every step, whole field at saved rows) is the maximum
    # over all rows of the whole field, first reached at the argmax row
    hottest = run.fields.reshape(N_STEPS + 1, -1).max(axis=1)
    np.testing.assert_array_equal(run.lines("peak_temperature_C"), hottest)
    np.testing.assert_array_equal(run.lines("min_temperature_C"), run.fields.reshape(N_STEPS + 1, -1).min(axis=1))
    i = _argmax_checked(hottest, delta_tol)
    assert run.metric("peak_temperature_C") == hottest[i]
    assert run.metric("peak_temperature_time_s") == pytest.approx(run.time[i], rel=time_rtol)
    assert run.metric("final_peak_temperature_C") == hottest[-1]
    beta = CONFIG.peak_sharpness_per_K
    smooth, m = _smooth_peak(run.fields, beta)
    assert run.metric("peak_temperature_smooth_C") == pytest.approx(smooth, rel=0, abs=m * EPS / beta + 8 * EPS * smooth)
    assert hottest[i] <= smooth <= hottest[i] + math.log(m) / beta  # the documented bounds of the smooth peak


# -- 2./3. The face flux of Eq. 11 after one step, and its integral over the face.


def _first_step_face_energy(run):
    """Predicted heat into each face cell of each face during the first thermal step [J] (NR,),
    from Eq. 11, and a bound on the relative deviation of the code's friction torque from the
    sliding torque T_c in that step (the smooth clip of docs/MODEL.md §1).

    Eq. 11: on each friction face of the disc the flux η·q(r) = η·f_c·P·r·|ω_rel| enters; over
    a cell it integrates to η·f_c·P·|ω_rel|·∫ r·2πr dr. The step uses f_c at the slip at the
    start of the step, P at its midpoint and the step-mean slip (docs/MODEL.md §1, §2, §4)."""
    p, c = run.params, run.params.clutch
    d = _disc(p)
    w1, w2 = run.history("speed_driving_rad_s"), run.history("speed_driven_rad_s")
    slip0 = w1[0] - w2[0]
    slip_mean = 0.5 * (w1[0] + w1[1]) - 0.5 * (w2[0] + w2[1])
    mu_s, mu_c = float(c.mu_static), float(c.mu_coulomb)
    f_c = mu_c + (mu_s - mu_c) * math.exp(-((abs(slip0) / float(c.stribeck_speed_rad_s)) ** float(c.stribeck_exponent)))  # Eq. 4
    p_max = float(c.pressure_max_Pa)
    pressure = min(max(p_max * (1 - math.exp(-RATE_PER_S * 0.5 * DT)), 0.0), p_max)
    eta = float(p.thermal.heat_partition)
    energy = DT * eta * f_c * pressure * slip_mean * d.face_integral
    # The clip ½[√((x + T_c)² + w²) − √((x − T_c)² + w²)] of the stick torque x ≈ slip/(Δt(1/I1 + 1/I2))
    # (from rest: no other acceleration in the first step) falls short of T_c by a relative
    # w²/(2(x² − T_c²)); x is taken at half its value, which only enlarges the bound.
    t_c = f_c * pressure * 2 * np.pi / 3 * float(c.n_pairs) * (d.r2**3 - d.r1**3)
    width = CONFIG.lockup_smoothing * t_c + 1e-6
    stick = 0.5 * slip0 / (DT * (1 / float(c.inertia_driving_kg_m2) + 1 / float(c.inertia_driven_kg_m2)))
    return energy, width**2 / (2 * (stick**2 - t_c**2))


def test_first_step_face_temperature_rise_is_eq11(driven):
    """From the uniform T0 field the first step has no conduction (every difference is 0) and no
    convection (the rims are at ambient), so each face node rises by exactly its share of
    Eq. 11's heat over its own capacity ρc·V (half cell in z; half cells in r on r1 and r2),
    and no other node moves.

    Tolerance: the field is stored as T0 + ΔT, rounded to half an ulp of 30 °C; both sides form
    ΔT in about 30 roundings (ε each, relative); plus the smooth clip's deficit bound."""
    run = driven
    p = run.params
    t0 = float(p.thermal.initial_temperature_C)
    d = _disc(p)
    energy, clip = _first_step_face_energy(run)
    predicted = energy / d.cap[:, 0]
    assert clip < 1e-14
    first = run.fields[1]
    tol = np.spacing(t0) + predicted * (30 * EPS + clip)
    for k in (0, NZ - 1):
        _assert_within(first[:, k] - t0, predicted, tol, f"face k = {k}")
    assert np.all(first[:, 1:-1] == t0)  # no node inside the disc has moved


def test_face_heat_integrates_to_the_closed_form(driven):
    """The face heat of the first step, read back from the field (ΔT·ρc·V per face node),
    summed over one face, against the closed form η·f_c·P·|ω_rel|·∫ r·2πr dr =
    η·f_c·P·|ω_rel|·2π(r2³ − r1³)/3 over the step.

    The code does not use a quadrature rule here: its node weights are the exact cell integrals
    (r_{j+½}³ − r_{j−½}³)/(r2³ − r1³) (docs/MODEL.md §6), which telescope to 1. So the tolerance
    is round-off (per node as in the test above, summed), not a rule's error term. A node-value
    (midpoint) rule, q(r_j)·A_j, would miss each interior cell by 2πΔr³/12·(ηf_cP|ω|) and each
    half cell at a rim by about π·r·Δr²/4: that error is computed below and must exceed the
    tolerance by far, so the check can tell an exact integral from a rule."""
    run = driven
    p = run.params
    t0 = float(p.thermal.initial_temperature_C)
    d = _disc(p)
    energy, clip = _first_step_face_energy(run)
    closed = energy.sum() / d.face_integral.sum() * 2 * np.pi / 3 * (d.r2**3 - d.r1**3)  # the same prefactor × the closed form
    assert d.face_integral.sum() == pytest.approx(2 * np.pi / 3 * (d.r2**3 - d.r1**3), rel=NR * EPS)  # the cells tile the face
    tol_node = np.spacing(t0) * d.cap[:, 0] + energy * (30 * EPS + clip)
    for k in (0, NZ - 1):
        got = (run.fields[1][:, k] - t0) * d.cap[:, 0]
        _assert_within(got, energy, tol_node, f"face k = {k}")
        assert got.sum() == pytest.approx(closed, rel=0, abs=tol_node.sum() + NR * EPS * closed)
    # The code's weights themselves, against the exact cell integrals. (r_{j+½}³ − r_{j−½}³) loses
    # the digits of the cubes it subtracts: its relative error is a few ε times r³/(r_{j+½}³ − r_{j−½}³),
    # at most r2/(1.5Δr) (the half cell at r2); 4ε times that, and NR·ε for the normalising sums.
    weights = np.asarray(cj.model.thermal.make_grid(p.clutch, p.thermal, NR, NZ).face_weight)
    cancellation = d.r2**3 / (2 * np.pi / 3) / d.face_integral.min()
    np.testing.assert_allclose(weights, d.face_integral / d.face_integral.sum(), rtol=(4 * cancellation + NR) * EPS)
    assert weights.sum() == pytest.approx(1.0, rel=NR * EPS)
    midpoint = d.r * d.area  # node value of r times the cell's face area
    rule_error = np.abs(midpoint / midpoint.sum() - d.face_integral / d.face_integral.sum())
    assert rule_error.max() > 1e3 * (tol_node / energy.sum()).max()


# -- 4. No air conduction, no convective loss; the heat balance.


def _balance_bound(run):
    """Worst-case round-off of heat_in − loss − content [J]: every node's stored temperature
    is rounded once per step (≤ ε·T_max/2, two roundings allowed), accumulating over the steps
    in the content ρc·ΣV(T − T0); the tallies add one rounding per step and the content's sum
    one per node, relative to the heat moved."""
    tm = run.result.thermal.metrics
    cap_total = _disc(run.params).cap.sum()
    heat = float(tm.heat_in_J) + float(tm.convective_loss_J)
    return N_STEPS * EPS * run.fields.max() * cap_total + (N_STEPS + NR * NZ) * EPS * heat


def test_no_air_conductivity_no_loss_and_the_heat_balance(driven):
    """λ_air = 0 switches convection off exactly (h = λ_air/r·Nu = 0); with and without it the heat
    in is the share 2η/N of the friction work (both faces of one of the N/2 discs), and
    heat_in − loss − ΔρcΣV(T − T0) (with the content summed here from the final field, and as the
    code reports it) is round-off (:func:`_balance_bound`). The history's mean temperature, which
    the code forms from the heat balance, must equal ΣρcV·T/ΣρcV of each saved field: a step
    whose heat were lost or counted twice would move it by 1/700 of the heat or more."""
    calm = _run_like(driven, _sub(driven.params, "thermal", air_conductivity_W_m_K=0.0))
    assert float(calm.result.thermal.metrics.convective_loss_J) == 0.0
    for r in (driven, calm):
        m = r.result.thermal.metrics
        share = 2 * float(r.params.thermal.heat_partition) / float(r.params.clutch.n_pairs)
        assert float(m.heat_in_J) == pytest.approx(share * float(r.result.metrics.friction_work_J), rel=2 * N_STEPS * EPS)  # two tallies of N terms
        cap = _disc(r.params).cap
        content = np.sum(cap * (r.fields[-1] - float(r.params.thermal.initial_temperature_C)))
        bound = _balance_bound(r)
        assert bound < 1e-9 * float(m.heat_in_J)  # far below one step's heat
        assert abs(float(m.heat_in_J) - float(m.convective_loss_J) - content) < bound
        assert abs(float(m.heat_content_change_J) - content) < bound  # the reported content, against the field's
        assert abs(float(m.thermal_energy_residual_J)) < bound
        mean = np.einsum("njk,jk->n", r.fields, cap) / cap.sum()
        # the mean: the balance bound over ΣρcV, plus the rounding of ΣρcV·T over the nodes
        np.testing.assert_allclose(r.lines("mean_temperature_C"), mean, rtol=0, atol=bound / cap.sum() + 4 * NR * NZ * EPS * r.fields.max())


def _run_like(run, params):
    """``run``'s simulation (the same compiled program) with other parameter values."""
    return _Run(params, run.sim, run.sim(PROFILE, params))


# -- 5. Rim convection in the coupled run, both disc speeds; the whole march in NumPy.


def _loss_tolerance(run, losses):
    """Round-off of a sum of N per-step losses, each of a handful of products: both sides sum
    N terms (≤ N·ε relative each) and the terms differ by ≤ 16ε relative (the excess T − T_amb
    is exact on both sides: Sterbenz, T within a factor 2 of T_amb)."""
    return (2 * N_STEPS + 16) * EPS * np.sum(np.abs(losses))


@pytest.mark.parametrize("which", ["driven", "driving"])
def test_convective_loss_is_eq13_at_the_chosen_disc_speed(which, request):
    """The convective loss of the coupled run against Σ_steps Δt·h(ω)·2πr·Σ_k Δz_k·(T − T_amb) on
    both rims, with h from Eq. 13 in NumPy at the speed of the disc ``thermal.disc_speed``
    names, and the field the step starts from (explicit). Also row by row: the history's mean
    temperature gives the code's accumulated loss, heat_in − ρc·ΣV·(mean − T0)."""
    run = request.getfixturevalue(which)
    p = run.params
    losses = _step_losses(run, _disc_speed(run))
    total = float(run.result.thermal.metrics.convective_loss_J)
    tol = _loss_tolerance(run, losses)
    assert total == pytest.approx(losses.sum(), rel=0, abs=tol)
    # the other disc's speed gives a clearly different loss: the check tells the options apart
    other = "speed_driving_rad_s" if p.thermal.disc_speed == "driven" else "speed_driven_rad_s"
    assert abs(_step_losses(run, run.history(other)[1:]).sum() - total) > 1e6 * tol
    # row by row (the mean is stored rounded to ε·T, times ρc·ΣV; the heat in is 2η/N·W_f up to the balance bound)
    cap_total = _disc(p).cap.sum()
    code_cum = _code_cumulative_loss(run)
    ours_cum = np.concatenate([[0.0], np.cumsum(losses)])
    np.testing.assert_allclose(code_cum, ours_cum, rtol=0, atol=_balance_bound(run) + 2 * cap_total * EPS * run.fields.max())
    # the default air gives a loss that is small but not negligible next to the round-off
    assert 1e-6 < total / float(run.result.thermal.metrics.heat_in_J) < 1e-2


def _code_cumulative_loss(run):
    """The code's convective loss accumulated to each saved row [J]: the history's mean
    temperature is T0 + (heat in − loss)/ρc·ΣV (docs/MODEL.md §6), and the heat in is the share
    2η/N of the friction work (history)."""
    p = run.params
    share = 2 * float(p.thermal.heat_partition) / float(p.clutch.n_pairs)
    t0 = float(p.thermal.initial_temperature_C)
    return share * run.history("friction_work_J") - _disc(p).cap.sum() * (run.lines("mean_temperature_C") - t0)


def _locked_rows(run):
    """Rows (of the steps 1..N) after lock-up, and the slipping rows before it."""
    t_lock = float(run.result.metrics.engagement_time_s)
    assert 0.5 * T_END < t_lock < 0.9 * T_END  # both phases are in the run
    t = run.time[1:]
    return t > t_lock + DT, t < t_lock - DT


def test_driving_disc_speed_convects_more_while_slipping_and_the_same_once_locked(driven, driving):
    """``disc_speed = "driving"`` convects at the driving discs' speed (the input side, at the
    engine's speed), the default at the driven discs' (from rest): more loss while the clutch
    slips, and the same coefficient once it is locked and both turn together.

    After lock-up the two speeds differ by less than the lock tolerance Δω, so h (∝ ω^0.8 or
    ω^0.55) differs by at most a relative 0.8·Δω/ω_min; the per-step losses of the driving run
    then agree with those at the driven speed within that, plus the round-off of
    :func:`_loss_tolerance` per step."""
    assert float(driving.result.thermal.metrics.convective_loss_J) > float(driven.result.thermal.metrics.convective_loss_J) * 1.01
    locked, slipping = _locked_rows(driving)
    w1, w2 = driving.history("speed_driving_rad_s")[1:], driving.history("speed_driven_rad_s")[1:]
    tol_w = float(driving.params.clutch.lock_tolerance_rad_s)
    assert np.all(np.abs(w1 - w2)[locked] < tol_w) and np.all((w1 - w2)[slipping] > tol_w)
    at_driving = _step_losses(driving, w1)
    at_driven = _step_losses(driving, w2)
    # The code's losses are those at the driving speed (checked to round-off above). While slipping
    # the driving discs turn faster, and on each branch of Eq. 13 h grows with the speed, so they
    # lose more wherever both discs' outer rims are on the same branch (the inner rims stay below
    # Re = 2.4e5 here). Not at every step: across the branch jump h falls by 21 %, and while the
    # driven disc's outer rim is just below the transition and the driving disc's well above it
    # the slower disc convects more (here by up to 3 % of the step's loss, around 46 ms).
    hot = slipping & (at_driven > 0)
    r2, nu = float(driving.params.clutch.radius_outer_m), float(driving.params.thermal.air_viscosity_m2_s)
    same_branch = (w1 * r2**2 / nu >= 2.4e5) == (w2 * r2**2 / nu >= 2.4e5)
    assert (hot & same_branch).sum() > 20
    assert np.all(at_driving[hot & same_branch] > at_driven[hot & same_branch])
    # in the code's accumulated losses: more by the end of the slip, and in all
    first_locked = np.flatnonzero(locked)[0]
    assert _code_cumulative_loss(driving)[first_locked] > 1.01 * _code_cumulative_loss(driven)[first_locked]
    bound = 0.8 * tol_w / w2[locked].min() * at_driven[locked] + 16 * EPS * at_driven[locked]
    assert np.all(np.abs(at_driving[locked] - at_driven[locked]) <= bound)
    # and the code's accumulated loss grows after lock-up as the driven-speed losses do
    code_cum = _code_cumulative_loss(driving)
    first, last = np.flatnonzero(locked)[[0, -1]]
    after = code_cum[last + 1] - code_cum[first]
    assert after == pytest.approx(at_driven[first : last + 1].sum(), rel=0.8 * tol_w / w2[locked].min(), abs=2 * _balance_bound(driving))


def _numpy_march(run):
    """The field of every step by the finite-volume scheme of docs/MODEL.md §6, in NumPy, driven
    by the run's own friction work (history) and disc speed."""
    p = run.params
    d = _disc(p)
    t_amb = float(p.thermal.ambient_temperature_C)
    eta, n_pairs = float(p.thermal.heat_partition), float(p.clutch.n_pairs)
    g_r = d.lam * 2 * np.pi * (d.r[:-1] + d.dr / 2) / d.dr  # per unit cell height [W/(K·m)]
    g_z = d.lam * d.area / d.dz  # [W/K]
    share = d.face_integral / (2 * np.pi / 3 * (d.r2**3 - d.r1**3))  # Eq. 11's ∝ r over the face
    friction_power = np.diff(run.history("friction_work_J")) / DT
    speed = _disc_speed(run)
    h_in, h_out = _h_eq13(p, speed, d.r1), _h_eq13(p, speed, d.r2)
    t = np.full((NR, NZ), float(p.thermal.initial_temperature_C))
    out = [t]
    for n in range(N_STEPS):
        net = np.zeros_like(t)
        flow = g_r[:, None] * d.hz[None, :] * (t[1:] - t[:-1])
        net[:-1] += flow
        net[1:] -= flow
        flow = g_z[:, None] * (t[:, 1:] - t[:, :-1])
        net[:, :-1] += flow
        net[:, 1:] -= flow
        face = eta / n_pairs * friction_power[n] * share
        net[:, 0] += face
        net[:, -1] += face
        net[0] -= h_in[n] * 2 * np.pi * d.r1 * d.hz * (t[0] - t_amb)
        net[-1] -= h_out[n] * 2 * np.pi * d.r2 * d.hz * (t[-1] - t_amb)
        t = t + DT * net / d.cap
        out.append(t)
    return np.array(out)


@pytest.mark.parametrize("which", ["driven", "driving"])
def test_field_matches_an_independent_numpy_march(which, request):
    """The whole field at every step against the NumPy finite-volume march above (geometry from
    the grid spacing, Eq. 11 flux from the run's friction work, Eq. 13 at the chosen disc's
    speed).

    Tolerance: each step each side rounds the update T + Δt·(…) at |T| ≤ T_max (ε·T_max/2) and
    forms its terms in a handful of roundings relative to the much smaller increments: 4ε·T_max
    per step allowed. The heat of a step is read back as a difference of the accumulated
    friction work, off by ≤ ε·W_f from the code's: ≤ η/N·ε·W_f·max(share/C) per step. The step is
    far below its stable limit (monotone: a difference is never amplified), so both add
    linearly over the steps."""
    run = request.getfixturevalue(which)
    ours = _numpy_march(run)
    d = _disc(run.params)
    p = run.params
    w_f = run.history("friction_work_J")[-1]
    heat_err = float(p.thermal.heat_partition) / float(p.clutch.n_pairs) * EPS * w_f * np.max(d.face_integral / d.face_integral.sum() / d.cap[:, 0])
    tol = N_STEPS * (4 * EPS * run.fields.max() + heat_err)
    np.testing.assert_allclose(run.fields, ours, rtol=0, atol=tol)
    assert np.ptp(run.fields[-1]) > 10.0  # a field with structure, not a flat one


# -- 6. Gradients of the thermal metrics against finite differences and an exact form.


def _metrics_numpy(run, rows):
    """The gradient metrics of ``run`` in NumPy from its snapshots; the hard maxima at the
    fixed ``rows`` (dict key → saved row), where the base run's maxima are."""
    _, _, axial, radial = _lines(run)
    f = run.fields
    smooth, _ = _smooth_peak(f, CONFIG.peak_sharpness_per_K)
    return np.array(
        [
            smooth,
            f[rows["peak_temperature_C"]].max(),
            np.ptp(axial[rows["max_axial_delta_C"]]),
            _uniformity(axial[[rows["uniformity_axial_max"]]])[0],
            np.ptp(radial[rows["max_radial_delta_C"]]),
            _uniformity(radial[[rows["uniformity_radial_max"]]])[0],
            f[-1].max(),
        ]
    )


def _argmax_rows(run):
    """Saved rows of the base run's maxima, from the NumPy recomputation; each unique beyond
    round-off (the uniformity's tolerance of the saved-lines test, the largest there), so that the
    code's running peak picked the same row and its derivative is that row's."""
    _, _, axial, radial = _lines(run)
    f = run.fields.reshape(N_STEPS + 1, -1)
    tol = (NR + 4) * EPS * run.fields.max() / min(axial.mean(axis=1).min(), radial.mean(axis=1).min())
    return {
        "peak_temperature_C": _argmax_checked(f.max(axis=1), tol),
        "max_axial_delta_C": _argmax_checked(np.ptp(axial, axis=1), tol),
        "uniformity_axial_max": _argmax_checked(_uniformity(axial), tol),
        "max_radial_delta_C": _argmax_checked(np.ptp(radial, axis=1), tol),
        "uniformity_radial_max": _argmax_checked(_uniformity(radial), tol),
    }


# The derivatives are taken with respect to (clutch.mu_coulomb, thermal.conductivity_W_m_K,
# thermal.heat_partition): a friction parameter (through the driveline and the heat), a thermal
# one (through the conduction) and the heat partition (exact form below); all three are
# calibrated (calibration.PAPER_FREE).
_WRT = (("clutch", "mu_coulomb"), ("thermal", "conductivity_W_m_K"), ("thermal", "heat_partition"))


def _with(base, x):
    p = base
    for (sub, field), v in zip(_WRT, x, strict=True):
        p = _sub(p, sub, **{field: v})
    return p


@pytest.fixture(scope="module")
def jacobian(driven):
    """Reverse-mode derivatives (as the optimiser and the calibration take them) of every
    gradient metric, (len(GRADIENT_KEYS), 3)."""
    sim, base = driven.sim, driven.params

    def metrics(x):
        r = sim(PROFILE, _with(base, x))
        tm = r.thermal.metrics
        return jnp.stack([getattr(tm, k) for k in GRADIENT_KEYS[:-1]] + [r.thermal.history.peak_temperature_C[-1]])

    x0 = jnp.array([float(getattr(getattr(base, s), f)) for s, f in _WRT])
    return np.asarray(jax.jit(jax.jacrev(metrics))(x0))


def test_thermal_metric_values_are_the_numpy_ones_at_their_rows(driven):
    """The gradient metrics as the code reports them equal the NumPy ones at the argmax rows
    (so the finite differences below, taken on the NumPy side at those rows, differentiate the
    same quantities)."""
    run = driven
    tm = run.result.thermal.metrics
    code = np.array([float(getattr(tm, k)) for k in GRADIENT_KEYS[:-1]] + [run.lines("peak_temperature_C")[-1]])
    # Round-off as in test_line_metrics_and_peaks_recomputed_from_the_saved_lines, metric by metric:
    # the smooth peak's m·ε/β + 8ε·S, ε·T_max for a hottest node or a difference, the uniformity's bound.
    _, _, axial, radial = _lines(run)
    t_max = run.fields.max()
    smooth, m = _smooth_peak(run.fields, CONFIG.peak_sharpness_per_K)
    u_tol = (NR + 4) * EPS * t_max / min(axial.mean(axis=1).min(), radial.mean(axis=1).min())
    tol = np.array([m * EPS / CONFIG.peak_sharpness_per_K + 8 * EPS * smooth, EPS * t_max, EPS * t_max, u_tol, EPS * t_max, u_tol, EPS * t_max])
    _assert_within(code, _metrics_numpy(run, _argmax_rows(run)), tol, "metrics at their rows")


@pytest.mark.parametrize("which", [0, 1], ids=["mu_coulomb", "conductivity"])
def test_thermal_metric_gradients_match_finite_differences(which, driven, jacobian):
    """jax.jacrev of each metric against central differences of the NumPy metric of the saved
    data. A hard maximum's derivative is the derivative of its value at the row where it is
    reached (unique, checked above), so its difference is taken at that fixed row; the smooth
    peak is differenced as a whole.

    Step: h = 1e-5 of the parameter's value x. The error of a central difference is c·h²
    (truncation) plus ε_f/h (round-off in f). With f's relative noise ~ N_steps·ε (1.6e-13, one
    rounding per step accumulating) and f''' ~ f/x³ the balance is at h ~ (ε_f/|f'''|)^(1/3) ~
    5e-5 of x; 1e-5 also keeps the change of T_c (∝ μ) ten times below the lock-up clip's corner
    width (1e-4 of T_c), so the difference resolves the smooth corner instead of straddling it.

    Tolerance: the truncation of D(h) is estimated from D(2h) by Richardson: D(2h) − D(h) =
    3c·h², so |D(h) − f'| ≈ |D(2h) − D(h)|/3; we allow that twice (next-order terms) plus the
    round-off bound N_steps·ε·|f|_scale/h (|f|_scale = T_max for a temperature, T_max/mean for a
    uniformity coefficient, whose noise is the temperatures' over the mean). The tolerance must
    stay below 1e-3 of the derivative, so that an error of 0.1 % cannot pass; a dropped or
    misplaced cotangent removes or moves all of a line's contribution."""
    run = driven
    rows = _argmax_rows(run)
    x0 = np.array([float(getattr(getattr(run.params, s), f)) for s, f in _WRT])
    h = 1e-5 * x0[which]

    def f(step):
        x = x0.copy()
        x[which] += step
        return _metrics_numpy(_run_like(run, _with(run.params, x)), rows)

    fp, fm, fp2, fm2 = f(h), f(-h), f(2 * h), f(-2 * h)
    d1 = (fp - fm) / (2 * h)
    d2 = (fp2 - fm2) / (4 * h)
    _, _, axial, radial = _lines(run)
    mean_min = min(axial.mean(axis=1).min(), radial.mean(axis=1).min())
    scale = np.where(["uniformity" in k for k in GRADIENT_KEYS], run.fields.max() / mean_min, run.fields.max())
    tol = 2 * np.abs(d2 - d1) / 3 + N_STEPS * EPS * scale / h
    grad = jacobian[:, which]
    for key, g, fd, t in zip(GRADIENT_KEYS, grad, d1, tol, strict=True):
        assert t < 1e-3 * abs(fd), (key, t, fd)
        assert abs(g - fd) <= t, (key, g, fd, t)


def test_thermal_metric_gradients_in_the_heat_partition_are_exact(driven, jacobian):
    """With one-way coupling and T_amb = T0 the driveline does not see η and the field is
    T = T0 + η·θ with θ independent of η (the heat equation, its flux and its convection are
    linear; h depends on the speed only). So, with every maximum at its (η-independent) row:
    d(max − min)/dη = (max − min)/η, d(T_peak)/dη = (T_peak − T0)/η, and for U = std/mean,
    dU/dη = U·T0/(η·mean); the smooth peak's derivative is the softmax-weighted mean of
    (T − T0)/η over the face nodes and steps. Tolerance: the derivative is carried back
    through N steps, a handful of roundings each (16ε per step), linear in the worst case."""
    run = driven
    p = run.params
    t0 = float(p.thermal.initial_temperature_C)
    assert float(p.thermal.ambient_temperature_C) == t0 and p.thermal.coupling == "one-way"
    eta = float(p.thermal.heat_partition)
    rows = _argmax_rows(run)
    _, _, axial, radial = _lines(run)
    f = run.fields
    faces = np.concatenate([f[1:, :, 0], f[1:, :, -1]], axis=1).ravel()
    beta = CONFIG.peak_sharpness_per_K
    weights = np.exp(beta * (faces - faces.max()))
    weights /= weights.sum()
    u_axial = _uniformity(axial)[rows["uniformity_axial_max"]]
    u_radial = _uniformity(radial)[rows["uniformity_radial_max"]]
    exact = np.array(
        [
            np.sum(weights * (faces - t0)) / eta,
            (f[rows["peak_temperature_C"]].max() - t0) / eta,
            np.ptp(axial[rows["max_axial_delta_C"]]) / eta,
            u_axial * t0 / (eta * axial[rows["uniformity_axial_max"]].mean()),
            np.ptp(radial[rows["max_radial_delta_C"]]) / eta,
            u_radial * t0 / (eta * radial[rows["uniformity_radial_max"]].mean()),
            (f[-1].max() - t0) / eta,
        ]
    )
    np.testing.assert_allclose(jacobian[:, 2], exact, rtol=16 * N_STEPS * EPS)
