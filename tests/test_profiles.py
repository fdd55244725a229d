"""Optimisation profile families, profile files and the differentiable objectives."""

import json
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import clutchjax as cj

P_MAX = 1e6


def _random(k, seed=0, lo=-0.2, hi=1.2):
    """Values partly outside the box [0, 1], to check the clipping too."""
    return np.random.default_rng(seed).uniform(lo, hi, k)


# ---- families ---------------------------------------------------------------------------


@pytest.mark.parametrize("seed", range(5))
def test_monotone_is_non_decreasing_and_bounded_for_any_increments(seed):
    prof = cj.Monotone(_random(12, seed, -0.1, 0.3), 1.2)
    t = np.linspace(0, 3, 3001)
    p = np.asarray(cj.pressure_Pa(prof, t, P_MAX))
    assert p[0] == 0.0
    assert np.all(np.diff(p) >= 0)
    assert np.all((p >= 0) & (p <= P_MAX))
    assert np.all(p[t >= 1.2] == p[-1])  # held after the last knot


def test_monotone_equal_increments_are_a_linear_ramp():
    prof = cj.Monotone(np.full(8, 1 / 8), 1.6)
    t = np.linspace(0, 1.6, 17)
    np.testing.assert_allclose(np.asarray(prof.unclipped_Pa(t, P_MAX)), P_MAX * t / 1.6, rtol=1e-12, atol=1e-6)


@pytest.mark.parametrize("seed", range(3))
def test_monotone_rate_limit_holds_by_construction(seed):
    rate = 2e6
    prof = cj.Monotone(_random(10, seed, 0.0, 1.0), 1.0, rate_limit_Pa_s=rate)
    t = np.linspace(0, 1.5, 15001)
    slope = np.diff(np.asarray(prof.unclipped_Pa(t, P_MAX))) / np.diff(t)
    assert slope.max() <= rate * (1 + 1e-9)
    assert float(prof.max_rate_Pa_s(P_MAX)) == pytest.approx(slope.max(), rel=1e-6)
    assert prof.bounds(P_MAX) == (0.0, pytest.approx(rate * 0.1 / P_MAX))


@pytest.mark.parametrize("name", ["linear", "sigmoid", "exponential"])
def test_monotone_from_profile_passes_through_the_knots(name):
    prof = cj.Monotone.from_profile(name, P_MAX, 16, 1.6)
    times, values = prof.knots(P_MAX, np)
    target = np.maximum.accumulate(np.clip(np.asarray(cj.strategy(name).unclipped_Pa(times, P_MAX, np)), 0, P_MAX))
    np.testing.assert_allclose(values[1:], target[1:], rtol=1e-12)


@pytest.mark.parametrize("seed", range(5))
def test_bernstein_stays_inside_the_pressure_range_and_under_its_rate_bound(seed):
    prof = cj.Bernstein(_random(9, seed), 1.3)
    t = np.linspace(0, 3, 30001)
    p = np.asarray(prof.unclipped_Pa(t, P_MAX))
    assert np.all((p >= 0) & (p <= P_MAX))
    slope = np.abs(np.diff(p) / np.diff(t))
    bound = float(prof.max_rate_Pa_s(P_MAX))
    assert slope.max() <= bound * (1 + 1e-9)
    assert slope.max() > 0.1 * bound  # the bound is not vacuous
    assert np.all(p[t >= 1.3] == pytest.approx(p[-1]))


def test_bernstein_constant_coefficients_give_a_constant():
    prof = cj.Bernstein(np.full(6, 0.4), 1.0)
    np.testing.assert_allclose(np.asarray(prof.unclipped_Pa(np.linspace(0, 2, 11), P_MAX)), 0.4 * P_MAX, rtol=1e-12)


def test_bernstein_from_profile_fits_the_exponential_strategy():
    prof = cj.Bernstein.from_profile("exponential", P_MAX, 16, 1.0)
    t = np.linspace(0, 1.0, 101)
    err = np.abs(np.asarray(prof.unclipped_Pa(t, P_MAX)) - np.asarray(cj.strategy("exponential").unclipped_Pa(t, P_MAX))) / P_MAX
    assert err.max() < 0.01
    lo, hi = prof.bounds(P_MAX)
    assert np.all((np.asarray(prof.coefficients) >= lo) & (np.asarray(prof.coefficients) <= hi))


def test_family_validation_names_the_field():
    with pytest.raises(cj.ParameterError, match="Monotone.increments must be finite"):
        cj.Monotone(np.array([0.1, np.nan]))
    with pytest.raises(cj.ParameterError, match="Bernstein.t_span_s"):
        cj.Bernstein(np.zeros(4), -1.0)
    with pytest.raises(cj.ParameterError, match="rate_limit_Pa_s"):
        cj.Monotone(np.zeros(4), 1.0, rate_limit_Pa_s=0.0)
    with pytest.raises(cj.ParameterError, match="1-D array"):
        cj.Bernstein(np.zeros(0))


def test_families_are_pytrees_that_vmap():
    coefs = jnp.asarray(np.stack([_random(6, s) for s in range(3)]))
    spans = jnp.array([1.0, 1.2, 1.4])
    batched = jax.vmap(lambda b, sp: cj.pressure_Pa(cj.Bernstein(b, sp), 0.5, P_MAX))(coefs, spans)
    single = [float(cj.pressure_Pa(cj.Bernstein(coefs[i], spans[i]), 0.5, P_MAX)) for i in range(3)]
    np.testing.assert_allclose(np.asarray(batched), single, rtol=1e-12)


# ---- profile files ----------------------------------------------------------------------


@pytest.mark.parametrize(
    "prof",
    [
        cj.Monotone(np.array([0.1, 0.3, 0.2]), 1.1),
        cj.Monotone(np.array([0.1, 0.3, 2.0]), 1.1, rate_limit_Pa_s=3e6),
        cj.Bernstein(np.array([0.0, 0.2, 1.0, 0.7]), 0.9),
        cj.Tabulated(np.array([0.0, 0.5, 1.0]), np.array([0.0, 4e5, 1e6])),
        cj.Sigmoid(9.0, 0.45),
        cj.Linear(),
        cj.Exponential(5.0),
        cj.Quartic(),
    ],
    ids=lambda p: type(p).__name__,
)
def test_profile_file_round_trip(tmp_path, prof):
    path = cj.save_profile(prof, tmp_path / "p.json", P_MAX, note="test")
    back = cj.load_profile(path)
    assert type(back) is type(prof)
    t = np.linspace(0, 2, 41)
    np.testing.assert_allclose(np.asarray(cj.pressure_Pa(back, t, P_MAX)), np.asarray(cj.pressure_Pa(prof, t, P_MAX)), rtol=1e-14)
    data = json.loads(path.read_text())
    assert data["format"] == "clutchjax-profile/1" and len(data["samples"]["time_s"]) == len(data["samples"]["pressure_Pa"])


@pytest.mark.parametrize(
    "content, message",
    [
        ("{not json", "is malformed"),
        ("[1, 2]", "must hold a JSON object"),
        ('{"family": "cubic"}', "'family' = 'cubic' must be one of"),
        ('{"family": "bernstein", "t_span_s": 1.0}', "needs the key 'coefficients'"),
        ('{"family": "bernstein", "coefficients": [1, "a"], "t_span_s": 1.0}', "'coefficients' must be a non-empty list of numbers"),
        ('{"family": "bernstein", "coefficients": [1, 0.5], "t_span_s": "long"}', "'t_span_s' = 'long' must be a number"),
        ('{"family": "bernstein", "coefficients": [1, 0.5], "t_span_s": -2}', "t_span_s"),
        ('{"family": "monotone", "increments": [0.1], "t_span_s": 1, "rate_limit_Pa_s": -1}', "rate_limit_Pa_s"),
        ('{"family": "tabulated", "times_s": [0, 1, 0.5], "pressures_Pa": [0, 1, 2]}', "strictly increasing"),
        ('{"family": "sigmoid", "rate_per_s": 1e999, "midpoint_s": 0.5}', "must be finite"),
    ],
)
def test_bad_profile_files_are_clear_errors(tmp_path, content, message):
    path = tmp_path / "bad.json"
    path.write_text(content)
    with pytest.raises(cj.ParameterError, match=message):
        cj.load_profile(path)


def test_missing_profile_file_is_a_clear_error(tmp_path):
    with pytest.raises(cj.ParameterError, match="does not exist"):
        cj.load_profile(tmp_path / "none.json")


# ---- objectives --------------------------------------------------------------------------


def _small(**kw):
    base = dict(n_radial=11, n_axial=21, t_end_s=1.5, save_dt_s=1e-2, snapshot_times_s=())
    base.update(kw)
    return cj.SimConfig(**base)


@pytest.mark.slow
def test_smooth_peak_jerk_bounds_and_converges_to_the_peak(params):
    gaps = []
    for beta in (1e-3, 1e-2, 1e-1):
        m = cj.simulate(params, "sigmoid", cj.SimConfig(thermal=False, t_end_s=1.5, jerk_sharpness_s3_rad=beta)).metrics
        gap = float(m.peak_jerk_smooth_rad_s3) - float(m.peak_jerk_rad_s3)
        assert -1e-9 * float(m.peak_jerk_rad_s3) <= gap <= math.log(15000) / beta
        gaps.append(gap)
    assert gaps[0] > gaps[1] > gaps[2] >= 0
    assert gaps[1] < 1e-3 * float(m.peak_jerk_rad_s3)  # the default sharpness: within 0.1 %


def test_objectives_of_a_run(params):
    cfg = _small()
    plan = cj.thermal_plan(params, cfg)
    prof = cj.strategy("sigmoid")
    res = cj.rollout(params, prof, cfg, plan)
    obj = cj.objectives(res, params, prof, cfg)
    assert float(obj.friction_work_J) == float(res.metrics.friction_work_J)
    assert float(obj.engagement_time_s) == float(res.metrics.engagement_time_s)
    assert float(obj.peak_temperature_C) == float(res.thermal.metrics.peak_temperature_smooth_C)
    assert float(obj.max_rate_Pa_s) == 0.0  # a strategy does not state its rate
    np.testing.assert_allclose(np.asarray(obj.main()), [float(obj.friction_work_J), float(obj.peak_jerk_rad_s3), float(obj.peak_temperature_C)])


def test_the_engagement_time_objective_of_a_run_that_does_not_lock(params):
    """Not locked by t_end: the objective is t_end·(1 + |final slip|/ω_in) (docs/OPTIMIZATION.md),
    later than t_end by the share of the input speed still to be taken up."""
    cfg = cj.SimConfig(thermal=False, t_end_s=0.3)
    prof = cj.strategy("sigmoid")
    res = cj.rollout(params, prof, cfg)
    assert not bool(res.metrics.locked)
    slip = abs(float(res.metrics.final_slip_rad_s))
    assert slip > 0.5 * 6000 * math.pi / 30  # the slip still large at 0.3 s
    obj = cj.objectives(res, params, prof, cfg)
    assert float(obj.engagement_time_s) == pytest.approx(0.3 * (1 + slip / (6000 * math.pi / 30)), rel=1e-15)


@pytest.mark.slow
def test_engagement_time_continues_past_t_end_when_not_locked(params):
    cfg = _small(thermal=False, t_end_s=0.8)
    prof = cj.strategy("sigmoid")  # locks at 1.11 s
    res = cj.rollout(params, prof, cfg)
    assert not bool(res.metrics.locked)
    obj = cj.objectives(res, params, prof, cfg)
    slip = abs(float(res.metrics.final_slip_rad_s))
    assert float(obj.engagement_time_s) == pytest.approx(0.8 * (1 + slip / (6000 * math.pi / 30)))
    g = jax.grad(lambda mid: cj.objectives(cj.rollout(params, cj.Sigmoid(10.0, mid), cfg), params, None, cfg).engagement_time_s)(0.5)
    assert float(g) > 0  # a later rise locks later


def test_penalty_is_zero_when_feasible_and_grows_with_the_violation():
    obj = cj.Objectives(1.0, 1.0, 100.0, 1.0, 900.0, 1e6)
    assert float(cj.penalty(obj, cj.Constraints())) == 0.0
    assert float(cj.penalty(obj, cj.Constraints(deadline_s=1.01, temperature_limit_C=101, torque_cap_Nm=901, rate_limit_Pa_s=2e6))) == 0.0
    late = [float(cj.penalty(obj, cj.Constraints(deadline_s=d))) for d in (0.99, 0.98)]
    assert late == pytest.approx([1.0, 4.0])  # ((1 − d)/10 ms)²
    assert float(cj.penalty(obj, cj.Constraints(temperature_limit_C=98.0))) == pytest.approx(4.0)
    assert float(cj.penalty(obj, cj.Constraints(torque_cap_Nm=880.0))) == pytest.approx(4.0)
    assert float(cj.penalty(obj, cj.Constraints(rate_limit_Pa_s=9.9e5))) == pytest.approx(1.0)


def test_chebyshev_is_negative_exactly_when_every_objective_is_better():
    ref = jnp.array([100.0, 10.0, 50.0])
    w = jnp.ones(3)

    def cheb(values):
        return float(cj.chebyshev(cj.Objectives(*values, 0.0, 0.0, 0.0), w, ref))

    assert cheb((99.0, 9.9, 49.0)) < 0
    assert cheb((99.0, 10.1, 40.0)) > 0
    assert cheb((100.0, 10.0, 50.0)) == pytest.approx(math.log(3) / 200.0)
    ws = float(cj.weighted_sum(cj.Objectives(50.0, 5.0, 25.0, 0.0, 0.0, 0.0), jnp.array([1.0, 2.0, 3.0]), ref))
    assert ws == pytest.approx(3.0)


# ---- gradients through the coupled scan --------------------------------------------------


def _objective_fn(params, cfg, key):
    plan = cj.thermal_plan(params, cfg)
    base = cj.Bernstein.from_profile("sigmoid", P_MAX, 8, 1.4)

    def f(x):
        theta = jnp.asarray(base.coefficients).at[2].add(x)  # 0.046: inside its box [0, 1]
        prof = cj.Bernstein(theta, 1.4)
        return getattr(cj.objectives(cj.rollout(params, prof, cfg, plan), params, prof, cfg), key)

    return f


# W_f's gradient against central differences is checked in the default suite by tests/test_transforms.py
# (this case, 43 s, only repeated it); the peak temperature's is checked here
@pytest.mark.slow
@pytest.mark.parametrize("key", ["peak_temperature_C"])
def test_gradient_matches_central_differences_smooth_case(params, key):
    """A smooth case: the coupled run ends (0.9 s) before lock-up, so no step-to-step kink
    of the lock-up enters; W_f (an integral) and the smooth peak temperature with respect to
    a Bernstein coefficient inside its box agree with central differences to 1e-4 (the
    issue's bound; measured 2e-10 and 4e-10 at h = 1e-5)."""
    f = _objective_fn(params, _small(t_end_s=0.9), key)
    g = float(jax.grad(f)(0.0))
    h = 1e-5
    fd = float((f(h) - f(-h)) / (2 * h))
    assert g != 0 and np.isfinite(g)
    assert g == pytest.approx(fd, rel=1e-4)


@pytest.mark.parametrize(
    "key, coarse_h, coarse_rel",
    [
        pytest.param("friction_work_J", 1e-2, 1e-3, marks=pytest.mark.slow),
        pytest.param("engagement_time_s", 1e-2, 1e-3, marks=pytest.mark.slow),  # 25 s
        ("peak_jerk_rad_s3", None, None),
    ],
)
def test_gradient_near_lock_up(params, key, coarse_h, coarse_rel):
    """Through lock-up (1.5 s). W_f and the lock-up time (interpolated within its step) are
    smooth across the steps but for small kinks where lock-up moves from one step to the
    next: AD agrees with central differences to 1e-4 at h = 1e-5 (measured 8e-9 and 1e-7)
    and to 1e-3 even at h = 1e-2 (2e-5 and 1e-4). The peak jerk bends sharply at those
    kinks: AD agrees to 1e-4 only for a difference step inside one piece (h = 1e-5: 2e-5),
    while wider secants do not (h = 1e-4: −0.3 %; h = 1e-3: −121 %, the opposite sign).
    Its gradient is local; the optimiser's small steps respect that. (Driveline only: with
    the one-way coupling these do not depend on the thermal field.)"""
    f = _objective_fn(params, _small(thermal=False), key)
    g = float(jax.grad(f)(0.0))
    h = 1e-5
    fd = float((f(h) - f(-h)) / (2 * h))
    assert g != 0 and np.isfinite(g)
    assert g == pytest.approx(fd, rel=1e-4)
    if coarse_h is not None:
        assert g == pytest.approx(float((f(coarse_h) - f(-coarse_h)) / (2 * coarse_h)), rel=coarse_rel)


@pytest.mark.slow
def test_checkpointed_gradient_equals_the_plain_one(params):
    cfg = _small(t_end_s=0.5, save_dt_s=1e-3)
    plan = cj.thermal_plan(params, cfg)
    base = jnp.asarray(cj.Bernstein.from_profile("sigmoid", P_MAX, 6, 1.2).coefficients)

    def f(theta, remat):
        res = cj.rollout(params, cj.Bernstein(theta, 1.2), cfg, plan, remat)
        return res.metrics.friction_work_J / 1e5 + res.thermal.metrics.peak_temperature_smooth_C / 100

    g0 = np.asarray(jax.grad(f)(base, False))
    g1 = np.asarray(jax.grad(f)(base, True))
    np.testing.assert_allclose(g1, g0, rtol=1e-10)


@pytest.mark.slow  # 28 s: the default suite has no room (docs/TESTING.md)
def test_gradients_stay_finite_when_the_pressure_starts_at_zero(params):
    """A profile that applies no pressure for a while leaves the disc exactly uniform; the
    uniformity coefficient's sqrt must not turn the gradient into NaN there (found by the
    optimiser: Bernstein coefficients projected onto 0)."""
    cfg = _small(t_end_s=0.6)
    plan = cj.thermal_plan(params, cfg)
    b = jnp.array([0.0, 0.0, 0.0, 0.02, 0.5, 1.0, 1.0])

    def f(b):
        res = cj.rollout(params, cj.Bernstein(b, 1.0), cfg, plan)
        return res.thermal.metrics.uniformity_axial_max + res.thermal.metrics.peak_temperature_smooth_C + res.metrics.friction_work_J / 1e5

    g = np.asarray(jax.grad(f)(b))
    assert np.all(np.isfinite(g)) and np.any(g != 0)
