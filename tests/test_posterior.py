"""The Laplace posterior and identifiability analysis (clutchjax.studies.posterior) on models whose
answers are known in closed form: a linear model r = (Aθ − y)/σ, for which the Gauss–Newton
covariance (AᵀWA)⁻¹ is exact; a rank-deficient one; priors; posterior draws; propagated
predictions (linear: exact; exp of a Gaussian: the lognormal moments); and the posterior
file's checksum and consistency checks. Expected numbers are computed here with NumPy,
never by calling the code under test twice. No simulation runs here."""

import hashlib
import json
import re
import math

import jax.numpy as jnp
import numpy as np
import pytest

import clutchjax as cj
from clutchjax.studies.posterior import COND_LIMIT, Posterior, identifiability_text, laplace, load_posterior, propagate, sample, save_posterior
from clutchjax.studies.targets import Free

RNG = np.random.default_rng(1234)
A = np.array([[1.0, 2.0, 0.5], [0.3, -1.0, 2.0], [2.0, 0.1, -0.7], [1.5, 1.5, 1.5], [-0.4, 0.8, 3.0]])
SIGMA = np.array([0.1, 0.2, 0.05, 0.3, 0.1])
THETA = np.array([0.8, -2.5, 4.0])
FREE3 = tuple(Free(f"p{i}", -100.0, 100.0) for i in range(3))


def linear_problem(a=A, theta=THETA, noise=True):
    """Residuals and Jacobian of r = (Aθ − y)/σ at θ, for data y = Aθ + noise."""
    y = a @ theta + (RNG.standard_normal(a.shape[0]) * SIGMA if noise else 0.0)
    r = (a @ theta - y) / SIGMA
    jac = a / SIGMA[:, None]
    return jac, r


def test_linear_model_covariance_is_the_inverse_fisher_information():
    jac, r = linear_problem()
    out = laplace(jac, r, THETA, FREE3, n_data=5)
    w = np.diag(1.0 / SIGMA**2)
    cov = np.linalg.inv(A.T @ w @ A)
    np.testing.assert_allclose(out["cov"], cov, rtol=1e-10)
    np.testing.assert_allclose(out["std"], np.sqrt(np.diag(cov)), rtol=1e-10)
    corr = cov / np.sqrt(np.outer(np.diag(cov), np.diag(cov)))
    np.testing.assert_allclose(out["correlation"], corr, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(np.diag(out["correlation"]), 1.0, rtol=1e-12)
    assert out["chi2"] == pytest.approx(float(np.sum(r**2)), rel=1e-14)
    assert out["dof"] == 5 - 3
    # relative parameters: the singular values of J·diag(|θ|) = W^½·A·diag(|θ|)
    s = np.linalg.svd((A / SIGMA[:, None]) * np.abs(THETA)[None, :], compute_uv=False)
    np.testing.assert_allclose(out["singular_values"], s, rtol=1e-10)
    np.testing.assert_allclose(out["rel_std_combinations"], 1.0 / s, rtol=1e-10)
    assert out["condition_number"] == pytest.approx((s[0] / s[-1]) ** 2, rel=1e-9)
    # the combinations are orthonormal rows, and each is determined to 1/s_k: vᵀ Σ_rel v = 1/s²
    v = out["combinations"]
    np.testing.assert_allclose(v @ v.T, np.eye(3), atol=1e-12)
    cov_rel = cov / np.outer(np.abs(THETA), np.abs(THETA))
    np.testing.assert_allclose(np.einsum("ki,ij,kj->k", v, cov_rel, v), 1.0 / s**2, rtol=1e-8)
    assert out["identifiable"] is True and not out["at_bound"].any()
    text = identifiability_text(out, [f.path for f in FREE3])
    assert text[0].startswith("identifiable: condition number") and len(text) == 1 + 3


def test_the_covariance_is_the_spread_of_least_squares_estimates():
    """The covariance is what it claims: the spread of the weighted least-squares estimates
    over repeated noisy data (2000 draws; the sampled variances agree to a few %)."""
    w_half = A / SIGMA[:, None]
    draws = []
    for _ in range(2000):
        y = A @ THETA + RNG.standard_normal(5) * SIGMA
        draws.append(np.linalg.lstsq(w_half, y / SIGMA, rcond=None)[0])
    jac, r = linear_problem()
    out = laplace(jac, r, THETA, FREE3, 5)
    np.testing.assert_allclose(np.var(draws, axis=0, ddof=1), np.diag(out["cov"]), rtol=0.12)  # 12 % ≈ 4 × √(2/2000)


def test_a_parameter_at_zero_is_scaled_by_its_bounds_width():
    """|θ| is the scale, floored at 1e-3 of the bounds' width (a value at 0 would otherwise
    have no scale, and one near 0 would look unidentifiable)."""
    theta = np.array([0.0, -2.5, 4.0])
    free = (Free("p0", -1.0, 3.0), *FREE3[1:])
    jac, r = linear_problem(theta=theta)
    out = laplace(jac, r, theta, free, 5)
    s = np.linalg.svd((A / SIGMA[:, None]) * np.array([1e-3 * 4.0, 2.5, 4.0])[None, :], compute_uv=False)
    np.testing.assert_allclose(out["singular_values"], s, rtol=1e-10)
    np.testing.assert_allclose(out["cov"], np.linalg.inv(jac.T @ jac), rtol=1e-10)  # the covariance does not depend on the scaling


def rank_deficient():
    """Columns 0 and 1 identical: the data see only θ0 + θ1 (and θ2)."""
    a = A.copy()
    a[:, 1] = a[:, 0]
    return a


def test_two_identical_columns_are_not_identifiable():
    a = rank_deficient()
    jac, r = linear_problem(a=a)
    out = laplace(jac, r, THETA, FREE3, 5)
    assert out["identifiable"] is False
    assert out["condition_number"] == math.inf or out["condition_number"] > COND_LIMIT
    assert np.isinf(out["std"][0]) and np.isinf(out["std"][1])
    assert np.isinf(out["cov"][0, 0]) and np.isinf(out["cov"][0, 2])
    assert np.isnan(out["correlation"][0, 1]) and np.isnan(out["correlation"][2, 0])
    # θ2 is still determined: in the parameters (θ0 + θ1, θ2) the model is full rank
    b = a[:, [0, 2]] / SIGMA[:, None]
    var2 = np.linalg.inv(b.T @ b)[1, 1]
    assert np.isfinite(out["std"][2])
    assert out["std"][2] == pytest.approx(math.sqrt(var2), rel=1e-8)
    assert out["cov"][2, 2] == pytest.approx(var2, rel=1e-8)
    # the unseen combination (the weakest, last) moves θ0 and θ1 in opposite directions, δθ0 = −δθ1
    unseen = out["combinations"][-1]
    # δθ = diag(|θ̂|)·v must lie along (1, −1, 0): v ∝ (1/|θ̂0|, −1/|θ̂1|, 0)
    expected = np.array([1 / abs(THETA[0]), -1 / abs(THETA[1]), 0.0])
    expected /= np.linalg.norm(expected)
    assert abs(abs(unseen @ expected) - 1.0) < 1e-8
    assert out["rel_std_combinations"][-1] > 1e6 or math.isinf(out["rel_std_combinations"][-1])
    text = identifiability_text(out, ["a", "b", "c"])
    assert text[0].startswith("NOT IDENTIFIABLE")
    assert any("poorly determined" in line for line in text[1:])


def test_a_weak_but_nonzero_direction_keeps_its_large_variance():
    """Columns 0 and 1 differ by 1e-6 (relative): not identifiable (condition number ~2e14 >
    COND_LIMIT), but the direction is seen, so the variances are the large, finite ones of
    the inverse, not infinities; computed here from the pseudo-inverse of J (whose own
    condition number, ~2e7, loses nothing in float64, where inverting JᵀJ would)."""
    a = rank_deficient()
    a[:, 1] *= 1 + 1e-6 * np.array([1.0, -2.0, 0.5, 3.0, -1.0])
    jac, r = linear_problem(a=a)
    out = laplace(jac, r, THETA, FREE3, 5)
    assert out["identifiable"] is False and out["condition_number"] > COND_LIMIT and math.isfinite(out["condition_number"])
    pinv = np.linalg.pinv(jac)
    cov = pinv @ pinv.T
    np.testing.assert_allclose(out["std"], np.sqrt(np.diag(cov)), rtol=1e-5)
    assert np.all(np.isfinite(out["std"])) and out["std"][0] > 1e4 * out["std"][2]  # θ0 and θ1 barely determined, θ2 well
    assert identifiability_text(out, ["a", "b", "c"])[0].startswith("NOT IDENTIFIABLE")
    with pytest.raises(cj.ParameterError, match="not identifiable"):
        sample(Posterior(FREE3, THETA, out["cov"], None, {"identifiable": out["identifiable"]}), 10)


def test_fewer_data_than_parameters():
    jac, r = linear_problem()
    out = laplace(jac[:2], r[:2], THETA, FREE3, 2)
    assert out["identifiable"] is False and out["dof"] == -1 and out["condition_number"] == math.inf
    assert len(out["singular_values"]) == 3 and out["singular_values"][-1] == 0.0
    assert np.all(np.isinf(out["std"]))  # the unseen direction touches all three columns


def test_a_prior_makes_it_identifiable():
    a = rank_deficient()
    jac, r = linear_problem(a=a)
    prior_sigma, prior_mean = 0.5, 1.0
    jac_p = np.vstack([jac, [1.0 / prior_sigma, 0.0, 0.0]])
    r_p = np.concatenate([r, [(THETA[0] - prior_mean) / prior_sigma]])
    out = laplace(jac_p, r_p, THETA, FREE3, n_data=5)
    assert out["identifiable"] is True and math.isfinite(out["condition_number"])
    cov = np.linalg.inv(a.T @ np.diag(SIGMA**-2) @ a + np.diag([prior_sigma**-2, 0.0, 0.0]))
    np.testing.assert_allclose(out["cov"], cov, rtol=1e-8, atol=1e-14)  # cov[0, 2] is 0 up to round-off
    # θ0 and θ1 are determined only through the prior: each to about the prior's σ, and
    # strongly anti-correlated (their sum is what the data see)
    assert out["std"][0] == pytest.approx(prior_sigma, rel=0.05)
    assert out["correlation"][0, 1] < -0.95
    # χ² counts the data only; the prior's row is in chi2_with_priors; dof = data − parameters
    assert out["chi2"] == pytest.approx(float(np.sum(r**2)), rel=1e-14)
    assert out["chi2_with_priors"] == pytest.approx(float(np.sum(r_p**2)), rel=1e-14)
    assert out["dof"] == 2


def test_at_bound_flags():
    free = (Free("p0", 0.0, 10.0), Free("p1", -3.0, -2.0), Free("p2", 0.0, 100.0))
    theta = np.array([0.005, -2.5, 100.0 - 0.2])  # 5e-4 of the width from 0; mid; 2e-3 from the top
    jac, r = linear_problem(theta=theta)
    out = laplace(jac, r, theta, free, 5)
    assert out["at_bound"].tolist() == [True, False, False]
    theta = np.array([5.0, -2.0 - 1e-5, 100.0])
    assert laplace(jac, r, theta, free, 5)["at_bound"].tolist() == [False, True, True]
    text = identifiability_text(laplace(jac, r, theta, free, 5), ["p0", "p1", "p2"])
    assert any("p1 is at a bound" in line for line in text) and not any("p0 is at a bound" in line for line in text)


def test_a_non_finite_jacobian_is_refused():
    jac, r = linear_problem()
    jac[1, 1] = np.nan
    with pytest.raises(cj.ParameterError, match="Jacobian of the residuals is not finite"):
        laplace(jac, r, THETA, FREE3, 5)


# ------------------------------------------------------------------ draws and predictions


def posterior(mean, cov, free=None, params=None):
    free = free or tuple(Free(f"p{i}", -100.0, 100.0) for i in range(len(mean)))
    return Posterior(free, np.asarray(mean, float), np.asarray(cov, float), params)


COV2 = np.array([[0.04, -0.018], [-0.018, 0.01]])  # std 0.2 and 0.1, correlation −0.9


def test_draws_approach_the_posterior():
    post = posterior([1.0, 2.0], COV2)
    draws = sample(post, 20000, seed=3)
    assert draws.shape == (20000, 2)
    # 20000 draws: the mean to 0.2/√20000 ≈ 1.4e-3, the covariance to ~1 %
    np.testing.assert_allclose(draws.mean(axis=0), [1.0, 2.0], atol=6e-3)
    np.testing.assert_allclose(np.cov(draws.T), COV2, rtol=0.05, atol=5e-4)
    assert np.array_equal(sample(post, 10, seed=3), sample(post, 10, seed=3))  # the seed fixes them
    assert not np.array_equal(sample(post, 10, seed=3), sample(post, 10, seed=4))


def test_draws_stay_inside_the_bounds():
    free = (Free("a", 0.9, 1.3), Free("b", 1.95, 3.0))  # cuts at −0.5σ (a) and −0.5σ (b)
    draws = sample(posterior([1.0, 2.0], COV2, free), 5000, seed=0)
    assert draws.shape == (5000, 2)
    assert np.all(draws[:, 0] > 0.9) and np.all(draws[:, 0] < 1.3) and np.all(draws[:, 1] > 1.95)
    # the truncation shifts the mean of a up (its lower tail is cut)
    assert draws[:, 0].mean() > 1.0


def test_an_unbounded_posterior_cannot_be_sampled():
    with pytest.raises(cj.ParameterError, match="not identifiable .*cannot be sampled"):
        sample(posterior([1.0, 2.0], [[np.inf, np.inf], [np.inf, 0.01]]), 10)
    free = (Free("a", 5.0, 6.0), Free("b", -100.0, 100.0))  # the mean is 20σ below a's bounds
    with pytest.raises(cj.ParameterError, match="could not draw 10 posterior samples inside the bounds"):
        sample(posterior([1.0, 2.0], COV2, free), 10)


def test_propagate_a_linear_function():
    b = np.array([[1.0, 2.0], [3.0, -1.0], [0.5, 0.5]])
    post = posterior([1.0, 2.0], COV2)
    out = propagate(lambda t: jnp.asarray(b) @ t, post, n_samples=4000, seed=1, batch_size=500)
    np.testing.assert_allclose(out["value"], b @ [1.0, 2.0], rtol=1e-14)
    std = np.sqrt(np.diag(b @ COV2 @ b.T))
    np.testing.assert_allclose(out["std_linear"], std, rtol=1e-12)
    # the sampled std of 4000 draws: relative error ≈ 1/√(2·4000) ≈ 1.1 %; 5 % is > 4 standard errors
    np.testing.assert_allclose(out["std_sampled"], std, rtol=0.05)
    np.testing.assert_allclose(out["mean_sampled"], b @ [1.0, 2.0], atol=4 * std.max() / math.sqrt(4000))
    assert out["samples"].shape == (4000, 3) and out["draws"].shape == (4000, 2)
    np.testing.assert_allclose(out["samples"], out["draws"] @ b.T, rtol=1e-12)
    assert np.all(out["p5"] < out["value"]) and np.all(out["value"] < out["p95"])
    # the linear band only (no draws)
    only = propagate(lambda t: jnp.asarray(b) @ t, post, n_samples=0)
    assert set(only) == {"value", "std_linear"}


def test_propagate_a_nonlinear_function_differs_from_its_linearisation():
    """f(θ) = exp(θ), θ ~ N(0, s²) with s = 0.5: the linearised std is f'(0)·s = 0.5; the
    true (lognormal) one is √((e^{s²} − 1)·e^{s²}) = 0.604, and the true mean e^{s²/2} =
    1.133, not f(0) = 1. The sampled statistics find the lognormal values, so the two bands
    differ by 20 %, far beyond the ~3 % sampling error of 4000 draws."""
    s = 0.5
    post = posterior([0.0], [[s**2]], free=(Free("x", -20.0, 20.0),))  # bounds at 40σ: no truncation
    out = propagate(lambda t: jnp.exp(t), post, n_samples=4000, seed=2, batch_size=1000)
    assert float(out["value"][0]) == pytest.approx(1.0, rel=1e-14)
    assert float(out["std_linear"][0]) == pytest.approx(s, rel=1e-12)
    lognormal_std = math.sqrt((math.exp(s**2) - 1) * math.exp(s**2))
    assert float(out["std_sampled"][0]) == pytest.approx(lognormal_std, rel=0.06)
    assert float(out["mean_sampled"][0]) == pytest.approx(math.exp(s**2 / 2), rel=0.02)
    assert float(out["std_sampled"][0]) > 1.1 * float(out["std_linear"][0])
    # percentiles of the lognormal: exp(±1.645 s)
    assert float(out["p5"][0]) == pytest.approx(math.exp(-1.645 * s), rel=0.05)
    assert float(out["p95"][0]) == pytest.approx(math.exp(1.645 * s), rel=0.05)


# ------------------------------------------------------------------ the posterior file


def saved(tmp_path, cov=None):
    params = cj.default_params()
    free = (Free("clutch.mu_coulomb", 0.1, 0.5, 0.25, 0.05, "test"), Free("clutch.inertia_driven_kg_m2", 0.02, 0.3))
    mean = np.array([float(cj.get_param(params, f.path)) for f in free])
    cov = np.array([[1e-4, -2e-7], [-2e-7, 4e-8]]) if cov is None else cov
    post = Posterior(free, mean, cov, params, {"chi2": 1.5, "dof": 2, "singular_values": np.array([3.0, 0.5]), "identifiable": True})
    path = save_posterior(post, tmp_path / "posterior.json")
    return post, path


def rehash(path, data):
    """Write ``data`` with a fresh SHA-256 of its body (sorted keys, compact separators)."""
    body = {k: v for k, v in data.items() if k != "sha256"}
    data["sha256"] = hashlib.sha256(json.dumps(body, sort_keys=True, separators=(",", ":")).encode()).hexdigest()
    path.write_text(json.dumps(data, indent=1))


def test_posterior_file_round_trip(tmp_path):
    post, path = saved(tmp_path)
    back = load_posterior(path)
    assert back.free == post.free and back.paths == ["clutch.mu_coulomb", "clutch.inertia_driven_kg_m2"]
    np.testing.assert_array_equal(back.mean, post.mean)
    np.testing.assert_array_equal(back.cov, post.cov)
    np.testing.assert_allclose(back.std, [1e-2, 2e-4], rtol=1e-14)
    assert back.params == post.params
    assert back.summary == {"chi2": 1.5, "dof": 2, "singular_values": [3.0, 0.5], "identifiable": True}
    assert back.identifiable
    # an unbounded direction is written as "inf" and read back as inf
    _, path = saved(tmp_path, cov=np.array([[np.inf, np.inf], [np.inf, 4e-8]]))
    back = load_posterior(path)
    assert np.isinf(back.cov[0, 0]) and back.cov[1, 1] == 4e-8
    assert json.loads(path.read_text())["cov"][0] == ["inf", "inf"]


def test_a_changed_digit_is_refused(tmp_path):
    _, path = saved(tmp_path)
    text = path.read_text()
    assert "0.2449" in text
    path.write_text(text.replace("0.2449", "0.2448", 1))
    with pytest.raises(cj.ParameterError, match="checksum does not match its contents") as e:
        load_posterior(path)
    assert str(path) in str(e.value)


def test_another_kind_of_file_is_refused(tmp_path):
    _, path = saved(tmp_path)
    data = json.loads(path.read_text())
    data["kind"] = "clutchjax-run"
    rehash(path, data)  # a valid checksum: the kind alone refuses it
    with pytest.raises(cj.ParameterError, match="is not a clutchjax posterior"):
        load_posterior(path)


def test_a_mean_that_is_not_the_parameter_sets_value_is_refused(tmp_path):
    _, path = saved(tmp_path)
    data = json.loads(path.read_text())
    data["mean"][0] = 0.3  # inside the bounds [0.1, 0.5], but the params say 0.2449
    rehash(path, data)
    with pytest.raises(cj.ParameterError, match=r"free parameter clutch.mu_coulomb = 0.3 is outside its bounds or differs from the parameter set's value"):
        load_posterior(path)
    data["mean"][0] = 0.2449
    data["free"][0]["lower"] = 0.3  # the mean outside its own bounds
    rehash(path, data)
    with pytest.raises(cj.ParameterError, match="clutch.mu_coulomb = 0.2449 is outside its bounds"):
        load_posterior(path)


def test_a_covariance_of_the_wrong_shape_is_refused(tmp_path):
    _, path = saved(tmp_path)
    data = json.loads(path.read_text())
    data["cov"] = data["cov"][:1]
    rehash(path, data)
    with pytest.raises(cj.ParameterError, match="the mean and covariance do not match its 2 free parameters"):
        load_posterior(path)
    data["cov"] = [[1e-4, 1e-7], [-1e-7, 4e-8]]  # not symmetric
    rehash(path, data)
    with pytest.raises(cj.ParameterError, match="do not match its 2 free parameters"):
        load_posterior(path)


def test_a_small_asymmetric_covariance_is_refused(tmp_path):
    """Symmetry is judged in correlation units: an inertia's variance is ~1e-8 kg²·m⁴, below
    any absolute tolerance (np.allclose's default 1e-8 once let this through)."""
    _, path = saved(tmp_path)
    data = json.loads(path.read_text())
    data["cov"] = [[1e-4, 2e-9], [-2e-9, 4e-10]]  # cov[0, 1] = −cov[1, 0]: not symmetric (and not a covariance)
    rehash(path, data)
    with pytest.raises(cj.ParameterError, match="do not match its 2 free parameters"):
        load_posterior(path)


def test_a_value_near_zero_does_not_make_a_measured_parameter_unidentifiable():
    """Two independently measured parameters (J = I), one fitted at 1e-5 of a ±10 range: the
    covariance is I and the verdict must say identifiable (a scale of |θ| alone gave 1e10)."""
    free = (Free("a", -10.0, 10.0), Free("b", -10.0, 10.0))
    out = laplace(np.eye(2), np.zeros(2), np.array([1.0, 1e-5]), free, 2)
    np.testing.assert_allclose(out["cov"], np.eye(2), rtol=1e-12)
    assert out["identifiable"] and out["condition_number"] < 1e4


def test_a_singular_but_bounded_posterior_samples_on_its_subspace():
    """A finite positive semi-definite covariance of rank 1 (a file may hold one) has no
    Cholesky factor: the draws come from its symmetric square root, all on the line it allows."""
    free = (Free("a", -10.0, 10.0), Free("b", -10.0, 10.0))
    cov = np.array([[1.0, 1.0], [1.0, 1.0]]) * 1e-2
    post = cj.Posterior(free, np.array([1.0, 2.0]), cov, cj.default_params(), {"identifiable": True})
    draws = cj.sample_posterior(post, 2000, seed=1)
    np.testing.assert_allclose(draws[:, 0] - draws[:, 1], -1.0, atol=1e-12)
    assert abs(np.std(draws[:, 0]) - 0.1) < 0.01


@pytest.mark.parametrize(
    "change, message",
    [
        (lambda d: d["free"][0].update(lower="low"), "free parameter 'clutch.mu_coulomb' has bounds ('low', 0.5); they must be finite numbers, lower < upper"),
        (lambda d: d["free"][1].update(upper=None), "free parameter 'clutch.inertia_driven_kg_m2' has bounds (0.02, None)"),
        (lambda d: d.update(summary="chi2 1.5"), "summary = 'chi2 1.5' must be a table"),
        (lambda d: d["cov"][0].__setitem__(0, 1e300), "the covariance's finite entries within ±1e150"),
        (lambda d: d["cov"][1].__setitem__(1, "big"), "malformed"),
    ],
    ids=["string-bound", "missing-bound", "string-summary", "huge-covariance", "string-covariance"],
)
def test_a_posterior_whose_checksum_matches_but_whose_values_are_not_of_their_kind_is_refused(tmp_path, change, message):
    """A file written by another tool with its checksum recomputed: each value is checked
    for its kind (strings had given tracebacks, a huge covariance six lines of warnings)."""
    import warnings

    _, path = saved(tmp_path)
    data = json.loads(path.read_text())
    change(data)
    rehash(path, data)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no warning on the way to the one-line error
        with pytest.raises(cj.ParameterError, match=re.escape(message)):
            load_posterior(path)
