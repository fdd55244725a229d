"""Engagement pressure profiles P(t), paper Eq. 20 and Section 3.2.

A profile is a pytree whose numeric fields are differentiable, so gradients with respect to
a loading strategy's parameters flow through the simulation. :func:`pressure_Pa` evaluates
any profile and clips it to ``[0, P_max]``. The paper's four strategies are
:class:`Linear`, :class:`Sigmoid`, :class:`Exponential` and :class:`Quartic` with the
paper's coefficients as defaults; :func:`strategy` returns them by name. A user profile is
a :class:`Tabulated` curve (piecewise linear, differentiable in its times and its
pressures), a class of one's own (the profile protocol, below) or, slowest, any callable
``t -> P`` wrapped in :class:`FunctionProfile`.

**The profile protocol** (``docs/PROFILES.md``). A profile is any pytree with a method
``unclipped_Pa(self, t, p_max, xp=jnp)`` returning the pressure [Pa] at time ``t`` [s]
(``p_max`` [Pa] is ``clutch.pressure_max_Pa``; ``xp`` is ``jax.numpy``, or NumPy when the
library samples the curve outside JAX). Its array leaves are its parameters: the simulation
is compiled once per pytree structure (class, static fields, leaf shapes and dtypes) and
runs again for any values of the leaves without recompiling, and ``jax.grad``/``vmap`` act
on them. :func:`profile_pytree` makes a class such a pytree (a frozen dataclass whose fields
are leaves, except those named static), the mechanism of every profile here::

    @clutchjax.profile_pytree
    class TwoStage:
        knee_s: float = 0.4          # end of the first, steep stage [s]
        knee_Pa: float = 6e5         # pressure at the knee [Pa]
        end_s: float = 1.2           # full pressure reached [s]

        def unclipped_Pa(self, t, p_max, xp=jnp):
            first = self.knee_Pa * t / self.knee_s
            second = self.knee_Pa + (p_max - self.knee_Pa) * (t - self.knee_s) / (self.end_s - self.knee_s)
            return xp.where(t < self.knee_s, first, second)

The pressure is clipped to ``[0, P_max]`` by :func:`pressure_Pa` wherever the model reads
it, so ``unclipped_Pa`` need not clip. A plain callable, by contrast, is static: its
identity is part of the compiled program, so every new callable (a new lambda, a closure
over other numbers) compiles the whole simulation again; :func:`as_profile` wraps one in a
:class:`FunctionProfile` and warns (:class:`RecompileWarning`) the first time it sees it.

Two families are made for optimisation (beyond the paper), each linear in a parameter
vector kept in a box (``bounds()``, enforced by clipping, so an optimiser projects onto
it): :class:`Monotone`, a non-decreasing piecewise-linear curve with an optional actuator
rate limit built in, and :class:`Bernstein`, a smooth polynomial bounded by
``[0, P_max]``. Both can be started from any other profile with ``from_profile``.

Every field has a valid range, stated in its class's docstring and checked when the profile
is constructed (a string, a bool, a non-finite or out-of-range value is a
:class:`~clutchjax.model.params.ParameterError` naming the field; NumPy scalars are taken as the
Python numbers they hold). Times are bounded by the longest run a
:class:`~clutchjax.model.config.SimConfig` allows, 3600 s: beyond that a time never comes, and a
time such as 1e308 overflows the profile's arithmetic and silently gives zero pressure.
Profiles rebuilt by JAX transformations (tracers, tangents, batches) are not checked.
"""

from __future__ import annotations

import dataclasses
import math
import os
import sys
import warnings
from collections.abc import Callable
from typing import Any

import jax.numpy as jnp
import numpy as np

from .pytree import pytree_dataclass
from .params import ParameterError, RecompileWarning, _is_abstract, _numbers, _plain, short_repr, check_number, is_real_number

__all__ = [
    "Linear",
    "Sigmoid",
    "Exponential",
    "Quartic",
    "Tabulated",
    "FunctionProfile",
    "profile_pytree",
    "Shifted",
    "Monotone",
    "Bernstein",
    "FAMILIES",
    "STRATEGIES",
    "strategy",
    "as_profile",
    "pressure_Pa",
]


T_MAX_S = 3600.0  # the longest run SimConfig allows (t_end_s <= 3600 s): the bound of every profile time

_WHY_TIME = "a run lasts at most 3600 s"


def _leaf_value(name, field, value):
    """A leaf of a :func:`profile_pytree` class at construction: a Python int, NumPy scalar
    or 0-d NumPy array becomes the Python float it holds (a weakly typed leaf: an int would
    be a separate compilation and has no gradient, and a NumPy scalar would set the
    precision of the run), a list or tuple of numbers a float64 NumPy array; arrays,
    tracers, None and nested pytrees (another profile) are kept. A string or a bool is
    refused: it cannot be traced (mark such a field static)."""
    if isinstance(value, (str, bytes, bool, np.bool_)):
        raise ParameterError(
            f"{name}.{field} = {short_repr(value)} is not a number: the fields of a profile are its traced parameters "
            f"(numbers or arrays); declare a flag or a name static, @profile_pytree(static=({field!r},))"
        )
    if is_real_number(value):
        return float(value)
    if isinstance(value, (list, tuple)) and value and all(is_real_number(v) for v in value):
        return np.asarray(value, dtype=float)
    return value


def profile_pytree(cls=None, *, static=()):
    """Make ``cls`` a profile: a frozen dataclass registered as a JAX pytree (the mechanism
    of every profile in this module, :func:`clutchjax._pytree.pytree_dataclass`).

    Its fields are the leaves (the parameters: traced, differentiable, batchable), except
    those named in ``static`` or declared ``dataclasses.field(metadata={"static": True})``,
    which are part of the compiled program (a flag, a count, a name: each new value compiles
    again). ``cls`` must define ``unclipped_Pa(self, t, p_max, xp=jnp)``: the pressure [Pa]
    at times ``t`` [s] (an array), before the clip to ``[0, p_max]`` that the model applies
    (``p_max`` = ``clutch.pressure_max_Pa`` [Pa]), written with ``xp`` (``jax.numpy`` inside
    the model, NumPy when a curve is sampled outside it) and without Python control flow on
    the leaves (``xp.where``, not ``if``).

    At construction a Python int, NumPy scalar or 0-d array given for a leaf becomes the
    Python float it holds and a list of numbers a float64 NumPy array, so ``TwoStage(1, ...)``
    and ``TwoStage(1.0, ...)`` share one compilation; a string or bool leaf is a
    :class:`~clutchjax.model.params.ParameterError`. Then the class's own ``__post_init__`` runs,
    if any: the place to check the values (with :func:`~clutchjax.model.params.check_number`, which
    passes tracers through). Rebuilding from leaves (``jax.grad``, ``vmap``) runs neither.

    Raises:
        TypeError: ``cls`` has no callable ``unclipped_Pa``.
    """

    def wrap(cls):
        if not callable(getattr(cls, "unclipped_Pa", None)):
            raise TypeError(f"a profile class must define unclipped_Pa(self, t, p_max, xp=jnp) -> pressure [Pa]; {cls.__name__} does not")
        own = cls.__dict__.get("__post_init__")
        inherited = None if own is not None else getattr(cls, "__post_init__", None)
        names = set(static)

        def __post_init__(self):
            for f in dataclasses.fields(self):
                if f.name not in names and not f.metadata.get("static"):
                    object.__setattr__(self, f.name, _leaf_value(type(self).__name__, f.name, getattr(self, f.name)))
            check = own or inherited
            if check is not None:
                check(self)

        cls.__post_init__ = __post_init__
        return pytree_dataclass(cls, static=static)

    return wrap if cls is None else wrap(cls)


# The valid range of every scalar field of the paper's strategies (lo, hi [unit]; open at lo
# where said) and why: a rate must be > 0 (a zero or negative one never engages), and the
# upper bounds are the rises that reach the largest P_max, 10 MPa, within about 0.1 ms (one
# default step): anything faster is a step, not a profile.
PROFILE_RANGES = {
    "Linear": {"rate_Pa_s": dict(lo=0.0, hi=1e11, unit="Pa/s", lo_open=True, why="> 0 to engage; 1e11 Pa/s reaches 10 MPa in 0.1 ms")},
    "Sigmoid": {
        "rate_per_s": dict(lo=0.0, hi=1e5, unit="1/s", lo_open=True, why="> 0 to engage; the rise takes about 10/rate s, 0.1 ms at 1e5 1/s"),
        "midpoint_s": dict(lo=0.0, hi=T_MAX_S, unit="s", why=_WHY_TIME),
    },
    "Exponential": {"rate_per_s": dict(lo=0.0, hi=1e5, unit="1/s", lo_open=True, why="> 0 to engage; the time constant 1/rate is 10 µs at 1e5 1/s")},
    "Quartic": {"coef_Pa_s4": dict(lo=0.0, hi=1e23, unit="Pa/s⁴", lo_open=True, why="> 0 to engage; 1e23 Pa/s⁴ reaches 10 MPa in 0.1 ms")},
}


def _check_scalars(self):
    """``__post_init__`` of the paper's strategies: every field against ``PROFILE_RANGES``."""
    name = type(self).__name__
    for field, spec in PROFILE_RANGES[name].items():
        object.__setattr__(self, field, check_number(f"{name}.{field}", getattr(self, field), **spec))


@pytree_dataclass
class Linear:
    """P = rate·t (paper P_e1: 793625.45 Pa/s, reaching 1 MPa at 1.26 s).

    Attributes:
        rate_Pa_s: pressure rate [Pa/s], in (0, 1e11] (faster reaches 10 MPa within 0.1 ms).
    """

    rate_Pa_s: Any = 793625.45

    __post_init__ = _check_scalars

    def unclipped_Pa(self, t, p_max, xp=jnp):
        return self.rate_Pa_s * t


@pytree_dataclass
class Sigmoid:
    """P = P_max / (1 + exp(−rate·(t − midpoint))) (paper P_e2 and Sec. 3.2: rate 10 1/s,
    midpoint 0.5 s, i.e. exp(−10 t + 5)).

    Attributes:
        rate_per_s: steepness [1/s], in (0, 1e5] (the rise takes about 10/rate s).
        midpoint_s: time of half pressure [s], in [0, 3600] (a run lasts at most 3600 s).
    """

    rate_per_s: Any = 10.0
    midpoint_s: Any = 0.5

    __post_init__ = _check_scalars

    def unclipped_Pa(self, t, p_max, xp=jnp):
        return p_max / (1.0 + xp.exp(-self.rate_per_s * (t - self.midpoint_s)))


@pytree_dataclass
class Exponential:
    """P = P_max·(1 − exp(−rate·t)) (paper P_e3: rate 6.0323 1/s).

    Attributes:
        rate_per_s: inverse time constant [1/s], in (0, 1e5].
    """

    rate_per_s: Any = 6.0323

    __post_init__ = _check_scalars

    def unclipped_Pa(self, t, p_max, xp=jnp):
        return p_max * (1.0 - xp.exp(-self.rate_per_s * t))


@pytree_dataclass
class Quartic:
    """P = coef·t⁴ (paper P_e4: 396700 Pa/s⁴, reaching 1 MPa at 1.26 s).

    Attributes:
        coef_Pa_s4: coefficient [Pa/s⁴], in (0, 1e23] (1e23 reaches 10 MPa in 0.1 ms).
    """

    coef_Pa_s4: Any = 396700.0

    __post_init__ = _check_scalars

    def unclipped_Pa(self, t, p_max, xp=jnp):
        return self.coef_Pa_s4 * t**4


@pytree_dataclass
class Tabulated:
    """Piecewise-linear P(t) through ``(times_s[i], pressures_Pa[i])``, held constant
    outside the table. Differentiable with respect to both ``times_s`` and ``pressures_Pa``
    (linear interpolation is smooth in the knots between them): moving knot i moves the
    curve on its two neighbouring segments, so ``jax.grad`` with respect to the times is the
    derivative of the curve at every time that is not itself a knot (at a knot the curve has
    a corner and the gradient is one of its one-sided derivatives). The knot times stay
    strictly increasing only as long as an optimiser keeps them so: validation is at
    construction, not under the transformations.

    Attributes:
        times_s: knot times [s], shape (K,), K ≥ 2, finite, strictly increasing and within
            [-3600, 3600] s: a run covers 0 ≤ t ≤ t_end_s ≤ 3600 s, and a knot up to one
            longest run before t = 0 still sets P(0) by interpolation; farther times overflow
            the interpolation (1e308 − (−1e308) is inf) and silently give zero pressure.
        pressures_Pa: pressures at the knots [Pa], shape (..., K), finite and within
            [-1e9, 1e9] Pa (100 × the largest P_max; the curve is clipped to [0, P_max]).
            A list or tuple of numbers is taken as a NumPy array.
    """

    times_s: Any
    pressures_Pa: Any

    def __post_init__(self):
        t = _array_field(self, "times_s", "finite, strictly increasing times in [-3600, 3600] s")
        p = _array_field(self, "pressures_Pa", "finite pressures in [-1e+09, 1e+09] Pa")
        if t is not None:
            if t.ndim != 1 or t.size < 2:
                raise ParameterError(f"Tabulated.times_s must be a 1-D array of at least 2 times, got shape {t.shape}")
            with np.errstate(invalid="ignore", over="ignore"):
                if not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
                    raise ParameterError(f"Tabulated.times_s must be finite and strictly increasing, within [-3600, 3600] s; got {_values(t)}")
            _inside("Tabulated", "times_s", t, -T_MAX_S, T_MAX_S, "s", "a run lasts at most 3600 s; a time beyond overflows the interpolation")
            if p is not None and p.shape[-1:] != t.shape:
                raise ParameterError(f"Tabulated.pressures_Pa must have shape {t.shape}, got {p.shape}")
        if p is not None:
            if not np.all(np.isfinite(p)):
                i = int(np.argmin(np.isfinite(p).ravel()))
                raise ParameterError(f"Tabulated.pressures_Pa must be finite, got pressures_Pa[{i}] = {p.ravel()[i]}; valid range [-1e+09, 1e+09] Pa")
            _inside("Tabulated", "pressures_Pa", p, -1e9, 1e9, "Pa", "100 × the largest P_max; the curve is clipped to [0, P_max]")

    def unclipped_Pa(self, t, p_max, xp=jnp):
        return xp.interp(t, self.times_s, self.pressures_Pa)


@pytree_dataclass(static=("fn",))
class FunctionProfile:
    """Any callable ``fn(t_s) -> P_Pa`` written with ``jax.numpy``.

    The function is static: its identity is part of the compiled program, so each new
    callable (a new lambda, a closure over other numbers) compiles the simulation again and
    nothing can be differentiated with respect to the numbers inside it. For a profile that
    changes, use :func:`profile_pytree` or :class:`Tabulated` (``docs/PROFILES.md``).
    :func:`as_profile` (hence ``simulate``, ``Simulation``) warns with
    :class:`RecompileWarning` the first time it wraps a plain callable; constructing
    ``FunctionProfile(fn)`` yourself is the explicit, silent choice of a static function.

    Attributes:
        fn: a hashable callable of the time [s] (an array) returning the pressure [Pa].
    """

    fn: Callable

    def unclipped_Pa(self, t, p_max, xp=jnp):
        return self.fn(t)


@pytree_dataclass
class Shifted:
    """P(t) = ``profile``(t + offset_s): the profile as a run sees it that starts
    ``offset_s`` into it, for example one continued from another run's final state
    (``simulate(..., Shifted(profile, t1), initial_state=first.final_state)`` continues a
    run of ``profile`` that stopped at t1).

    Attributes:
        profile: any profile (a pytree, a strategy name or a callable).
        offset_s: the time into ``profile`` at which this run starts [s], in [0, 3600].
    """

    profile: Any
    offset_s: Any = 0.0

    def __post_init__(self):
        object.__setattr__(self, "profile", as_profile(self.profile))
        object.__setattr__(self, "offset_s", check_number("Shifted.offset_s", self.offset_s, lo=0.0, hi=T_MAX_S, unit="s", why=_WHY_TIME))

    def unclipped_Pa(self, t, p_max, xp=jnp):
        return self.profile.unclipped_Pa(t + self.offset_s, p_max, xp)


def _values(a, limit=8) -> str:
    """An array's values as ``[0, 1, 0.5]`` (cut after ``limit``), for messages."""
    flat = np.ravel(a)
    shown = ", ".join(f"{float(v):g}" for v in flat[:limit])
    return f"[{shown}{', ...' if flat.size > limit else ''}]"


def _array_field(obj, field, valid):
    """Check that ``obj.field`` holds numbers (an array, or a list or tuple of numbers,
    which is stored as a NumPy array) and return its values as a float64 array; None when
    it is traced or abstract (nothing to check yet). ``valid`` says what is valid, for the
    message."""
    name, value = type(obj).__name__, getattr(obj, field)
    try:
        arr = _numbers(value, sequence=True)
    except TypeError:
        raise ParameterError(f"{name}.{field} = {short_repr(value)} must be an array of numbers; valid: {valid}") from None
    if arr is not None and isinstance(value, (list, tuple)):
        object.__setattr__(obj, field, arr)  # a list would be a pytree node of scalar leaves, which jnp.interp refuses
    return arr


def _inside(name, field, arr, lo, hi, unit, why):
    """Every element of ``arr`` within [lo, hi]; the message names the first one outside."""
    out = (arr < lo) | (arr > hi)
    if np.any(out):
        i = int(np.argmax(out.ravel()))
        raise ParameterError(f"{name}.{field}[{i}] = {arr.ravel()[i]:g} is outside the valid range [{lo:g}, {hi:g}] {unit} ({why})")


# The largest |value| of a Monotone or Bernstein profile [fractions of P_max]: any sum of a
# run's worth of them, times any valid P_max, stays finite.
FAMILY_VALUE_MAX = 1e6


def _check_family(obj, field):
    """Construction checks of :class:`Monotone` and :class:`Bernstein`: the values are a
    finite array of at least one number, each within ±:data:`FAMILY_VALUE_MAX`, the span a number in (0, 3600] s (or an array of
    them, a batch) and, for Monotone, the static rate limit None or a number in (0, 1e11]
    Pa/s. NumPy scalars become Python numbers; traced values are not checked."""
    name = type(obj).__name__
    valid = "finite numbers [fractions of P_max], at least one (clipped to the box bounds() in use)"
    v = _array_field(obj, field, valid)
    if v is not None:
        if v.ndim < 1 or v.shape[-1] < 1:
            raise ParameterError(f"{name}.{field} must be a 1-D array of at least 1 value, got shape {v.shape}; valid: {valid}")
        if not np.all(np.isfinite(v)):
            i = int(np.argmin(np.isfinite(v).ravel()))
            raise ParameterError(f"{name}.{field} must be finite, got {field}[{i}] = {v.ravel()[i]}; valid: {valid}")
        # a value far past P_max is the same curve once clipped, but its sums (the knots,
        # times P_max) overflow to inf and the run to NaN: refused here, before compiling
        if np.any(np.abs(v) > FAMILY_VALUE_MAX):
            i = int(np.argmax(np.abs(v).ravel()))
            raise ParameterError(
                f"{name}.{field}[{i}] = {v.ravel()[i]:g} is beyond ±{FAMILY_VALUE_MAX:g} (fractions of P_max; the pressure is clipped to P_max); valid: {valid}"
            )
    span = _plain(obj.t_span_s)
    object.__setattr__(obj, "t_span_s", span)
    try:
        ts = None if _is_abstract(span) else _numbers(span)
    except TypeError:
        raise ParameterError(f"{name}.t_span_s = {short_repr(span)} must be a number in (0, 3600] s (a run lasts at most 3600 s)") from None
    if ts is not None:
        with np.errstate(invalid="ignore"):
            if not np.all(np.isfinite(ts)) or np.any(ts <= 0) or np.any(ts > T_MAX_S):
                raise ParameterError(f"{name}.t_span_s = {short_repr(span)} must be in (0, 3600] s (a run lasts at most 3600 s)")
    if hasattr(obj, "rate_limit_Pa_s"):
        rate = _plain(obj.rate_limit_Pa_s)
        object.__setattr__(obj, "rate_limit_Pa_s", rate)
        if rate is not None and not (is_real_number(rate) and math.isfinite(rate) and 0 < rate <= 1e11):
            raise ParameterError(
                f"{name}.rate_limit_Pa_s = {short_repr(rate)} must be a finite number > 0 Pa/s (or None: no limit); valid range (0, 1e+11] Pa/s"
            )


@pytree_dataclass(static=("rate_limit_Pa_s",))
class Monotone:
    """Non-decreasing piecewise-linear P(t), monotone by construction.

    ``K = len(increments)`` knots at ``t_k = k·t_span_s/K`` (k = 1..K), P(0) = 0, held
    constant after ``t_span_s``: P(t_k) = P_max·Σ_{i≤k} Δ_i, linear in between, clipped to
    P_max (by :func:`pressure_Pa`). The increments Δ_i [fractions of P_max] are clipped to
    their box ``bounds()``: [0, ∞), or with an actuator rate limit r [Pa/s]
    [0, r·Δt/P_max], so that dP/dt ≤ r everywhere. An optimiser keeps them in the box by
    projection (clipping); a value outside is treated as its nearest bound.

    Attributes:
        increments: Δ_i, shape (K,) [fraction of P_max] (differentiable); finite numbers (a
            list is taken as a NumPy array).
        t_span_s: time of the last knot [s], in (0, 3600] (a run lasts at most 3600 s).
        rate_limit_Pa_s: static actuator limit on dP/dt [Pa/s], in (0, 1e11], or None.
    """

    increments: Any
    t_span_s: Any = 1.5
    rate_limit_Pa_s: float | None = None

    def __post_init__(self):
        _check_family(self, "increments")

    def bounds(self, p_max):
        """(lower, upper) box of each increment [fractions of P_max]."""
        k = np.shape(self.increments)[-1]
        hi = math.inf if self.rate_limit_Pa_s is None else self.rate_limit_Pa_s * float(self.t_span_s) / k / float(p_max)
        return 0.0, hi

    def knots(self, p_max, xp=jnp):
        """Knot times [s] and pressures [Pa], both of shape (K + 1,), t = 0 first."""
        inc = xp.asarray(self.increments)
        k = inc.shape[-1]
        h = self.t_span_s / k
        if self.rate_limit_Pa_s is None:
            inc = xp.maximum(inc, 0.0)
        else:
            inc = xp.clip(inc, 0.0, self.rate_limit_Pa_s * h / p_max)
        times = h * xp.arange(k + 1)
        return times, p_max * xp.concatenate([xp.zeros_like(inc[..., :1]), xp.cumsum(inc, axis=-1)], axis=-1)

    def unclipped_Pa(self, t, p_max, xp=jnp):
        times, values = self.knots(p_max, xp)
        return xp.interp(t, times, values)

    def max_rate_Pa_s(self, p_max, xp=jnp):
        """Largest dP/dt of the curve [Pa/s] (before the clip to P_max)."""
        times, values = self.knots(p_max, xp)
        return xp.max(xp.diff(values) / (times[1] - times[0]))

    @classmethod
    def from_profile(cls, profile, p_max, n_knots, t_span_s=1.5, rate_limit_Pa_s=None):
        """The member through ``profile`` at the knots (its running maximum, so a falling
        curve is flattened; with a rate limit, the steepest increments are cut to it)."""
        profile = as_profile(profile)
        h = t_span_s / n_knots
        t = h * np.arange(n_knots + 1)
        p = np.maximum.accumulate(np.clip(np.asarray(profile.unclipped_Pa(t, p_max, np), dtype=float), 0.0, p_max))
        inc = np.diff(np.concatenate([[0.0], p[1:]])) / p_max
        if rate_limit_Pa_s is not None:
            inc = np.minimum(inc, rate_limit_Pa_s * h / p_max)
        return cls(increments=inc, t_span_s=t_span_s, rate_limit_Pa_s=rate_limit_Pa_s)


def bernstein_basis(s, n, xp):
    k = np.arange(n + 1)
    comb = np.array([math.comb(n, int(i)) for i in k], dtype=float)
    return comb * s**k * (1.0 - s) ** (n - k)


@pytree_dataclass
class Bernstein:
    """Smooth P(t) = P_max·Σ_k b_k·C(n, k)·s^k·(1 − s)^(n−k), s = t/t_span_s ∈ [0, 1],
    n = len(coefficients) − 1; held at P_max·b_n after ``t_span_s``.

    The control values b_k are fractions of P_max, clipped to their box [0, 1], so by the
    convex-hull property of the Bernstein basis the curve stays in [0, P_max]. It is
    smooth but not necessarily monotone (a dip in pressure before lock-up is allowed). Its
    slope is bounded by ``max_rate_Pa_s``, which an optimiser can penalise to respect an
    actuator rate limit.

    Attributes:
        coefficients: b_k, shape (n + 1,) [fraction of P_max] (differentiable); finite
            numbers (a list is taken as a NumPy array).
        t_span_s: end of the polynomial [s], in (0, 3600] (a run lasts at most 3600 s).
    """

    coefficients: Any
    t_span_s: Any = 1.5

    def __post_init__(self):
        _check_family(self, "coefficients")

    def bounds(self, p_max):
        """(lower, upper) box of each coefficient [fractions of P_max]."""
        return 0.0, 1.0

    def control(self, xp=jnp):
        """Control values b_k clipped to [0, 1]."""
        return xp.clip(xp.asarray(self.coefficients), 0.0, 1.0)

    def unclipped_Pa(self, t, p_max, xp=jnp):
        b = self.control(xp)
        s = xp.clip(xp.asarray(t) / self.t_span_s, 0.0, 1.0)[..., None]
        return p_max * xp.sum(bernstein_basis(s, b.shape[-1] - 1, xp) * b, axis=-1)

    def max_rate_Pa_s(self, p_max, xp=jnp):
        """Upper bound of |dP/dt| [Pa/s]: P_max·n·max|b_{k+1} − b_k|/t_span_s (the
        derivative of a Bernstein polynomial is one of degree n − 1 with those controls)."""
        b = self.control(xp)
        n = b.shape[-1] - 1
        return p_max * n * xp.max(xp.abs(xp.diff(b))) / self.t_span_s

    @classmethod
    def from_profile(cls, profile, p_max, n_coefficients, t_span_s=1.5, samples=400, iterations=2000):
        """The least-squares fit of ``profile`` on [0, t_span_s] with the coefficients in
        [0, 1] (projected gradient iterations, started from the curve's values at the
        Greville points k/n, the shape-preserving Bernstein approximation)."""
        profile = as_profile(profile)
        n = n_coefficients - 1
        t = np.linspace(0.0, t_span_s, samples)
        p = np.clip(np.asarray(profile.unclipped_Pa(t, p_max, np), dtype=float), 0.0, p_max) / p_max
        basis = bernstein_basis(t[:, None] / t_span_s, n, np)
        greville = np.arange(n + 1) / max(n, 1) * t_span_s
        b = np.clip(np.asarray(profile.unclipped_Pa(greville, p_max, np), dtype=float) / p_max, 0.0, 1.0)
        step = 1.0 / np.linalg.norm(basis, 2) ** 2
        for _ in range(iterations):
            b = np.clip(b + step * basis.T @ (p - basis @ b), 0.0, 1.0)
        return cls(coefficients=b, t_span_s=t_span_s)


FAMILIES = {"monotone": Monotone, "bernstein": Bernstein}


STRATEGIES = {"linear": Linear, "sigmoid": Sigmoid, "exponential": Exponential, "quartic": Quartic}


def strategy(name: str):
    """The paper's loading strategy ``name`` (linear, sigmoid, exponential, quartic)."""
    try:
        return STRATEGIES[name]()
    except KeyError:
        raise ParameterError(f"unknown strategy {name!r}; choose one of {', '.join(STRATEGIES)}") from None


_PACKAGE_DIR = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))  # clutchjax/, above the layers
_WARNED_CALLABLES: set = set()  # the callables already warned about (strong references, as JAX's compilation cache holds them)


def _inside_package(code) -> bool:
    """A frame of this package, or the ``__init__`` that ``dataclasses`` generates (``Shifted(fn)``)."""
    if code.co_filename == "<string>" and code.co_name == "__init__":
        return True
    folder = os.path.dirname(os.path.abspath(code.co_filename))
    return folder == _PACKAGE_DIR or folder.startswith(_PACKAGE_DIR + os.sep)


def _outside_stacklevel() -> int:
    """The ``stacklevel`` of the first frame outside this package: a warning then points at
    the user's line (``simulate(..., lambda t: ...)``), however deep the library called."""
    frame, level = sys._getframe(1), 1
    while frame is not None and _inside_package(frame.f_code):
        frame, level = frame.f_back, level + 1
    return level


def _warn_recompile(fn) -> None:
    """Warn once per new callable that it compiles the simulation again (at the boundary,
    in Python: a callable seen before, or one wrapped inside a trace that has seen it, is
    silent)."""
    try:
        seen = fn in _WARNED_CALLABLES
    except TypeError:
        raise ParameterError(
            f"profile {short_repr(fn)} is an unhashable callable: a callable profile is a static part of the compiled program and must be hashable; "
            "better, write it as a pytree (clutchjax.profile_pytree, docs/PROFILES.md)"
        ) from None
    if seen:
        return
    if len(_WARNED_CALLABLES) >= 4096:  # bounded; a program making this many callables has been warned
        _WARNED_CALLABLES.clear()
    _WARNED_CALLABLES.add(fn)
    name = getattr(fn, "__qualname__", type(fn).__name__)
    warnings.warn(
        f"profile {name} at {id(fn):#x} is a plain callable: it is static, so every new callable compiles the whole simulation again "
        "(seconds per call, more per gradient) and the numbers inside it cannot be differentiated; write it as a pytree with its numbers as "
        "leaves (clutchjax.profile_pytree) or a clutchjax.Tabulated curve, which compile once for any values: see docs/PROFILES.md",
        RecompileWarning,
        stacklevel=_outside_stacklevel(),
    )


def as_profile(profile):
    """Accept a profile pytree, a strategy name or a plain callable (wrapped in a
    :class:`FunctionProfile`, with a :class:`RecompileWarning` the first time this callable
    is seen).

    Raises:
        ParameterError: anything else, or an unhashable callable.
    """
    if isinstance(profile, str):
        return strategy(profile)
    if hasattr(profile, "unclipped_Pa") or hasattr(profile, "feedforward_Pa"):  # a profile, or a controller (clutchjax.model.control)
        return profile
    if hasattr(profile, "raw"):
        raise ParameterError(f"profile {type(profile).__name__} defines raw(t, p_max, xp); the method is now called unclipped_Pa (same arguments)")
    if callable(profile):
        _warn_recompile(profile)
        return FunctionProfile(profile)
    raise ParameterError(f"profile must be a strategy name, a profile object or a callable t -> P, got {type(profile).__name__}")


def pressure_Pa(profile, t, p_max, xp=jnp):
    """Engagement pressure at time ``t`` [s], clipped to ``[0, p_max]`` [Pa]."""
    return xp.clip(profile.unclipped_Pa(t, p_max, xp), 0.0, p_max)
