"""Calibration to measured targets with standard uncertainties (clutchjax.studies.calibration's
``fit_targets`` and its pieces): the free values and the cases' settings reach the model;
the compiled Jacobian and χ² gradient against central finite differences of the model;
noise-free targets recovered exactly; the synthetic-recovery coverage test (targets from a
known parameter set plus noise of known σ: the known values lie inside the reported 2σ
bounds in the large majority of draws, and χ² is about its degrees of freedom); and the
checkpoint of the Adam phase (resumed by the same fit, refused by another).

Everything that simulates is marked slow (run with ``pytest -m slow``). The slow tests share
one set of driveline-only cases (three loadings at three speeds; a driveline case skips the
thermal field) and three free parameters, compiled once per module."""

import dataclasses
import time
import types

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import clutchjax as cj
from clutchjax.studies.calibration import case_plans, compile_fit, fit_targets, model_values, with_free
from clutchjax.model.config import SimConfig
from clutchjax.studies.calibration import CONVERGENCE_CHI2, RESOLUTION_CHI2, levenberg_marquardt, predicted_decrease
from clutchjax.studies.targets import case_params, free_parameters, targets_from_dict

FREE = ["clutch.mu_coulomb", "clutch.inertia_driven_kg_m2", "fan.load_scale_Nm"]
TRUE = np.array([0.30, 0.10, 110.0])  # defaults: 0.2449, 0.0216, 92.1
# smooth metrics only: a peak metric is kinked, its derivative does not predict finite changes
SMOOTH = ("friction_work_J", "engagement_time_s", "load_work_J")
# (strategy, speed, whether it starts with a torque): a linear or exponential ramp starts
# from zero pressure, so its initial torque is 0 and cannot carry a relative σ
CASES = (("sigmoid", 6000, True), ("linear", 4500, False), ("exponential", 5000, False))
REL_SIGMA = 0.01


def targets_dict(values=None):
    """The targets file's contents for CASES (values: one per target, in order; placeholders
    of 1 otherwise), each with a 1 % σ."""
    values = iter(values) if values is not None else None
    cases = []
    for strategy, speed, torque in CASES:
        names = SMOOTH + (("initial_torque_Nm",) if torque else ())
        cases.append(
            {"strategy": strategy, "speed_rpm": speed, "targets": {n: {"value": float(next(values)) if values else 1.0, "rel_sigma": REL_SIGMA} for n in names}}
        )
    return {"case": cases}


# ------------------------------------------------------------------ fast: no simulation


def test_with_free_sets_only_the_free_values(params):
    free = free_parameters(FREE, params)
    moved = with_free(params, free, [0.3, 0.1, 110.0])
    assert float(moved.clutch.mu_coulomb) == 0.3 and float(moved.clutch.inertia_driven_kg_m2) == 0.1 and float(moved.fan.load_scale_Nm) == 110.0
    back = with_free(moved, free, [float(cj.get_param(params, p)) for p in FREE])
    assert back == params  # nothing else moved
    assert dataclasses.replace(moved.clutch, mu_coulomb=params.clutch.mu_coulomb, inertia_driven_kg_m2=params.clutch.inertia_driven_kg_m2) == params.clutch
    assert moved.engine == params.engine and moved.thermal == params.thermal


def test_case_params_apply_the_speed_and_overrides(params):
    data = targets_dict()
    data["case"][0]["params"] = {"clutch.pressure_max_Pa": 1.2e6, "engine.model": "ideal"}
    t, _ = targets_from_dict(data, params)
    free = free_parameters(FREE, params)
    p = case_params(with_free(params, free, TRUE), t.cases[0])
    assert float(p.engine.speed_rpm) == 6000.0 and float(p.clutch.pressure_max_Pa) == 1.2e6 and p.engine.model == "ideal"
    assert float(p.clutch.mu_coulomb) == 0.3  # the free values survive the case's settings
    q = case_params(params, t.cases[1])
    assert float(q.engine.speed_rpm) == 4500.0 and q.clutch == params.clutch and q.engine.model == params.engine.model


def test_synthetic_values_keep_the_targets_sigma(params):
    t, _ = targets_from_dict(targets_dict(np.arange(1.0, 11.0)), params)
    assert len(t.measured) == 10
    assert [m.sigma for m in t.measured] == pytest.approx(list(REL_SIGMA * np.arange(1.0, 11.0)), rel=1e-15)
    s = t.with_values(np.arange(1.0, 11.0) * 2)
    assert [m.value for m in s.measured] == list(np.arange(1.0, 11.0) * 2)
    assert [m.sigma for m in s.measured] == [m.sigma for m in t.measured]  # σ stays: only the data change
    assert s.cases == t.cases and s.names() == t.names()


def test_the_checkpoint_identity_holds_each_case_profile_family(params):
    """A linear and a quartic law of the same one number are different fits: a checkpoint
    of one is never resumed by the other (it was, when the identity held the numbers alone)."""
    from clutchjax.model.pressure import Linear, Quartic
    from clutchjax.studies.calibration import targets_identity

    t, _ = targets_from_dict(targets_dict(), params)
    free = free_parameters(FREE, params)
    values, sigmas = np.ones(len(t.measured)), np.full(len(t.measured), 0.01)

    def ident(profile):
        cases = (dataclasses.replace(t.cases[0], profile=profile),) + tuple(t.cases[1:])
        return targets_identity(free, 0.05, params, SimConfig(), dataclasses.replace(t, cases=cases), values, sigmas)

    assert ident(Linear(5.0e5)) == ident(Linear(5.0e5))
    assert ident(Linear(5.0e5)) != ident(Quartic(5.0e5))
    assert ident(Linear(5.0e5)) != ident(Linear(5.1e5))


def test_predicted_decrease_is_the_linear_least_squares_gain():
    """On a linear model r = A θ − b, the undamped Gauss–Newton step reaches the least-squares
    optimum: the predicted decrease is χ²(θ) − χ²(θ*) exactly, 0 at θ*, and a parameter held
    at a bound by the descent direction is left out."""
    rng = np.random.default_rng(3)
    a, b = rng.standard_normal((8, 3)), rng.standard_normal(8)
    lo, hi = np.full(3, -10.0), np.full(3, 10.0)
    best = np.linalg.lstsq(a, b, rcond=None)[0]
    theta = best + np.array([0.3, -0.2, 0.5])
    chi2 = lambda t: float(np.sum((a @ t - b) ** 2))  # noqa: E731
    assert predicted_decrease(a, a @ theta - b, theta, lo, hi) == pytest.approx(chi2(theta) - chi2(best), rel=1e-12)
    assert predicted_decrease(a, a @ best - b, best, lo, hi) < 1e-20
    # the first parameter at the bound that descent pushes it against: only the others move
    g = a.T @ (a @ theta - b)
    lo_held, hi_held = lo.copy(), hi.copy()
    (hi_held if g[0] < 0 else lo_held)[0] = theta[0]
    free_best = np.linalg.lstsq(a[:, 1:], b - a[:, 0] * theta[0], rcond=None)[0]
    expect = chi2(theta) - chi2(np.r_[theta[0], free_best])
    assert expect < chi2(theta) - chi2(best)
    assert predicted_decrease(a, a @ theta - b, theta, lo_held, hi_held) == pytest.approx(expect, rel=1e-10)


@pytest.mark.parametrize("kink,converges", [(0.05, True), (0.5, False)])
def test_a_fit_stalled_at_a_kink_converges_only_within_the_resolution(kink, converges):
    """Two residuals that want θ = 0 and θ = 1, the first with a kink of slope ±kink at the
    optimum θ = 1/2 (as a metric whose slope changes where lock-up crosses a time step): the
    Gauss-Newton step keeps predicting (kink/2)²/(J·J) ≈ 3e-4 (kink 0.05) that no step
    realises. Within RESOLUTION_CHI2 that is the model's resolution, and the fit says it
    converged there; a kink ten times larger (0.019 predicted, about 0.14 σ) is not."""
    free = [types.SimpleNamespace(lower=-2.0, upper=2.0)]

    k = 0.5 + 1e-4 * np.pi  # the kink, where no step lands exactly

    def jac_fn(theta, values, sigmas):
        t = float(theta[0])
        r = np.array([t + kink * abs(t - k), t - 1.0])
        return r, np.array([[1.0 + kink * (1.0 if t >= k else -1.0)], [1.0]])

    theta, r, jac, history, it, converged, why = levenberg_marquardt(np.array([1.7]), np.zeros(2), np.ones(2), free, jac_fn, 60, quiet)
    assert theta[0] == pytest.approx(0.5, abs=0.02) and float(r @ r) == pytest.approx(0.5, abs=1e-3)
    left = predicted_decrease(jac, r, theta, np.array([-2.0]), np.array([2.0]))
    assert left > CONVERGENCE_CHI2  # the strict test alone would never pass here
    assert converged is converges, why
    if converges:
        assert why.startswith("converged to the model's resolution") and it < 60, why
        assert left <= RESOLUTION_CHI2
    else:
        assert why.startswith("not converged") and left > RESOLUTION_CHI2, why


# ------------------------------------------------------------------ slow: the model


@pytest.fixture(scope="module")
def setup():
    """The true model values of CASES at TRUE, targets built on them, the free parameters
    (default bounds) and the compiled fit, shared by the module's slow tests."""
    base = cj.default_params()
    cfg = SimConfig(snapshot_times_s=())
    template, _ = targets_from_dict(targets_dict(), base)
    free = free_parameters(FREE, base)
    plans = case_plans(base, template, cfg)
    assert plans == (None, None, None)  # driveline-only: no thermal field
    model = jax.jit(lambda th: model_values(th, base, free, template, cfg, plans))
    v_true = np.asarray(model(jnp.asarray(TRUE)))
    assert np.all(np.abs(v_true) > 0) and np.all(np.isfinite(v_true))
    targets, _ = targets_from_dict(targets_dict(v_true), base)
    sigmas = np.array([m.sigma for m in targets.measured])
    compiled = compile_fit(base, free, targets, cfg)
    return types.SimpleNamespace(base=base, cfg=cfg, free=free, targets=targets, model=model, v_true=v_true, sigmas=sigmas, compiled=compiled)


def quiet(_):
    pass


# The model advances in steps of dt = 1e-4 s: when a parameter moves the lock across a step,
# a metric can jump (seen: ~1e-5 of its value near TRUE) and its slope changes by ~1e-4 of
# itself, far below any σ and invisible to the derivative of the smooth pieces, which is what
# the fit uses. A difference quotient across a jump is off by jump/(2h): tens of % at
# h = 1e-5·θ at TRUE; at h = 1e-3·θ it steps over many kinks but the curvature costs a few %.
# So: h = 1e-6·θ, centred at θ and at θ ± 3h (three disjoint intervals: a jump lies in one at
# most), the median of the three quotients entry by entry, and a tolerance of 2e-4 of each
# column's scale for the slope changes. A wrong derivative (a missing term, a sign, σ
# misapplied) is off by O(1).
FD_REL_STEP = 1e-6


def central_differences(f, x, rel=FD_REL_STEP):
    """∂f/∂x (rows: outputs, columns: x) by central differences robust to a jump (above)."""
    x = np.asarray(x, float)
    f0 = np.atleast_1d(np.asarray(f(x)))
    out = np.empty((3, f0.size, x.size))
    for j in range(x.size):
        h = rel * abs(x[j])
        for k, shift in enumerate((-3.0, 0.0, 3.0)):
            e = np.zeros_like(x)
            e[j] = h
            c = x + shift * e
            out[k, :, j] = (np.atleast_1d(np.asarray(f(c + e))) - np.atleast_1d(np.asarray(f(c - e)))) / (2 * h)
    return np.median(out, axis=0)


@pytest.mark.slow
@pytest.mark.parametrize("theta", [TRUE, np.array([0.28, 0.08, 100.0])], ids=["true", "off"])
def test_jacobian_matches_central_differences(setup, theta):
    """r and J = ∂r/∂θ from the compiled forward-mode Jacobian against the residuals and the
    central differences of the model, computed here (see FD_STEPS)."""
    s = setup
    values = s.v_true * (1 + 0.02 * np.cos(np.arange(s.v_true.size)))  # data the model does not reproduce
    r, jac = (np.asarray(x) for x in s.compiled[1](jnp.asarray(theta), jnp.asarray(values), jnp.asarray(s.sigmas)))
    m = np.asarray(s.model(jnp.asarray(theta)))
    np.testing.assert_allclose(r, (m - values) / s.sigmas, rtol=1e-10, atol=1e-10)
    fd = central_differences(lambda t: (np.asarray(s.model(jnp.asarray(t))) - values) / s.sigmas, theta)
    assert jac.shape == (10, 3)
    # each column against its own scale (the columns' units differ)
    scale = np.abs(fd).max(axis=0)
    assert np.all(scale > 0)
    np.testing.assert_allclose(jac / scale, fd / scale, rtol=0, atol=2e-4)
    # the initial torque is μ_C times the first step's pressure force (at full slip, the
    # Stribeck term is e^(−24) of it): linear in μ_C, blind to the inertia and the fan load;
    # with σ = 1 % of its value at TRUE, ∂r/∂μ_C = 1/(0.01·μ_C,true) whatever θ
    np.testing.assert_allclose(jac[3], [1 / (REL_SIGMA * TRUE[0]), 0.0, 0.0], rtol=1e-6, atol=1e-9)


@pytest.mark.slow
def test_chi2_gradient_matches_central_differences(setup):
    """χ²(u) and its reverse-mode gradient in the unconstrained variables u
    (θ = lower + (upper − lower)·sigmoid(u)) against χ² computed here from the model and
    its central differences in u."""
    s = setup
    lo = np.array([f.lower for f in s.free])
    hi = np.array([f.upper for f in s.free])
    theta = np.array([0.27, 0.06, 95.0])
    u = np.log((theta - lo) / (hi - theta))  # logit of the fraction of the box

    def chi2(uu):
        th = lo + (hi - lo) / (1 + np.exp(-uu))
        return float(np.sum(((np.asarray(s.model(jnp.asarray(th))) - s.v_true) / s.sigmas) ** 2))

    loss, grad = s.compiled[0](jnp.asarray(u), jnp.asarray(s.v_true), jnp.asarray(s.sigmas))
    assert float(loss) == pytest.approx(chi2(u), rel=1e-9)
    assert float(loss) > 10  # far from the optimum: a gradient worth checking
    fd = central_differences(chi2, u)[0]
    np.testing.assert_allclose(np.asarray(grad), fd, rtol=1e-4, atol=1e-6 * np.abs(fd).max())


@pytest.mark.slow
def test_noise_free_targets_are_recovered(setup):
    s = setup
    fit = fit_targets(s.targets, s.free, s.base, s.cfg, steps=5, lm_iterations=30, log=quiet, compiled=s.compiled)
    np.testing.assert_allclose(fit.posterior.mean, TRUE, rtol=1e-4)
    assert fit.analysis["chi2"] < 1e-6  # the model reproduces its own numbers
    # and says it reached the optimum, each parameter well within 0.1 of its reported σ of the truth
    assert fit.converged and fit.convergence.startswith("converged: a Gauss-Newton step would lower chi2 by"), fit.convergence
    assert np.all(np.abs(np.asarray(fit.posterior.mean) - TRUE) < 0.1 * np.asarray(fit.analysis["std"]))
    # the same fit stopped before its optimum says so (the LM loop had stopped on an absolute
    # decrease of chi2, which precise data make small long before the optimum)
    early = fit_targets(s.targets, s.free, s.base, s.cfg, steps=0, lm_iterations=1, log=quiet, compiled=s.compiled)
    assert not early.converged and early.report()["converged"] is False
    assert early.convergence.startswith("not converged: 1 Levenberg-Marquardt iterations run"), early.convergence
    assert fit.analysis["identifiable"] and fit.analysis["dof"] == 10 - 3
    for i, path in enumerate(FREE):
        assert float(cj.get_param(fit.params, path)) == pytest.approx(TRUE[i], rel=1e-4)
    rep = fit.report()
    assert set(rep["free"]) == set(FREE) and all(abs(row["normalised_residual"]) < 1e-3 for row in rep["residuals"])
    # the reported σ are those of the Fisher information J^T J at the optimum (J here: our own central differences)
    fd = central_differences(lambda t: np.asarray(s.model(jnp.asarray(t))) / s.sigmas, TRUE)
    std = np.sqrt(np.diag(np.linalg.inv(fd.T @ fd)))
    np.testing.assert_allclose([rep["free"][p]["std"] for p in FREE], std, rtol=1e-3)


@pytest.mark.slow
def test_synthetic_recovery_coverage(setup):
    """The issue's acceptance test: targets generated from a known, non-default parameter set
    (TRUE) with Gaussian noise of known σ (1 %), calibrated from the defaults; the known
    values must fall within their reported 2σ bounds in the large majority of draws.

    For Gaussian noise and a model linear in θ over the posterior's width (about 1–5 % of
    each value here), the least-squares estimate is Gaussian about TRUE with exactly the
    Laplace covariance, so each parameter is inside ±2σ with probability 95.4 %. 100 draws ×
    3 parameters = 300 pairs; the binomial standard error of the fraction is 1.2 % (more, as
    the three parameters of one draw are correlated), so we ask for 95 % ± 4 %: a reported σ
    too small by a factor 1.25 (coverage ~89 %) or too large by 1.4 (99.5 %) fails it. And
    χ² at the optimum is χ²-distributed with dof = 10 − 3 = 7 degrees of freedom: its mean
    over 100 draws is 7 ± 0.37 (√(2·7/100)), so a band of [5.7, 8.3] is ±3.5 standard
    errors; an optimiser stuck short of the optimum (χ² too large) or σ misused by a factor
    of 1.2 (χ² ×1.44 or ÷1.44) fails it. Each fit is Levenberg–Marquardt alone, from the defaults."""
    s = setup
    rng = np.random.default_rng(20240611)
    n_draws = 100
    t0 = time.perf_counter()
    # the linear model's estimate, from our own Jacobian at TRUE: θ_lin = θ + (JᵀJ)⁻¹Jᵀε
    jac = central_differences(lambda t: np.asarray(s.model(jnp.asarray(t))) / s.sigmas, TRUE)
    gain = np.linalg.solve(jac.T @ jac, jac.T)
    inside, chi2, rel_err, off_linear = [], [], [], []
    for _ in range(n_draws):
        eps = rng.standard_normal(s.v_true.size)
        # Levenberg-Marquardt from the defaults, no Adam steps: it converges from there
        # (benchmarks/calibration_convergence.py), and the reverse-mode Adam steps had been
        # two thirds of each fit's time
        fit = fit_targets(s.targets.with_values(s.v_true + s.sigmas * eps), s.free, s.base, s.cfg, steps=0, lm_iterations=30, log=quiet, compiled=s.compiled)
        assert fit.converged, fit.convergence
        est, std = np.asarray(fit.posterior.mean), np.asarray(fit.analysis["std"])
        assert np.all(np.isfinite(std)) and fit.analysis["identifiable"] and not fit.analysis["at_bound"].any()
        inside.append(np.abs(est - TRUE) <= 2 * std)
        chi2.append(fit.analysis["chi2"])
        rel_err.append((est - TRUE) / std)
        off_linear.append((est - (TRUE + gain @ eps)) / std)
    elapsed = time.perf_counter() - t0
    coverage = float(np.mean(inside))
    z = np.array(rel_err)
    print(f"\ncoverage {coverage:.3f} of {z.size} (draw, parameter) pairs within 2σ; mean chi2 {np.mean(chi2):.2f} (dof 7); {elapsed:.0f} s for {n_draws} fits")
    print(f"normalised errors (θ̂ − θ)/σ: mean {z.mean(axis=0)}, std {z.std(axis=0, ddof=1)}; largest |θ̂ − θ_lin|/σ {np.abs(off_linear).max():.3f}")
    assert 0.91 <= coverage <= 0.99, (coverage, z)
    assert 5.7 <= float(np.mean(chi2)) <= 8.3, chi2
    # the normalised errors have unit spread (σ neither under- nor over-reported): the sample
    # std of 100 standard normals is 1 ± 0.071, so (0.75, 1.3) is > 3.5 standard errors either side
    assert np.all((0.75 < z.std(axis=0, ddof=1)) & (z.std(axis=0, ddof=1) < 1.3)), z
    # each fit found the least-squares optimum: it is the linear model's estimate up to the
    # model's curvature over the posterior's width (1–5 % of each value: a few % of σ; seen
    # 0.074 σ), where a fit stopped short would be off by a sizeable fraction of σ
    assert np.abs(off_linear).max() < 0.1, off_linear


@pytest.mark.slow
def test_checkpoint_resume_and_refusal(setup, tmp_path):
    s = setup
    kw = dict(lm_iterations=0, checkpoint_every=3, compiled=s.compiled)  # lm 0: the Adam phase alone decides the result
    logs = []
    first = fit_targets(s.targets, s.free, s.base, s.cfg, steps=6, out=tmp_path, log=logs.append, **kw)
    assert (tmp_path / "checkpoint.npz").is_file() and first.adam_steps == 6
    assert not any("resuming" in line for line in logs)
    # the same fit again: resumes from the finished checkpoint (step 6) and runs no step
    logs = []
    again = fit_targets(s.targets, s.free, s.base, s.cfg, steps=6, out=tmp_path, log=logs.append, **kw)
    assert any("resuming" in line and "at step 6" in line for line in logs), logs
    assert not any(line.startswith("step ") for line in logs)
    np.testing.assert_array_equal(again.posterior.mean, first.posterior.mean)
    assert again.history == first.history
    # interrupted at step 3, then continued to 6: the same iterates as the uninterrupted run
    part = tmp_path / "part"
    fit_targets(s.targets, s.free, s.base, s.cfg, steps=3, out=part, log=quiet, **kw)
    logs = []
    resumed = fit_targets(s.targets, s.free, s.base, s.cfg, steps=6, out=part, log=logs.append, **kw)
    assert any("resuming" in line and "at step 3" in line for line in logs), logs
    assert sum(line.startswith("step ") for line in logs) == 3
    np.testing.assert_allclose(resumed.posterior.mean, first.posterior.mean, rtol=1e-12)
    np.testing.assert_allclose(resumed.history, first.history, rtol=1e-12)
    # other measured values: the checkpoint belongs to another calibration, so the fit starts afresh
    other = s.targets.with_values(s.v_true * 1.01)
    logs = []
    fresh = fit_targets(other, s.free, s.base, s.cfg, steps=6, out=tmp_path, log=logs.append, **kw)
    assert any("belongs to another calibration" in line and "starting afresh" in line for line in logs), logs
    assert not any("resuming" in line for line in logs)
    assert sum(line.startswith("step ") for line in logs) == 6 and fresh.adam_steps == 6
    assert fresh.history[0] != first.history[0]  # χ² of other data at the same start
    # restart: ignores a checkpoint of this very fit
    logs = []
    fit_targets(other, s.free, s.base, s.cfg, steps=6, out=tmp_path, restart=True, log=logs.append, **kw)
    assert not any("resuming" in line for line in logs) and sum(line.startswith("step ") for line in logs) == 6


PEAK_FREE = ["clutch.mu_static", "clutch.mu_coulomb", "fan.load_scale_Nm"]
PEAK_TRUE = np.array([0.33, 0.26, 100.0])  # defaults: 0.3, 0.2449, 92.1
PEAK_METRICS = ("engagement_time_s", "friction_work_J", "peak_torque_Nm")


@pytest.mark.slow
def test_exact_targets_with_the_peak_torque_are_recovered():
    """The peak torque sits on the last sliding step, so as sampled it jumps by a step's
    torque rise (0.08 % of it) whenever lock-up crosses a step; the fit compares it with its
    continuous form, and so reaches the optimum: exact targets (two cases, three free
    parameters, the engagement time, friction work and peak torque of each, σ 0.5 %) from a
    non-default set, fitted from the defaults, give χ² < 1e-4 with every parameter within
    0.1 reported σ, and the fit says it converged (it stopped short with χ² ≈ 0.05 and
    μ_C 0.16 σ off when the residual used the sampled peak). The Jacobian the Laplace
    covariance uses is checked, target by target, against central differences of the
    metrics as ``simulate`` reports them (the peak torque's continuous form among them), and
    its peak-torque rows' μ_s column against the slope of the sampled peak itself over a
    range wide enough to average its jumps."""
    base, cfg = cj.default_params(), SimConfig(snapshot_times_s=())
    free = free_parameters(PEAK_FREE, base)

    def table(values=None):
        it = iter(values) if values is not None else None
        cases = [{"strategy": s, "speed_rpm": v, "targets": {m: {"value": float(next(it)) if it else 1.0, "rel_sigma": 0.005} for m in PEAK_METRICS}} for s, v in (("sigmoid", 6000), ("linear", 4500))]
        return {"case": cases}

    template, _ = targets_from_dict(table(), base)
    plans = case_plans(base, template, cfg)
    model = jax.jit(lambda th: model_values(th, base, free, template, cfg, plans))
    exact = np.asarray(model(jnp.asarray(PEAK_TRUE)))
    targets, _ = targets_from_dict(table(exact), base)
    fit = fit_targets(targets, free, base, cfg, steps=20, lm_iterations=30, log=quiet)
    assert fit.converged, fit.convergence
    assert fit.analysis["chi2"] < 1e-4
    std = np.asarray(fit.analysis["std"])
    assert np.all(np.abs(np.asarray(fit.posterior.mean) - PEAK_TRUE) < 0.1 * std), (fit.posterior.mean, std)

    # the Jacobian, per target, against the metrics as reported by simulate
    sigmas = np.array([m.sigma for m in targets.measured])
    compiled = compile_fit(base, free, targets, cfg)
    _, jac = (np.asarray(x) for x in compiled[1](jnp.asarray(PEAK_TRUE), jnp.asarray(exact), jnp.asarray(sigmas)))

    def reported(theta, names):
        p = with_free(base, free, jnp.asarray(theta))
        out = []
        for case in targets.cases:
            m = cj.simulate(case_params(p, case), case.profile, dataclasses.replace(cfg, thermal=False)).metrics
            out += [float(getattr(m, name)) for name in names]
        return np.array(out) / sigmas

    names_sampled = ("engagement_time_s", "friction_work_J", "peak_torque_Nm")
    # the model values are the metrics simulate reports, the peak torque in its continuous form
    names = ("engagement_time_s", "friction_work_J", "peak_torque_continuous_Nm")
    np.testing.assert_allclose(reported(PEAK_TRUE, names) * sigmas, exact, rtol=1e-12)
    fd = central_differences(lambda th: reported(th, names), PEAK_TRUE)
    scale = np.abs(fd).max(axis=0)
    # μ_s moves the lock-up across steps faster than the module's parameters do (seen: the
    # lock-up time's slope differs by 4.7e-4 of the column's scale); a wrong term is O(1)
    np.testing.assert_allclose(jac / scale, fd / scale, rtol=0, atol=1e-3)
    # per target as well: the peak torques' rows against their own scale
    rows = [i for i, m in enumerate(targets.measured) if m.metric == "peak_torque_Nm"]
    np.testing.assert_allclose(jac[rows], fd[rows], rtol=0, atol=1e-3 * np.abs(fd[rows]).max())
    # and the sampled peak as reported: its slope in μ_s (the peak is μ_s·P·factor at lock-up)
    # by a straight line through ±5 % of μ_s, which averages its jumps of one step's rise
    # (0.8 N·m against the 100 N·m it moves over the range: a slope off by up to ~1 %)
    mu = PEAK_TRUE[0] * np.linspace(0.95, 1.05, 11)
    sampled = np.array([reported(np.array([m_, *PEAK_TRUE[1:]]), names_sampled)[rows] for m_ in mu])
    slopes = np.polyfit(mu, sampled, 1)[0]
    np.testing.assert_allclose(jac[rows, 0], slopes, rtol=0.03)
