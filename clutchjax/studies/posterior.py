"""What a calibration's data determine: identifiability at the optimum, the Laplace
(Gauss–Newton) posterior, and predictions propagated through it.

At the optimum θ̂ of χ²(θ) = Σ rᵢ(θ)², with r the residuals in σ units (and the priors'
(θ − μ)/s as further rows), the Jacobian J = ∂r/∂θ gives

- the Fisher information F = JᵀJ and the Laplace posterior covariance Σ = F⁻¹ (the
  Gauss–Newton approximation of the Hessian of χ²/2: exact for a model linear in θ);
- in *relative* parameters (θⱼ scaled by |θ̂ⱼ|), the singular values sₖ of J·diag(|θ̂|) and
  their right singular vectors vₖ: the parameter combination Σⱼ vₖⱼ·δθⱼ/θⱼ is determined to
  a relative standard deviation 1/sₖ. A singular value of 0 is a combination the data do
  not see at all.

The problem is called *not identifiable* when the relative Fisher information's condition
number exceeds :data:`COND_LIMIT`, or a singular value is zero (below :data:`ZERO_SV` of the
largest, the Jacobian's own accuracy). Along a zero direction the variance is infinite (None
in JSON) for every parameter with a visible part in it, instead of a finite-looking number
from a pseudo-inverse; along a weak but nonzero one it is the large 1/s² it is, so that a
well-determined parameter is not made infinite by a weak direction it hardly touches.
A combination with a relative standard
deviation above :data:`POOR_REL_STD` is called *poorly determined*. Parameters within
:data:`BOUND_FRACTION` of their bounds' width of a bound are flagged ``at_bound``: there the
Laplace approximation (a Gaussian about an interior optimum) does not hold.

Predictions: :func:`propagate` takes any function of the free parameters' values (a metric, a
sweep's metrics, a history) and returns its linearised band (J_p Σ J_pᵀ) and a sampled one
(posterior draws, each simulated), so the two can be compared.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
from pathlib import Path

import numpy as np

from ..model.params import ParameterError, get_param, is_real_number, set_param, short_repr
from .targets import Free, THERMAL_METRICS, with_free
from ..io.files import data_file_format, read_data_file, atomic_write_text, json_ready, params_from_dict, params_to_dict
from ..io.batch import run_batch
from ..model.pressure import as_profile
from ..sim.simulate import rollout
from ..model.thermal import thermal_plan

__all__ = [
    "COND_LIMIT",
    "ZERO_SV",
    "POOR_REL_STD",
    "BOUND_FRACTION",
    "POSTERIOR_KIND",
    "MISFIT_P",
    "chi2_p_value",
    "fit_quality_text",
    "Posterior",
    "laplace",
    "identifiability_text",
    "sample",
    "jacobian",
    "propagate",
    "save_posterior",
    "load_posterior",
    "SWEEP_BAND_KEYS",
    "sweep_bands",
]

COND_LIMIT = 1e8
ZERO_SV = 1e-10
POOR_REL_STD = 0.5
BOUND_FRACTION = 1e-3
MISFIT_P = 0.01
POSTERIOR_KIND = "clutchjax-posterior"
_FORMAT = 1


@dataclasses.dataclass(frozen=True)
class Posterior:
    """The Laplace posterior of a fit: the ``free`` parameters (:class:`~clutchjax.studies.targets.Free`),
    their fitted values ``mean`` and covariance ``cov`` (SI units; ``inf`` along the
    combinations the data do not bound), the fitted parameter set ``params``, and a
    ``summary`` (χ², degrees of freedom, singular values, the identifiability statement)."""

    free: tuple
    mean: np.ndarray
    cov: np.ndarray
    params: object
    summary: dict = dataclasses.field(default_factory=dict)

    @property
    def paths(self) -> list[str]:
        return [f.path for f in self.free]

    @property
    def std(self) -> np.ndarray:
        return np.sqrt(np.diag(self.cov))

    def params_at(self, theta):
        """The fitted parameter set with the free parameters at ``theta`` (may be traced:
        the building block of a prediction for :func:`propagate`)."""

        return with_free(self.params, self.free, theta)

    @property
    def identifiable(self) -> bool:
        return bool(self.summary.get("identifiable", np.all(np.isfinite(self.cov))))


SCALE_FLOOR = 1e-3


def _scale(theta, free):
    """Each parameter's scale for the relative analysis: |θ̂ⱼ|, but at least
    :data:`SCALE_FLOOR` of its bounds' width (a value near 0, such as a load offset or a
    temperature in °C, would otherwise make a well-measured parameter look unidentifiable)."""
    return np.array([max(abs(t), SCALE_FLOOR * (f.upper - f.lower)) for t, f in zip(theta, free)])


def laplace(jac, residuals, theta, free, n_data: int) -> dict:
    """The identifiability analysis and Laplace posterior at ``theta`` (the fitted values of
    ``free``) from the Jacobian ``jac`` [rows: residuals in σ units, priors last; columns:
    parameters in SI units] and the ``residuals`` there; ``n_data`` of the rows are data
    (the rest priors). Returns a dict: ``fisher`` (JᵀJ, SI), ``cov`` (SI), ``std``, ``correlation`` (NaN where a
    variance is infinite), ``singular_values`` and ``combinations`` (rows: unit vectors in
    relative parameters, strongest first), ``rel_std_combinations`` (1/sₖ), ``condition_number``
    (of the relative Fisher information), ``identifiable``, ``poorly_determined`` (indices of
    combinations with 1/sₖ > :data:`POOR_REL_STD`), ``at_bound``, ``chi2``, ``dof``."""
    jac = np.asarray(jac, dtype=float)
    residuals = np.asarray(residuals, dtype=float)
    theta = np.asarray(theta, dtype=float)
    if not np.all(np.isfinite(jac)):
        raise ParameterError("the Jacobian of the residuals is not finite at the optimum; check the time step and the targets")
    d = _scale(theta, free)
    js = jac * d[None, :]
    _, s, vt = np.linalg.svd(js, full_matrices=False)
    n = theta.size
    if s.size < n:  # fewer residual rows than parameters: the rest are unseen
        s = np.concatenate([s, np.zeros(n - s.size)])
        vt = np.linalg.svd(np.vstack([js, np.zeros((n - js.shape[0], n))]))[2]
    cond = math.inf if s[-1] <= 0 else float((s[0] / s[-1]) ** 2)
    # A singular value below ZERO_SV·s_max is zero to the Jacobian's own accuracy: the data do
    # not see that direction at all, and every parameter with a visible part in it has an
    # unbounded variance. Weak but nonzero directions keep their (large) 1/s² variance.
    unseen = s <= s[0] * ZERO_SV if s[0] > 0 else np.ones_like(s, bool)
    v = vt.T
    with np.errstate(invalid="ignore", divide="ignore"):
        inv = np.where(unseen, 0.0, 1.0 / np.where(unseen, 1.0, s) ** 2)
        cov_rel = np.einsum("ik,k,jk->ij", v, inv, v)
        infinite = (np.abs(v[:, unseen]) > 1e-6).any(axis=1)
        cov_rel[infinite, :] = np.inf
        cov_rel[:, infinite] = np.inf
        cov = cov_rel * d[:, None] * d[None, :]
        std = np.sqrt(np.diag(cov))
        corr = cov / (std[:, None] * std[None, :])
    corr[infinite, :] = np.nan
    corr[:, infinite] = np.nan
    width = np.array([f.upper - f.lower for f in free])
    lower = np.array([f.lower for f in free])
    upper = np.array([f.upper for f in free])
    at_bound = (theta - lower < BOUND_FRACTION * width) | (upper - theta < BOUND_FRACTION * width)
    rel_std = np.where(unseen, np.inf, 1.0 / np.where(unseen, 1.0, s))
    chi2 = float(np.sum(residuals[:n_data] ** 2))
    return {
        "fisher": jac.T @ jac,
        "cov": cov,
        "std": std,
        "correlation": corr,
        "singular_values": s,
        "combinations": vt,
        "rel_std_combinations": rel_std,
        "condition_number": cond,
        "identifiable": bool(not unseen.any() and cond <= COND_LIMIT),
        "poorly_determined": [int(k) for k in np.nonzero(rel_std > POOR_REL_STD)[0]],
        "at_bound": at_bound,
        "chi2": chi2,
        "chi2_with_priors": float(np.sum(residuals**2)),
        "dof": int(n_data - n),
    }


def chi2_p_value(chi2: float, dof: int) -> float | None:
    """P(χ²_dof ≥ chi2): the probability of a misfit at least this large if the model and
    the σ were right (None when dof ≤ 0)."""
    if dof <= 0:
        return None
    from scipy.stats import chi2 as dist

    return float(dist.sf(chi2, dof))


def fit_quality_text(chi2: float, dof: int) -> str:
    """One sentence on χ²: consistent with the σ, or a misfit (then the posterior std,
    which assume the model right and the σ complete, are too small)."""
    p = chi2_p_value(chi2, dof)
    if p is None:
        return f"χ² = {chi2:.4g} with no spare degrees of freedom: the fit cannot test the model against the σ."
    if p < MISFIT_P:
        return (
            f"MISFIT: χ²/dof = {chi2 / dof:.3g} (P = {p:.2g} < {MISFIT_P:g}): the model does not reproduce the targets within their σ. "
            f"The posterior std assume the model right and the σ complete, so they are too small; scaled by sqrt(χ²/dof) = {math.sqrt(chi2 / dof):.3g} "
            "they would cover the misfit (a Birge ratio), but look for the missing physics or the understated σ first."
        )
    if p > 1 - MISFIT_P:
        return f"χ²/dof = {chi2 / dof:.3g} (P = {p:.2g}): a fit this good is improbable; the σ are probably overstated, so the posterior std are conservative."
    return f"χ²/dof = {chi2 / dof:.3g} (P = {p:.2g}): consistent with the stated σ."


def _combination_text(vec, paths, top: int = 3) -> str:
    """``vec`` (a unit vector in relative parameters) as "0.71·clutch.mu_static − 0.70·…", its
    ``top`` largest components, sign fixed so that the largest is positive."""
    order = [j for j in np.argsort(-np.abs(vec))[:top] if abs(vec[j]) > 0.05]
    sign = 1.0 if vec[order[0]] >= 0 else -1.0
    terms = [f"{'+' if sign * vec[j] >= 0 else '−'} {abs(vec[j]):.2f}·{paths[j]}" for j in order]
    return " ".join(terms)[2:]


def identifiability_text(analysis: dict, paths) -> list[str]:
    """The identifiability statement as lines of text: the verdict with the condition
    number, then each combination (relative parameters) with its relative std."""
    cond = analysis["condition_number"]
    cond_text = "infinite" if not math.isfinite(cond) else f"{cond:.3g}"
    if analysis["identifiable"]:
        lines = [f"identifiable: condition number of the relative Fisher information {cond_text} ≤ {COND_LIMIT:.0e}"]
    else:
        lines = [
            f"NOT IDENTIFIABLE: condition number of the relative Fisher information {cond_text} > {COND_LIMIT:.0e}; "
            "the data do not determine every combination below: a parameter's std is infinite where it has a part in a zero direction, "
            "and very large where it has one in a weak direction"
        ]
    for k, (s, vec, rs) in enumerate(zip(analysis["singular_values"], analysis["combinations"], analysis["rel_std_combinations"])):
        flag = "  (poorly determined)" if k in analysis["poorly_determined"] else ""
        rs_text = "unbounded" if not math.isfinite(rs) else f"±{100 * rs:.3g} %"
        lines.append(f"  s{k + 1} = {s:.4g}: {_combination_text(vec, list(paths))} (relative changes) determined to {rs_text}{flag}")
    for j in np.nonzero(analysis["at_bound"])[0]:
        lines.append(f"  {paths[j]} is at a bound: its std is not meaningful (the posterior is cut there)")
    return lines


def sample(posterior: Posterior, n: int, seed: int = 0) -> np.ndarray:
    """``n`` draws (rows) of the free parameters from the Laplace posterior, each inside the
    bounds (draws outside are redrawn, at most 100 rounds: a truncated normal). Refused for
    a posterior that is not identifiable."""
    cov = np.asarray(posterior.cov, dtype=float)
    if not np.all(np.isfinite(cov)) or not posterior.identifiable:
        raise ParameterError(
            "the posterior is not identifiable and cannot be sampled: its draws would show the bounds, not the data; fix free parameters or give priors"
        )
    rng = np.random.default_rng(seed)
    lower = np.array([f.lower for f in posterior.free])
    upper = np.array([f.upper for f in posterior.free])
    # a symmetric square root (a semi-definite covariance has no Cholesky factor)
    w, v = np.linalg.eigh(0.5 * (cov + cov.T))
    chol = v * np.sqrt(np.maximum(w, 0.0))[None, :]
    out = np.empty((0, cov.shape[0]))
    for _ in range(100):
        draw = posterior.mean + rng.standard_normal((n, cov.shape[0])) @ chol.T
        keep = np.all((draw > lower) & (draw < upper), axis=1)
        out = np.vstack([out, draw[keep]])
        if len(out) >= n:
            return out[:n]
    raise ParameterError(f"could not draw {n} posterior samples inside the bounds (the posterior lies mostly outside them)")


def jacobian(fn):
    """``x -> ∂fn/∂x``: forward mode (one tangent per input), or reverse mode where ``fn``
    has no forward mode (the thermal metrics read the field through a ``custom_vjp``)."""
    import jax

    def jac(x):
        try:
            return jax.jacfwd(fn)(x)
        except TypeError as e:
            if "custom_vjp" not in str(e):
                raise
            return jax.jacrev(fn)(x)

    return jac


def propagate(fn, posterior: Posterior, n_samples: int = 100, seed: int = 0, batch_size: int = 8) -> dict:
    """A prediction with error bars: ``fn(theta) -> array`` (theta: the free parameters'
    values in ``posterior.paths`` order; jax-traceable) evaluated at the posterior mean, its
    linearised standard deviation sqrt(diag(J Σ Jᵀ)) (J = ∂fn/∂θ, :func:`jacobian`), and the
    same statistics over ``n_samples`` posterior draws (each a full simulation; ``lax.map``
    in batches of ``batch_size``): ``value``, ``std_linear``, ``mean_sampled``,
    ``std_sampled``, ``p5``, ``p95``, ``samples`` (the predictions of the draws)."""
    import jax
    import jax.numpy as jnp

    theta = jnp.asarray(posterior.mean)
    value, jac = jax.jit(lambda t: (fn(t), jacobian(fn)(t)))(theta)
    value, jac = np.asarray(value), np.asarray(jac)
    shape = value.shape
    jac = jac.reshape(value.size, -1)
    cov = np.asarray(posterior.cov)
    std_linear = np.sqrt(np.maximum(np.einsum("ij,jk,ik->i", jac, cov, jac), 0.0)).reshape(shape)
    out = {"value": value, "std_linear": std_linear}
    if n_samples:
        draws = sample(posterior, n_samples, seed)
        preds = np.asarray(jax.jit(lambda d: jax.lax.map(fn, d, batch_size=batch_size))(jnp.asarray(draws)))
        out.update(
            mean_sampled=preds.mean(axis=0),
            std_sampled=preds.std(axis=0, ddof=1),
            p5=np.percentile(preds, 5, axis=0),
            p95=np.percentile(preds, 95, axis=0),
            samples=preds,
            draws=draws,
        )
    return out


def _digest(body: dict) -> str:
    return hashlib.sha256(json.dumps(body, sort_keys=True, separators=(",", ":")).encode()).hexdigest()


def _plain(x):

    return json_ready(x)


def posterior_dict(posterior: Posterior) -> dict:
    """The posterior as JSON-ready data with its checksum (see :func:`save_posterior`)."""

    cov = np.asarray(posterior.cov, dtype=float)
    body = {
        "kind": POSTERIOR_KIND,
        "format": _FORMAT,
        "free": [dataclasses.asdict(f) for f in posterior.free],
        "mean": [float(x) for x in posterior.mean],
        # inf (an unbounded direction) is not JSON: written as the string "inf"
        "cov": [[float(x) if math.isfinite(x) else "inf" for x in row] for row in cov],
        "params": params_to_dict(posterior.params),
        "summary": _plain(posterior.summary),
    }
    return {**body, "sha256": _digest(body)}


def save_posterior(posterior: Posterior, path: str | os.PathLike) -> Path:
    """Write ``posterior`` to a JSON file, atomically, with a SHA-256 of its contents (a
    changed byte makes :func:`load_posterior` refuse it)."""

    return atomic_write_text(path, json.dumps(posterior_dict(posterior), indent=1, allow_nan=False) + "\n")


def _is_covariance(cov) -> bool:
    """Symmetric and positive semi-definite, compared in correlation units (the entries of
    a covariance in SI units span many orders of magnitude); infinite rows (unbounded
    directions) are left out."""
    if np.isnan(cov).any() or (cov == -np.inf).any():
        return False
    finite = np.all(np.isfinite(cov), axis=1) & np.all(np.isfinite(cov), axis=0)
    c = cov[np.ix_(finite, finite)]
    if c.size == 0:
        return True
    d = np.sqrt(np.abs(np.diag(c)))
    d = np.where(d > 0, d, 1.0)
    r = c / d[:, None] / d[None, :]
    return bool(np.all(np.abs(r - r.T) <= 1e-9) and np.min(np.linalg.eigvalsh(0.5 * (r + r.T))) >= -1e-9)


def load_posterior(path: str | os.PathLike) -> Posterior:
    """Read a posterior file written by :func:`save_posterior`. A file of another kind, a
    checksum that does not match, or contents that do not fit together (free parameters
    unknown to the parameter set, a mean outside its bounds, a covariance of the wrong shape
    or not symmetric) is a :class:`ParameterError` naming the file."""

    path = Path(path)
    label = f"posterior file {str(path)!r}"
    data = read_data_file(path, "posterior file", data_file_format(path, "posterior file", ("json",), "a posterior file is .json"), needs=4)
    if not isinstance(data, dict) or data.get("kind") != POSTERIOR_KIND:
        raise ParameterError(f"{label} is not a clutchjax posterior (written by clutchjax calibrate --out as posterior.json)")
    if data.get("format") != _FORMAT:
        raise ParameterError(f"{label}: format {data.get('format')!r}; this version reads format {_FORMAT}")
    body = {k: v for k, v in data.items() if k != "sha256"}
    if data.get("sha256") != _digest(body):
        raise ParameterError(f"{label}: its checksum does not match its contents (changed or damaged since it was written)")
    try:
        free = tuple(Free(**f) for f in data["free"])
        mean = np.asarray(data["mean"], dtype=float)
        cov = np.array([[math.inf if x == "inf" else float(x) for x in row] for row in data["cov"]], dtype=float)
        params = params_from_dict(data["params"], source=label)
    except (KeyError, TypeError, ValueError, OverflowError) as e:
        raise ParameterError(f"{label}: malformed ({e})") from None
    # the checksum proves only that this is the file written: each value must still be of
    # its kind (a file written by another tool, its checksum recomputed, reaches this point)
    for f in free:
        bounds = (f.lower, f.upper)
        if not isinstance(f.path, str) or not all(is_real_number(b) and math.isfinite(b) for b in bounds) or not f.lower < f.upper:
            raise ParameterError(f"{label}: free parameter {short_repr(f.path)} has bounds {short_repr(bounds)}; they must be finite numbers, lower < upper")
    if not isinstance(data.get("summary", {}), dict):
        raise ParameterError(f"{label}: summary = {short_repr(data.get('summary'))} must be a table")
    if np.any(np.abs(cov[np.isfinite(cov)]) > 1e150) or not np.all(np.isfinite(mean)):
        raise ParameterError(f"{label}: the mean must be finite and the covariance's finite entries within ±1e150")
    n = len(free)
    if mean.shape != (n,) or cov.shape != (n, n) or not _is_covariance(cov):
        raise ParameterError(f"{label}: the mean and covariance do not match its {n} free parameters, or is no covariance (symmetric, positive semi-definite)")
    for f, m in zip(free, mean):
        if not (f.lower <= m <= f.upper) or abs(float(get_param(params, f.path)) - m) > 1e-12 * max(abs(m), 1e-300):
            raise ParameterError(f"{label}: free parameter {f.path} = {m:g} is outside its bounds or differs from the parameter set's value")
    return Posterior(free, mean, cov, params, data.get("summary", {}))


SWEEP_BAND_KEYS = ("friction_work_J", "peak_jerk_rad_s3", "engagement_time_s", "peak_temperature_C", "max_axial_delta_C", "uniformity_axial_max")


def sweep_bands(
    posterior: Posterior, profile, config, speeds_rpm, *, keys=None, n_samples: int = 32, seed: int = 0, chunk: int = 16, out=None, progress=None, params=None
):
    """Error bars of a speed sweep from ``posterior``: for each metric in ``keys`` (default:
    those of :data:`SWEEP_BAND_KEYS` that ``config`` computes) and each speed, the linearised
    standard deviation (forward-mode Jacobian in the free parameters, J Σ Jᵀ) and the
    statistics of ``n_samples`` posterior draws, each simulated at every speed (one batched
    :func:`~clutchjax.run_batch` of speeds × draws; per-chunk results in ``out`` let a rerun
    resume). Returns ``{key: {"value" (at the fitted parameters), "std_linear", "mean_sampled",
    "std_sampled", "p5", "p95"}}``
    (arrays over the speeds) and ``"draws"`` (the parameter draws, rows). ``params``: the
    set to run (default: the posterior's; e.g. with another engine model), whose free
    parameters must be the posterior's mean. The sampled runs are planned over the draws
    (:func:`~clutchjax.run_batch` takes the most restrictive thermal step among them)."""
    import jax
    import jax.numpy as jnp

    speeds = np.asarray(speeds_rpm, dtype=float)
    keys = tuple(k for k in (keys or SWEEP_BAND_KEYS) if config.thermal or k not in THERMAL_METRICS)
    if "engine.speed_rpm" in posterior.paths:
        raise ParameterError("the posterior's free parameters include engine.speed_rpm, which a speed sweep sets: it has no bands over speed")
    base = posterior.params if params is None else params
    for path, m in zip(posterior.paths, posterior.mean):
        if float(get_param(base, path)) != float(m):
            raise ParameterError(f"params: {path} = {float(get_param(base, path)):g} is not the posterior's fitted {float(m):g}")
    profile = as_profile(profile)
    plan = thermal_plan(set_param(base, "engine.speed_rpm", float(speeds.max())), config) if config.thermal else None

    def metrics_at(theta):
        params = with_free(base, posterior.free, theta)

        def one(speed):
            r = rollout(set_param(params, "engine.speed_rpm", speed), profile, config, plan, remat=True)
            return jnp.stack([getattr(r.thermal.metrics if k in THERMAL_METRICS else r.metrics, k) for k in keys])

        return jax.vmap(one)(jnp.asarray(speeds))

    if progress:
        progress(f"posterior bands: linearised, {len(posterior.free)} tangent(s) over {speeds.size} speeds...")
    value, jac = jax.jit(lambda t: (metrics_at(t), jacobian(metrics_at)(t)))(jnp.asarray(posterior.mean))
    value, jac = np.asarray(value), np.asarray(jac)  # (S, K), (S, K, P)
    cov = np.asarray(posterior.cov)
    std_linear = np.sqrt(np.maximum(np.einsum("skp,pq,skq->sk", jac, cov, jac), 0.0))
    out_bands = {k: {"value": value[:, i], "std_linear": std_linear[:, i]} for i, k in enumerate(keys)}
    if n_samples:
        draws = sample(posterior, n_samples, seed)
        samples = {"engine.speed_rpm": np.repeat(speeds, n_samples)}
        for j, path in enumerate(posterior.paths):
            samples[path] = np.tile(draws[:, j], speeds.size)
        if progress:
            progress(f"posterior bands: {n_samples} posterior draws × {speeds.size} speeds = {n_samples * speeds.size} runs...")
        res = run_batch(base, profile, config, samples, chunk, out=out, progress=progress)
        for k in keys:
            v = np.asarray(res.metrics[k], dtype=float).reshape(speeds.size, n_samples)
            out_bands[k].update(
                mean_sampled=v.mean(axis=1),
                std_sampled=v.std(axis=1, ddof=1),
                p5=np.percentile(v, 5, axis=1),
                p95=np.percentile(v, 95, axis=1),
            )
        out_bands["draws"] = draws
    return out_bands
