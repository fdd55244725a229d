"""Checks that hold under ``jit``/``vmap``/``grad``: the parameter ranges as a traced flag,
and the float32 precision warning of the non-traced entry points.

:func:`~clutchjax.model.params.validate` raises at the boundary, on concrete values; inside a
transformation the values are tracers and it skips them (a ``jax.vmap`` over
``clutch.mu_coulomb = 5.0`` runs). :func:`params_in_range` is the same test written in
``jax.numpy``: it returns a boolean array instead of raising, so it runs on tracers, and the
simulation reports it as ``Metrics.params_valid``, one flag per member of a batch. The
ranges are read from :func:`~clutchjax.model.params.parameter_ranges` (the table ``validate``
uses), open and closed ends as there.
"""

from __future__ import annotations

import dataclasses
import functools
import warnings

import jax
import jax.numpy as jnp
import numpy as np

from .params import MAX_THICKNESS_PER_WIDTH, ParameterError, Params, SUBSYSTEMS, parameter_ranges

__all__ = ["params_in_range", "params_in_range_by_field", "PrecisionWarning", "precision_tolerance_J", "warn_if_imprecise", "PRECISION_RTOL"]


@functools.lru_cache(maxsize=1)
def _increasing() -> frozenset:
    """The table fields that must be strictly increasing (from the fields' metadata: the
    flag ``validate`` reads; ``parameter_ranges`` does not list it)."""
    return frozenset(f"{name}.{f.name}" for name, cls in SUBSYSTEMS.items() for f in dataclasses.fields(cls) if f.metadata.get("increasing"))


def _inside(x, rng):
    """Elementwise: ``x`` finite and inside ``rng``, each end open or closed as in the table."""
    lo = x > rng["lo"] if rng["lo_open"] else x >= rng["lo"]
    hi = x < rng["hi"] if rng["hi_open"] else x <= rng["hi"]
    ok = jnp.isfinite(x) & lo & hi
    if rng.get("whole"):
        ok = ok & (x == jnp.round(x))
    return ok


def _as_array(value):
    # A table is a tuple of numbers (or of tracers); stack it along the last axis.
    if isinstance(value, (tuple, list)):
        return jnp.stack([jnp.asarray(v) for v in value], axis=-1)
    return jnp.asarray(value)


def params_in_range_by_field(params: Params) -> dict:
    """Per field, whether its value is valid: ``{"subsystem.field": bool array}`` (batch
    shape: the leading axes of the values; a table reduces over its entries), plus the
    cross-field rules ``"clutch.radius_outer_m > clutch.radius_inner_m"``,
    ``"thermal.thickness_m <= 10 (r2 - r1)"`` and ``"thermal.fade_factors length"``. The same
    rules as :func:`~clutchjax.model.params.validate`, in ``jax.numpy`` (traceable): a value is
    finite and inside its range (open or closed ends as listed by
    :func:`~clutchjax.model.params.parameter_ranges`), a count a whole number, an increasing table
    strictly increasing; a choice field (a static string) is checked in Python. Comparisons
    run in the values' dtype (in float32 a bound is rounded to float32 first)."""
    if not isinstance(params, Params):
        raise ParameterError(f"params must be a clutchjax.Params, got {type(params).__name__}")
    out = {}
    increasing = _increasing()
    for label, rng in parameter_ranges().items():
        sub, field = label.split(".")
        value = getattr(getattr(params, sub), field)
        if rng["kind"] == "choice":
            out[label] = jnp.asarray(isinstance(value, str) and value in rng["choices"])
            continue
        x = _as_array(value)
        if rng["kind"] == "table":
            ok = jnp.all(_inside(x, rng), axis=-1) & (x.shape[-1] >= 2)
            if label in increasing:
                ok = ok & jnp.all(jnp.diff(x, axis=-1) > 0, axis=-1)
        else:
            ok = _inside(x, rng)
        out[label] = ok
    c, th = params.clutch, params.thermal
    r1, r2 = jnp.asarray(c.radius_inner_m), jnp.asarray(c.radius_outer_m)
    out["clutch.radius_outer_m > clutch.radius_inner_m"] = r2 > r1
    out[f"thermal.thickness_m <= {MAX_THICKNESS_PER_WIDTH} (r2 - r1)"] = jnp.asarray(th.thickness_m) <= (r2 - r1) * MAX_THICKNESS_PER_WIDTH
    # the lengths are static shapes: known in Python even under a transformation
    out["thermal.fade_factors length"] = jnp.asarray(_as_array(th.fade_factors).shape[-1] == _as_array(th.fade_temperatures_C).shape[-1])
    return out


def params_in_range(params: Params):
    """Whether every parameter is valid (:func:`params_in_range_by_field`, all true): a
    boolean array (shape: the values' batch shape, () for one parameter set), traceable
    under ``jit``/``vmap``/``grad``. For concrete parameters it is true exactly when
    :func:`~clutchjax.model.params.validate` does not raise."""
    flags = list(params_in_range_by_field(params).values())
    return functools.reduce(jnp.logical_and, flags[1:], flags[0])


# ---- float32 precision -------------------------------------------------------------------

PRECISION_RTOL = 1e-6
"""The largest |energy_residual_J| accepted without a warning, relative to the engine work.

Measured on the paper case (3 s, dt 1e-4 s, the four strategies): in float64 the discrete
energy balance closes to 4e-8 … 1.5e-7 J (1e-13 of the engine work, 7.9e5 … 1.1e6 J); in
float32 the same runs leave 97 … 435 J (1e-4 … 5e-4 of it, 0.07 … 0.3 % of W_f). 1e-6 sits
six decades above float64 round-off and two below what float32 gives, so it flags a
float32 run whose balance (and hence W_f's third or fourth digit) is no longer trustworthy
and never a float64 one."""


class PrecisionWarning(UserWarning):
    """A run computed in float32 whose energy balance does not close within
    :data:`PRECISION_RTOL` of the engine work: enable ``jax_enable_x64``."""


def precision_tolerance_J(engine_work_J) -> float:
    """The tolerance on |energy_residual_J| [J]: :data:`PRECISION_RTOL` × |engine work|,
    at least 1e-6 J (a run with almost no engine work)."""
    return max(PRECISION_RTOL * abs(float(engine_work_J)), 1e-6)


def warn_if_imprecise(result, stacklevel: int = 3) -> None:
    """``warnings.warn`` a :class:`PrecisionWarning` when ``result`` was computed in float32
    (x64 off, or float32 parameters) and |energy_residual_J| exceeds
    :func:`precision_tolerance_J`. Does nothing for float64 results and for traced values
    (inside ``jit``/``vmap``/``grad`` nothing is known yet); a batch warns if any member does."""
    m = result.metrics
    residual, work = m.energy_residual_J, m.engine_work_J
    if isinstance(residual, jax.core.Tracer) or isinstance(work, jax.core.Tracer):
        return
    if jnp.result_type(residual) != jnp.float32:
        return
    residual, work = np.abs(np.asarray(residual, dtype=float)), np.abs(np.asarray(work, dtype=float))
    tol = np.maximum(PRECISION_RTOL * work, 1e-6)
    bad = residual > tol
    if np.any(bad):
        i = int(np.argmax(residual - tol))
        worst, limit = residual.ravel()[i], tol.ravel()[i]
        warnings.warn(
            f"the run was computed in float32 and its energy balance is off by {worst:.3g} J "
            f"(tolerance {limit:.3g} J = {PRECISION_RTOL:g} x the engine work): "
            "enable float64 with jax.config.update('jax_enable_x64', True) before creating the parameters",
            PrecisionWarning,
            stacklevel=stacklevel,
        )
