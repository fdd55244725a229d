"""Sensitivity studies: local elasticities by reverse mode, global Sobol' indices by
Saltelli sampling through the batched runner.

Local: the normalised elasticity ∂ln m / ∂ln p = (p/m)·∂m/∂p of every metric m with respect
to every scalar parameter p, from one reverse-mode pass over all the metrics together
(``jax.jacrev`` of the vector of metrics with respect to the whole parameter pytree: one
forward pass, its tape shared by one backward pass per metric, vectorised).

Global: Sobol' first-order S_i and total ST_i indices over ranges of the inputs, estimated
from N(d + 2) runs on the Saltelli design (matrices A, B and A with column i from B), with
Saltelli et al. (2010, Comput. Phys. Commun. 181:259) for S_i and Jansen (1999) for ST_i.

- Ranges: by default relative spreads (±10 %) around the parameter set that is studied
  (:func:`relative_ranges`, the input speed included), clipped to the valid ranges of
  :func:`clutchjax.model.params.parameter_ranges`; or read from a TOML file (:func:`load_ranges`).
  :data:`SOBOL_RANGES` (fixed ranges around the built-in set) stays for reference.
- Samples: A and B are the two halves of one scrambled Sobol' sequence in 2d dimensions
  (quasi-Monte Carlo, ``scipy.stats.qmc.Sobol``, seeded), which converges faster than
  pseudo-random samples (``sampling="random"``, the former design). Its balance properties
  hold for N a power of two: any other N is kept (it is the number of runs asked for and
  budgeted), the design is the first N points of the next power of two, and the study says
  so in its ``warnings``.
- Uncertainty: 95 % bootstrap percentile intervals (B = 1000 resamples of the N base rows,
  seeded) for every S_i and ST_i. A study warns (its ``warnings`` list, and
  :class:`SobolAccuracyWarning` through :mod:`warnings`) when an interval is wider than its
  index (and than :data:`WIDE_INTERVAL`), or when an index lies outside [0, 1] beyond its
  interval: too few base samples to read the indices.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import os
import time
import warnings
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from ..sim import limits
from ..io.batch import METRIC_NAMES, get_leaf, run_batch, set_leaf
from ..io.files import data_file_format, file_message, read_data_file
from ..model.config import SimConfig
from ..model.driveline import check_step
from ..model.params import SUBSYSTEMS, ParameterError, Params, parameter_ranges, validate
from ..model.pressure import as_profile
from ..sim.results import Metrics
from ..sim.simulate import rollout
from ..model.thermal import thermal_plan

__all__ = [
    "elasticities",
    "scalar_parameter_paths",
    "saltelli_design",
    "sobol_indices",
    "bootstrap_intervals",
    "sobol_estimates",
    "sobol_budget",
    "sobol_study",
    "relative_ranges",
    "load_ranges",
    "check_ranges",
    "SobolAccuracyWarning",
    "SOBOL_RANGES",
    "DEFAULT_SOBOL_PATHS",
    "MAIN_METRICS",
]

MAIN_METRICS = ("friction_work_J", "peak_jerk_rad_s3", "engagement_time_s", "peak_temperature_C")

# Fixed ranges about the built-in set, kept for reference and for studies that want them
# (``ranges=SOBOL_RANGES``): ±10 % for the calibrated and estimated quantities that matter
# most, the input speed over the paper's sweep range. The default of a study is
# :func:`relative_ranges` around the parameter set it is given, over the same paths. They
# hold, for each of MAIN_METRICS, the three continuous parameters of largest |elasticity|
# on the built-in case (tests/test_sensitivity.py checks it): r2 and P_max among them.
SOBOL_RANGES = {
    "engine.speed_rpm": (4500.0, 6500.0, "input speed around the paper's 6000 r/min"),
    "clutch.mu_static": (0.2772, 0.3388, "±10 % of the calibrated 0.308"),
    "clutch.mu_coulomb": (0.2204, 0.2694, "±10 % of the calibrated 0.2449"),
    "fan.inertia_kg_m2": (0.549, 0.671, "±10 % of the paper's 0.61 kg·m²"),
    "shafts.output_stiffness_Nm_rad": (9639.0, 11781.0, "±10 % of the calibrated 10710 N·m/rad"),
    "thermal.heat_partition": (0.2736, 0.3344, "±10 % of the calibrated 0.304"),
    "thermal.thickness_m": (0.0153, 0.0187, "±10 % of the calibrated 17.0 mm"),
    "clutch.pressure_max_Pa": (0.9e6, 1.1e6, "±10 % of the paper's 1 MPa"),
    "clutch.radius_outer_m": (0.09, 0.11, "±10 % of the estimated 0.10 m"),
}
DEFAULT_SOBOL_PATHS = tuple(SOBOL_RANGES)

CONFIDENCE = 0.95  #: level of the bootstrap intervals
RESAMPLES = 1000  #: bootstrap resamples of the N base rows
WIDE_INTERVAL = 0.1  #: an interval narrower than this (an index known to ±0.05) is never called too wide, however small the index


_DRIVELINE_METRICS = tuple(f.name for f in dataclasses.fields(Metrics))


class SobolAccuracyWarning(UserWarning):
    """Sobol' indices that their bootstrap intervals say cannot be read at this N."""


# ---- ranges --------------------------------------------------------------------------------


def check_spread(spread, name="spread"):
    """``spread`` as a float, checked to be a relative spread in (0, 1) (``name`` is what
    the :class:`ParameterError` calls it)."""
    if isinstance(spread, bool) or not isinstance(spread, (int, float, np.integer, np.floating)) or not (0 < float(spread) < 1):
        raise ParameterError(f"{name} = {spread!r} must be a relative spread in (0, 1), e.g. 0.1 for ±10 %")
    return float(spread)


def _valid_range(path: str, where: str) -> dict:
    r = parameter_ranges().get(path)
    if r is None:
        raise ParameterError(f"{where}: {path!r} names no parameter (use 'subsystem.field', see `clutchjax params`)")
    if r["kind"] != "scalar":
        raise ParameterError(f"{where}: {path!r} is a {r['kind']} parameter; only scalar parameters can be varied")
    if r["whole"]:
        raise ParameterError(f"{where}: {path!r} is a count (a whole number); it cannot be sampled over a continuous range")
    return r


def range_text(r) -> str:
    return f"{'(' if r['lo_open'] else '['}{r['lo']:g}, {r['hi']:g}{')' if r['hi_open'] else ']'}"


def _inside(x, r) -> bool:
    lo_ok = x > r["lo"] if r["lo_open"] else x >= r["lo"]
    hi_ok = x < r["hi"] if r["hi_open"] else x <= r["hi"]
    return bool(lo_ok and hi_ok)


def _clip(x, r):
    """``x`` moved into the valid range ``r`` (just inside an open bound)."""
    if not _inside(x, r) and x <= r["lo"]:
        return float(np.nextafter(r["lo"], np.inf)) if r["lo_open"] else float(r["lo"])
    if not _inside(x, r) and x >= r["hi"]:
        return float(np.nextafter(r["hi"], -np.inf)) if r["hi_open"] else float(r["hi"])
    return float(x)


def relative_ranges(params: Params, spread: float = 0.1, paths=DEFAULT_SOBOL_PATHS) -> dict:
    """``{path: (lo, hi, why)}``: ``value × (1 ∓ spread)`` around the values in ``params``
    (the input speed ``engine.speed_rpm`` included), clipped to each parameter's valid range
    (:func:`clutchjax.model.params.parameter_ranges`; ``why`` says when it was)."""
    spread = check_spread(spread)
    validate(params)
    if isinstance(paths, str) or not paths:
        raise ParameterError(f"paths = {paths!r} must be a non-empty sequence of 'subsystem.field' paths")
    out = {}
    for path in paths:
        r = _valid_range(path, "relative_ranges")
        value = float(get_leaf(params, None, path))
        if value == 0:
            raise ParameterError(f"{path} = 0: a relative spread about 0 is empty; give its range as lo and hi (load_ranges)")
        lo, hi = sorted((value * (1 - spread), value * (1 + spread)))
        clo, chi = _clip(lo, r), _clip(hi, r)
        unit = "" if r["unit"] == "-" else f" {r['unit']}"
        why = f"±{100 * spread:g} % of {value:g}{unit}"
        if (clo, chi) != (lo, hi):
            why += f", clipped to the valid range {range_text(r)}"
        if not clo < chi:
            raise ParameterError(f"{path} = {value:g}: ±{100 * spread:g} % leaves nothing inside the valid range {range_text(r)}")
        out[path] = (clo, chi, why)
    return out


_RANGE_KEYS = ({"rel"}, {"lo", "hi"})


def load_ranges(path: str | os.PathLike, params: Params) -> dict:
    """The Sobol' ranges in a TOML file, ``{path: (lo, hi, why)}``: a table ``[ranges]``
    whose entries are ``"clutch.mu_static" = { rel = 0.15 }`` (±15 % of the value in
    ``params``) or ``"engine.speed_rpm" = { lo = 4000, hi = 6500 }``, each optionally with
    ``why = "..."``. The file lists exactly the inputs that vary; the others keep their
    values in ``params``. An unknown path, a bad key, ``lo >= hi``, a bound outside the
    parameter's valid range or a spread outside (0, 1) is a :class:`ParameterError` that
    names the file and the entry."""
    path = Path(path)
    name = str(path)
    data_file_format(path, "ranges file", ("toml",), "use .toml")
    data = read_data_file(path, "ranges file", "toml", needs=2)

    def fail(what):
        return ParameterError(file_message(what, name))

    extra = sorted(set(data) - {"ranges"})
    if extra:
        raise fail(f"{name}: unknown table or key {extra[0]!r}; the file holds one table [ranges]")
    table = data.get("ranges")
    if not isinstance(table, dict) or not table:
        raise fail(f'{name}: no [ranges] table with at least one entry, e.g. "clutch.mu_static" = {{ rel = 0.15 }}')
    validate(params)
    out = {}
    for key, entry in table.items():
        where = f'{name}: ranges."{key}"'
        r = _valid_range(key, where)
        if not isinstance(entry, dict):
            raise fail(f"{where} = {entry!r} must be a table {{ rel = ... }} or {{ lo = ..., hi = ... }}")
        why = entry.get("why")
        keys = set(entry) - {"why"}
        if why is not None and not isinstance(why, str):
            raise fail(f"{where}.why = {why!r} must be a string")
        if keys not in _RANGE_KEYS:
            raise fail(f"{where} has keys {sorted(entry)}; give either rel (a relative spread) or lo and hi (bounds), and optionally why")
        for k in sorted(keys):
            v = entry[k]
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise fail(f"{where}.{k} = {v!r} must be a finite number")
        if keys == {"rel"}:
            try:
                check_spread(entry["rel"], f"{where}.rel")
            except ParameterError as e:
                raise fail(str(e)) from None
            try:
                lo, hi, auto = relative_ranges(params, float(entry["rel"]), (key,))[key]
            except ParameterError as e:
                raise fail(f"{where}: {e}") from None
            out[key] = (lo, hi, why or auto)
            continue
        lo, hi = float(entry["lo"]), float(entry["hi"])
        if not lo < hi:
            raise fail(f"{where}: lo = {lo:g} must be below hi = {hi:g}")
        for k, v in (("lo", lo), ("hi", hi)):
            if not _inside(v, r):
                raise fail(f"{where}.{k} = {v:g} is outside the valid range {range_text(r)} of {key} ({r['unit']})")
        out[key] = (lo, hi, why or f"{lo:g} to {hi:g} (from {name})")
    return out


def check_ranges(params: Params, ranges: dict, profile="sigmoid", config: SimConfig | None = None) -> dict:
    """``ranges`` as ``{path: (lo, hi, why)}`` of floats, checked: each path a parameter or
    profile leaf, ``lo < hi``, finite, and the parameter set valid (and, with ``config``,
    its time step stable) with each input at either end of its range."""
    if not isinstance(ranges, dict) or not ranges:
        raise ParameterError("ranges must be a non-empty dict {path: (lo, hi, why)}")
    profile = as_profile(profile)
    out = {}
    for path, r in ranges.items():
        get_leaf(params, profile, path)
        if isinstance(r, (str, bytes)) or not hasattr(r, "__len__") or len(r) not in (2, 3):
            raise ParameterError(f"ranges[{path!r}] = {r!r} must be (lo, hi) or (lo, hi, why)")
        try:
            lo, hi = float(r[0]), float(r[1])
        except (TypeError, ValueError):
            raise ParameterError(f"ranges[{path!r}] = {r!r}: lo and hi must be numbers") from None
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
            raise ParameterError(f"ranges[{path!r}] = ({lo:g}, {hi:g}) must be finite with lo < hi")
        why = str(r[2]) if len(r) == 3 else ""
        for end in (lo, hi):
            try:
                _check_at(params, profile, {path: end}, config)
            except ParameterError as e:
                raise ParameterError(f"ranges[{path!r}] = ({lo:g}, {hi:g}): at {end:g}, {e}") from None
        out[path] = (lo, hi, why)
    _check_joint_corners(params, profile, out, config)
    return out


def _check_at(params, profile, values: dict, config):
    """``params`` with the inputs ``values`` ({path: value}) set is valid (and, with
    ``config``, its time step stable): the :class:`ParameterError` otherwise."""
    p, q = params, profile
    for path, v in values.items():
        p, q = set_leaf(p, q, path, v)
    validate(p)
    if config is not None:
        check_step(p, config)


# Parameters whose valid values depend on each other (r1 < r2, the thickness against the ring
# width): a box of their ranges is valid only if each of its corners is.
JOINT_PATHS = ("clutch.radius_inner_m", "clutch.radius_outer_m", "thermal.thickness_m")


def _check_joint_corners(params, profile, ranges, config):
    """Every corner of the box of the :data:`JOINT_PATHS` in ``ranges`` (the others at their
    values) is a valid parameter set: the samples fill the box, and a corner that is not a
    clutch (r1 ≥ r2) would otherwise be found only after the elasticities, among the runs."""
    joint = [k for k in JOINT_PATHS if k in ranges]
    if len(joint) < 2:
        return
    for corner in itertools.product(*((ranges[k][0], ranges[k][1]) for k in joint)):
        try:
            _check_at(params, profile, dict(zip(joint, corner)), config)
        except ParameterError as e:
            given = ", ".join(f"{k} = ({ranges[k][0]:g}, {ranges[k][1]:g})" for k in joint)
            at = ", ".join(f"{k} = {v:g}" for k, v in zip(joint, corner))
            raise ParameterError(f"ranges {given} together: the samples fill their box, and at its corner {at}: {e}") from None


def scalar_parameter_paths(params: Params) -> list[str]:
    """Every scalar (non-table, non-static) parameter, as 'subsystem.field'."""
    out = []
    for name in SUBSYSTEMS:
        for f in dataclasses.fields(getattr(params, name)):
            if not f.metadata.get("static") and not f.metadata.get("table"):
                out.append(f"{name}.{f.name}")
    return out


# ---- local: elasticities -------------------------------------------------------------------


def metric_value(result, name):
    """The metric ``name`` of a rollout ``result``: a driveline metric, else a thermal one."""
    if hasattr(result.metrics, name):
        return getattr(result.metrics, name)
    return getattr(result.thermal.metrics, name)


def check_metrics(metrics, config: SimConfig) -> tuple:
    """``metrics`` as a tuple of metric names, each one a batched run returns with ``config``."""
    if isinstance(metrics, str) or not metrics:
        raise ParameterError(f"metrics = {metrics!r} must be a non-empty sequence of metric names")
    metrics = tuple(metrics)
    for name in metrics:
        if name not in METRIC_NAMES:
            raise ParameterError(f"metric {name!r} is not one of {', '.join(METRIC_NAMES)}")
        if not config.thermal and name not in _DRIVELINE_METRICS:
            raise ParameterError(f"metric {name!r} needs the thermal field (config.thermal = False)")
    if len(set(metrics)) != len(metrics):
        raise ParameterError(f"metrics = {metrics!r} names a metric twice")
    return metrics


def elasticity_pass(params, profile, config, metrics, progress=None):
    """The one reverse-mode pass behind :func:`elasticities`, with what it also measures:
    ``(values {metric: value at the base point}, table {metric: {path: elasticity}},
    {"compile_s", "run_s"})``."""
    config = config or SimConfig(snapshot_times_s=())
    validate(params)
    check_step(params, config)
    metrics = check_metrics(metrics, config)
    profile = as_profile(profile)
    limits.check_grid(config)
    plan = thermal_plan(params, config)
    paths = scalar_parameter_paths(params)
    say = progress or (lambda m: None)

    def vector(p):
        r = rollout(p, profile, config, plan)
        v = jnp.stack([jnp.asarray(metric_value(r, name), dtype=jnp.result_type(float)) for name in metrics])
        return v, v

    say(f"elasticities: compiling one reverse pass over {len(metrics)} metrics")
    t0 = time.perf_counter()
    compiled = jax.jit(jax.jacrev(vector, has_aux=True)).lower(params).compile()
    compile_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    grads, values = jax.block_until_ready(compiled(params))
    run_s = time.perf_counter() - t0
    say(f"elasticities: {len(metrics)} metrics x {len(paths)} parameters in {run_s:.1f} s (+ {compile_s:.1f} s compilation)")
    values = np.asarray(values, dtype=float)
    out, vals = {}, {}
    for k, name in enumerate(metrics):
        value = float(values[k])
        if value == 0 or not np.isfinite(value):
            raise ParameterError(f"metric {name} = {value} at the base point: its elasticities are undefined")
        vals[name] = value
        out[name] = {}
        for path in paths:
            p = float(get_leaf(params, profile, path))
            g = float(np.asarray(get_leaf(grads, profile, path))[k])
            out[name][path] = g * p / value
    return vals, out, {"compile_s": compile_s, "run_s": run_s}


def elasticities(params: Params, profile="sigmoid", config: SimConfig | None = None, metrics=MAIN_METRICS, *, progress=None) -> dict:
    """``{metric: {parameter path: elasticity}}`` from one reverse-mode pass over all the
    metrics (``jax.jacrev``); ``progress`` receives a line before the compilation and one
    with the timings. A parameter that is zero has elasticity 0 (its relative change is
    undefined)."""
    return elasticity_pass(params, profile, config, metrics, progress)[1]


# ---- global: Sobol' indices ----------------------------------------------------------------


def _unit_sobol(n: int, dims: int, seed: int) -> np.ndarray:
    """The first ``n`` points of a scrambled Sobol' sequence in ``dims`` dimensions, from a
    sequence of the next power of two (scipy warns on other lengths; the prefix is kept)."""
    from scipy.stats import qmc

    try:
        engine = qmc.Sobol(d=dims, scramble=True, rng=seed)
    except TypeError:  # scipy < 1.15
        engine = qmc.Sobol(d=dims, scramble=True, seed=seed)
    return engine.random_base2(max(0, math.ceil(math.log2(n))))[:n]


def saltelli_design(ranges: dict, n: int, seed: int = 0, *, sampling: str = "sobol"):
    """Matrices A, B (n × d) in the ranges, and AB (d, n, d): A with column i from B.

    ``sampling="sobol"``: A and B are the two halves (columns 0..d-1 and d..2d-1) of a
    scrambled Sobol' sequence in 2d dimensions, seeded (best for n a power of two; other n
    take the first n points). ``sampling="random"``: uniform pseudo-random samples from
    ``numpy.random.default_rng(seed)`` (the former design)."""
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ParameterError(f"n = {n!r} must be a whole number of base samples >= 1")
    lo = np.array([r[0] for r in ranges.values()], dtype=float)
    hi = np.array([r[1] for r in ranges.values()], dtype=float)
    d = len(lo)
    if sampling == "sobol":
        u = _unit_sobol(int(n), 2 * d, int(seed))
        ua, ub = u[:, :d], u[:, d:]
    elif sampling == "random":
        rng = np.random.default_rng(seed)
        ua, ub = rng.random((n, d)), rng.random((n, d))
    else:
        raise ParameterError(f"sampling = {sampling!r} must be 'sobol' (scrambled Sobol' sequence) or 'random'")
    a = lo + (hi - lo) * ua
    b = lo + (hi - lo) * ub
    ab = np.repeat(a[None], d, axis=0)
    for i in range(d):
        ab[i, :, i] = b[:, i]
    return a, b, ab


def _estimate(f_a, f_b, f_ab):
    """First-order and total indices along the last axis (leading axes are resamples)."""
    mean = np.asarray(0.5 * (np.mean(f_a, axis=-1) + np.mean(f_b, axis=-1)))
    n = f_a.shape[-1]
    both = np.concatenate([f_a, f_b], axis=-1)
    var = np.sum((both - mean[..., None]) ** 2, axis=-1) / (2 * n - 1)
    with np.errstate(divide="ignore", invalid="ignore"):
        first = np.mean((f_b - mean[..., None])[None] * (f_ab - f_a[None]), axis=-1) / var
        total = 0.5 * np.mean((f_a[None] - f_ab) ** 2, axis=-1) / var
    ok = var > 0
    return np.where(ok, first, np.nan), np.where(ok, total, np.nan)


def sobol_indices(f_a, f_b, f_ab):
    """First-order and total indices from model outputs on A (n,), B (n,), AB (d, n).

    The outputs are centred on the mean of A and B first. That leaves both estimators'
    expectations unchanged, but without it the first-order estimator's variance grows with
    the square of the output's mean: a metric such as W_f ≈ 1.4e5 J that varies by ±20 %
    gave first-order indices of −3.7 from 16 base samples. An output that does not vary
    gives NaN."""
    f_a, f_b, f_ab = np.asarray(f_a, dtype=float), np.asarray(f_b, dtype=float), np.asarray(f_ab, dtype=float)
    return _estimate(f_a, f_b, f_ab)


def bootstrap_intervals(f_a, f_b, f_ab, resamples: int = RESAMPLES, confidence: float = CONFIDENCE, seed: int = 0):
    """Bootstrap percentile intervals ``(first (d, 2), total (d, 2))`` of the indices of
    :func:`sobol_indices`: ``resamples`` draws of the n base rows with replacement (a row
    carries its A, B and AB outputs together), seeded."""
    if isinstance(resamples, bool) or not isinstance(resamples, (int, np.integer)) or resamples < 10:
        raise ParameterError(f"resamples = {resamples!r} must be a whole number >= 10")
    if not (0 < confidence < 1):
        raise ParameterError(f"confidence = {confidence!r} must be in (0, 1), e.g. 0.95")
    f_a, f_b, f_ab = np.asarray(f_a, dtype=float), np.asarray(f_b, dtype=float), np.asarray(f_ab, dtype=float)
    d, n = f_ab.shape
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, n, size=(int(resamples), n))
    block = max(1, 4_000_000 // max(1, d * n))  # bounds the (d, block, n) temporaries
    firsts, totals = [], []
    for s in range(0, int(resamples), block):
        i = idx[s : s + block]
        fi, ti = _estimate(f_a[i], f_b[i], f_ab[:, i])
        firsts.append(fi)
        totals.append(ti)
    first, total = np.concatenate(firsts, axis=1), np.concatenate(totals, axis=1)
    q = [50 * (1 - confidence), 50 * (1 + confidence)]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN rows (an output that does not vary)
        return np.nanpercentile(first, q, axis=1).T, np.nanpercentile(total, q, axis=1).T


def _flagged(kind, parameters, values, ci):
    wide, outside = [], []
    for p, v, (lo, hi) in zip(parameters, values, ci):
        text = f"{kind}({p}) = {v:.2f} [{lo:.2f}, {hi:.2f}]"
        if not np.isfinite(v):
            continue
        if hi - lo > max(abs(v), WIDE_INTERVAL):
            wide.append(text)
        if hi < 0 or lo > 1:
            outside.append(text)
    return wide, outside


def accuracy_warnings(metric, parameters, n, first, first_ci, total, total_ci, confidence):
    """The warning (a list of at most one line) that the Sobol' indices of ``metric`` cannot
    be read at ``n`` base samples: an interval wider than its index, an index outside [0, 1]
    beyond its interval, or an output that does not vary; ``[]`` when they can be read."""
    if not np.all(np.isfinite(first)):
        return [f"{metric}: the output does not vary over the ranges; its Sobol' indices are undefined"]
    w1, o1 = _flagged("S", parameters, first, first_ci)
    w2, o2 = _flagged("ST", parameters, total, total_ci)
    wide, outside = w1 + w2, o1 + o2
    if not wide and not outside:
        return []
    bad = len(set(wide) | set(outside))
    parts = []
    if wide:
        parts.append(f"{len(wide)} with a {100 * confidence:g} % interval wider than the index ({'; '.join(wide[:3])}{'; ...' if len(wide) > 3 else ''})")
    if outside:
        parts.append(f"{len(outside)} outside [0, 1] beyond the interval ({'; '.join(outside[:3])}{'; ...' if len(outside) > 3 else ''})")
    return [f"{metric}: {bad} of {2 * len(parameters)} Sobol' indices cannot be read at N = {n} base samples: " + ", ".join(parts) + "; use more samples"]


def _convergence_sizes(n: int) -> list[int]:
    """Base-sample counts of the convergence estimates: powers of two from max(4, n/16) below n, and n."""
    sizes, m = [], 4
    while m < n:
        if m >= n // 16:
            sizes.append(m)
        m *= 2
    return sizes + [n]


def sample_count_note(n: int, sampling: str = "sobol") -> list[str]:
    """The warning for a Sobol'-sequence design of ``n`` base samples that is not a power of two."""
    if sampling != "sobol" or n & (n - 1) == 0:
        return []
    lower, upper = 2 ** int(math.floor(math.log2(n))), 2 ** int(math.ceil(math.log2(n)))
    return [f"N = {n} base samples is not a power of two: the Sobol' points lose their balance (use {lower} or {upper})"]


def sobol_estimates(y, parameters, n: int, *, metric: str = "output", resamples: int = RESAMPLES, confidence: float = CONFIDENCE, seed: int = 0):
    """Indices, intervals and convergence of one output ``y`` over the Saltelli design rows
    ``[A; B; AB_1; ...; AB_d]`` (length n(d + 2)): returns ``(entry, warnings)``, ``entry``
    with ``first``, ``total``, ``first_ci``, ``total_ci`` (lists, ``[lo, hi]`` per input)
    and ``convergence`` ({m: the same for the first m base rows}, m from
    :func:`_convergence_sizes`)."""
    y = np.asarray(y, dtype=float)
    d = len(parameters)
    if y.shape != (n * (d + 2),):
        raise ParameterError(f"outputs of {metric} have shape {y.shape}, expected ({n * (d + 2)},) = n (d + 2)")
    f_a, f_b, f_ab = y[:n], y[n : 2 * n], y[2 * n :].reshape(d, n)
    conv = {}
    for m in _convergence_sizes(n):
        s1, st = sobol_indices(f_a[:m], f_b[:m], f_ab[:, :m])
        c1, ct = bootstrap_intervals(f_a[:m], f_b[:m], f_ab[:, :m], resamples, confidence, seed)
        conv[m] = {"first": s1.tolist(), "total": st.tolist(), "first_ci": c1.tolist(), "total_ci": ct.tolist()}
    entry = {k: conv[n][k] for k in ("first", "total", "first_ci", "total_ci")}
    entry["convergence"] = conv
    first, total = np.array(entry["first"]), np.array(entry["total"])
    notes = accuracy_warnings(metric, list(parameters), n, first, entry["first_ci"], total, entry["total_ci"], confidence)
    return entry, notes


def sobol_budget(
    params: Params, config: SimConfig, n: int, ranges=None, chunk_size: int = 32, runs_option: str = "n", chunk_option: str = "chunk_size"
) -> dict:
    """Check that a Sobol' study of ``n`` base samples (n·(d + 2) runs) fits this machine's
    memory and time (:func:`clutchjax.sim.limits.check_budget`), before any of it runs; returns
    the estimate. ``runs_option`` and ``chunk_option`` name ``n`` and the chunk in messages."""
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 2:
        raise ParameterError(f"{runs_option} = {n!r} must be a whole number of base samples >= 2")
    runs = n * (len(ranges or DEFAULT_SOBOL_PATHS) + 2)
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
    n: int = 128,
    ranges=None,
    metrics=MAIN_METRICS,
    seed: int = 0,
    chunk_size: int = 32,
    progress=None,
    out=None,
    runs_option: str = "n",
    *,
    sampling: str = "sobol",
    resamples: int = RESAMPLES,
    confidence: float = CONFIDENCE,
    spread: float = 0.1,
) -> dict:
    """Sobol' indices of ``metrics`` over ``ranges`` from N(d + 2) batched runs, with
    bootstrap intervals and the estimates at smaller N (powers of two) to show their
    convergence. ``ranges`` default: :func:`relative_ranges` (±``spread``) around
    ``params``. ``runs_option`` names N in the message when the runs would not fit this
    machine.

    Returns ``{"parameters", "ranges", "n", "runs", "seed", "sampling", "confidence",
    "resamples", "metrics": {name: {"first", "total", "first_ci", "total_ci",
    "convergence"}}, "warnings"}``; each warning is also issued as a
    :class:`SobolAccuracyWarning`."""
    config = config or SimConfig(snapshot_times_s=())
    if not isinstance(config, SimConfig):
        raise ParameterError(f"config = {config!r} must be a clutchjax.SimConfig")
    validate(params)
    ranges = relative_ranges(params, spread) if ranges is None else check_ranges(params, ranges, profile)
    metrics = check_metrics(metrics, config)
    if sampling not in ("sobol", "random"):
        raise ParameterError(f"sampling = {sampling!r} must be 'sobol' (scrambled Sobol' sequence) or 'random'")
    sobol_budget(params, config, n, ranges, chunk_size, runs_option)  # before the design matrices are allocated
    a, b, ab = saltelli_design(ranges, n, seed, sampling=sampling)
    d = a.shape[1]
    design = np.concatenate([a, b, ab.reshape(d * n, d)], axis=0)
    samples = {path: design[:, j] for j, path in enumerate(ranges)}
    res = run_batch(params, profile, config, samples, chunk_size, progress=progress, out=out, runs_option=f"{runs_option} = {n}", runs_per_unit=d + 2)
    study = {
        "parameters": list(ranges),
        "ranges": {k: list(v) for k, v in ranges.items()},
        "n": n,
        "runs": design.shape[0],
        "seed": seed,
        "sampling": sampling,
        "confidence": confidence,
        "resamples": resamples,
        "metrics": {},
        "warnings": sample_count_note(n, sampling),
    }
    for name in metrics:
        entry, notes = sobol_estimates(res.metrics[name], list(ranges), n, metric=name, resamples=resamples, confidence=confidence, seed=seed)
        study["metrics"][name] = entry
        study["warnings"] += notes
    for note in study["warnings"]:
        warnings.warn(note, SobolAccuracyWarning, stacklevel=2)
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
