"""Sensitivity studies: local elasticities by reverse mode, global Sobol' indices by
Saltelli sampling through the batched runner.

Local: the normalised elasticity ∂ln m / ∂ln p = (p/m)·∂m/∂p of a metric m with respect to
every scalar parameter p, from one reverse-mode pass per metric (``jax.grad`` with respect
to the whole parameter pytree).

Global: Sobol' first-order S_i and total ST_i indices over the ranges in
:data:`SOBOL_RANGES`, estimated from N(d + 2) runs on the Saltelli design (matrices A, B and
A with column i from B), with Saltelli et al. (2010, Comput. Phys. Commun. 181:259) for S_i
and Jansen (1999) for ST_i. Samples are uniform within the ranges, from a seeded generator.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from . import limits
from .batch import get_leaf, run_batch
from .config import SimConfig
from .driveline import check_step
from .params import SUBSYSTEMS, ParameterError, Params, validate
from .pressure import as_profile
from .simulate import rollout
from .thermal import thermal_plan

__all__ = ["elasticities", "scalar_parameter_paths", "saltelli_design", "sobol_indices", "sobol_budget", "sobol_study", "SOBOL_RANGES", "MAIN_METRICS"]

MAIN_METRICS = ("friction_work_J", "peak_jerk_rad_s3", "engagement_time_s", "peak_temperature_C")

# Ranges of the global study: ±10 % about the default set for the calibrated and estimated
# quantities that matter most, the input speed over the paper's sweep range.
SOBOL_RANGES = {
    "engine.speed_rpm": (4500.0, 6500.0, "input speed around the paper's 6000 r/min"),
    "clutch.mu_static": (0.2772, 0.3388, "±10 % of the calibrated 0.308"),
    "clutch.mu_coulomb": (0.2204, 0.2694, "±10 % of the calibrated 0.2449"),
    "fan.inertia_kg_m2": (0.549, 0.671, "±10 % of the paper's 0.61 kg·m²"),
    "shafts.output_stiffness_Nm_rad": (9639.0, 11781.0, "±10 % of the calibrated 10710 N·m/rad"),
    "thermal.heat_partition": (0.2736, 0.3344, "±10 % of the calibrated 0.304"),
    "thermal.thickness_m": (0.0153, 0.0187, "±10 % of the calibrated 17.0 mm"),
}


def scalar_parameter_paths(params: Params) -> list[str]:
    """Every scalar (non-table, non-static) parameter, as 'subsystem.field'."""
    out = []
    for name in SUBSYSTEMS:
        for f in dataclasses.fields(getattr(params, name)):
            if not f.metadata.get("static") and not f.metadata.get("table"):
                out.append(f"{name}.{f.name}")
    return out


def _metric(result, name):
    if hasattr(result.metrics, name):
        return getattr(result.metrics, name)
    return getattr(result.thermal.metrics, name)


def elasticities(params: Params, profile="sigmoid", config: SimConfig | None = None, metrics=MAIN_METRICS) -> dict:
    """``{metric: {parameter path: elasticity}}``, one reverse-mode pass per metric.

    A parameter that is zero has elasticity 0 (its relative change is undefined)."""
    config = config or SimConfig(snapshot_times_s=())
    validate(params)
    check_step(params, config)
    profile = as_profile(profile)
    plan = thermal_plan(params, config)
    paths = scalar_parameter_paths(params)
    out = {}
    for name in metrics:
        value, grads = jax.value_and_grad(lambda p, name=name: _metric(rollout(p, profile, config, plan), name))(params)
        value = float(value)
        if value == 0 or not np.isfinite(value):
            raise ParameterError(f"metric {name} = {value} at the base point: its elasticities are undefined")
        out[name] = {}
        for path in paths:
            p = float(get_leaf(params, profile, path))
            g = float(get_leaf(grads, profile, path))
            out[name][path] = g * p / value
    return out


def saltelli_design(ranges: dict, n: int, seed: int = 0):
    """Matrices A, B (n × d) uniform in the ranges, and AB (d, n, d): A with column i from B."""
    rng = np.random.default_rng(seed)
    lo = np.array([r[0] for r in ranges.values()])
    hi = np.array([r[1] for r in ranges.values()])
    d = len(lo)
    a = lo + (hi - lo) * rng.random((n, d))
    b = lo + (hi - lo) * rng.random((n, d))
    ab = np.repeat(a[None], d, axis=0)
    for i in range(d):
        ab[i, :, i] = b[:, i]
    return a, b, ab


def sobol_indices(f_a, f_b, f_ab):
    """First-order and total indices from model outputs on A (n,), B (n,), AB (d, n).

    The outputs are centred on the mean of A and B first. That leaves both estimators'
    expectations unchanged, but without it the first-order estimator's variance grows with
    the square of the output's mean: a metric such as W_f ≈ 1.4e5 J that varies by ±20 %
    gave first-order indices of −3.7 from 16 base samples."""
    f_a, f_b, f_ab = np.asarray(f_a), np.asarray(f_b), np.asarray(f_ab)
    mean = np.mean(np.concatenate([f_a, f_b]))
    f_a, f_b, f_ab = f_a - mean, f_b - mean, f_ab - mean
    var = np.var(np.concatenate([f_a, f_b]), ddof=1)
    first = np.mean(f_b[None] * (f_ab - f_a[None]), axis=1) / var
    total = 0.5 * np.mean((f_a[None] - f_ab) ** 2, axis=1) / var
    return first, total


def sobol_budget(
    params: Params, config: SimConfig, n: int, ranges=None, chunk_size: int = 32, runs_option: str = "n", chunk_option: str = "chunk_size"
) -> dict:
    """Check that a Sobol' study of ``n`` base samples (n·(d + 2) runs) fits this machine's
    memory and time (:func:`clutchjax.limits.check_budget`), before any of it runs; returns
    the estimate. ``runs_option`` and ``chunk_option`` name ``n`` and the chunk in messages."""
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 2:
        raise ParameterError(f"{runs_option} = {n!r} must be a whole number of base samples >= 2")
    runs = n * (len(ranges or SOBOL_RANGES) + 2)
    limits.check_grid(config)  # before the thermal plan builds the grid
    return limits.check_budget(
        config,
        thermal_plan(params, config),
        runs=runs,
        chunk=min(chunk_size, runs),
        chunk_option=chunk_option,
        runs_option=f"{runs_option} = {n}",
        runs_per_unit=runs // n,
    )


def sobol_study(
    params: Params,
    profile="sigmoid",
    config: SimConfig | None = None,
    n: int = 64,
    ranges=None,
    metrics=MAIN_METRICS,
    seed: int = 0,
    chunk_size: int = 32,
    progress=None,
    out=None,
    runs_option: str = "n",
) -> dict:
    """Sobol' indices of ``metrics`` over ``ranges`` from N(d + 2) batched runs; the
    estimates for N/4, N/2 and N are returned too, to show their convergence.
    ``runs_option`` names N in the message when the runs would not fit this machine."""
    ranges = ranges or SOBOL_RANGES
    config = config or SimConfig(snapshot_times_s=())
    sobol_budget(params, config, n, ranges, chunk_size, runs_option)  # before the design matrices are allocated
    a, b, ab = saltelli_design(ranges, n, seed)
    d = a.shape[1]
    design = np.concatenate([a, b, ab.reshape(d * n, d)], axis=0)
    samples = {path: design[:, j] for j, path in enumerate(ranges)}
    res = run_batch(params, profile, config, samples, chunk_size, progress=progress, out=out, runs_option=f"{runs_option} = {n}", runs_per_unit=d + 2)
    study = {"parameters": list(ranges), "n": n, "runs": design.shape[0], "metrics": {}}
    for name in metrics:
        y = res.metrics[name]
        f_a, f_b, f_ab = y[:n], y[n : 2 * n], y[2 * n :].reshape(d, n)
        conv = {}
        for m in sorted({max(8, n // 4), max(8, n // 2), n}):
            s1, st = sobol_indices(f_a[:m], f_b[:m], f_ab[:, :m])
            conv[m] = {"first": s1.tolist(), "total": st.tolist()}
        study["metrics"][name] = {"first": conv[n]["first"], "total": conv[n]["total"], "convergence": conv}
    return study


def ishigami(x, a=7.0, b=0.1):
    """The Ishigami function on [−π, π]³, whose Sobol' indices are known in closed form."""
    x = jnp.asarray(x)
    return jnp.sin(x[..., 0]) + a * jnp.sin(x[..., 1]) ** 2 + b * x[..., 2] ** 4 * jnp.sin(x[..., 0])


def ishigami_indices(a=7.0, b=0.1):
    """Exact (first, total) indices of :func:`ishigami`."""
    pi = np.pi
    v1 = 0.5 * (1 + b * pi**4 / 5) ** 2
    v2 = a**2 / 8
    v13 = b**2 * pi**8 * (1 / 18 - 1 / 50)
    var = v1 + v2 + v13
    return np.array([v1, v2, 0.0]) / var, np.array([v1 + v13, v2, v13]) / var
