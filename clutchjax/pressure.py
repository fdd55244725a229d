"""Engagement pressure profiles P(t), paper Eq. 20 and Section 3.2.

A profile is a pytree whose numeric fields are differentiable, so gradients with respect to
a loading strategy's parameters flow through the simulation. :func:`pressure_Pa` evaluates
any profile and clips it to ``[0, P_max]``. The paper's four strategies are
:class:`Linear`, :class:`Sigmoid`, :class:`Exponential` and :class:`Quartic` with the
paper's coefficients as defaults; :func:`strategy` returns them by name. A user profile is
a :class:`Tabulated` curve (piecewise linear, differentiable in its values) or any
callable ``t -> P`` wrapped in :class:`FunctionProfile` (a plain callable passed to
``simulate`` is wrapped automatically).

Two families are made for optimisation (beyond the paper), each linear in a parameter
vector kept in a box (``bounds()``, enforced by clipping, so an optimiser projects onto
it): :class:`Monotone`, a non-decreasing piecewise-linear curve with an optional actuator
rate limit built in, and :class:`Bernstein`, a smooth polynomial bounded by
``[0, P_max]``. Both can be started from any other profile with ``from_profile``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from ._pytree import pytree_dataclass
from .params import ParameterError

__all__ = [
    "Linear",
    "Sigmoid",
    "Exponential",
    "Quartic",
    "Tabulated",
    "FunctionProfile",
    "Monotone",
    "Bernstein",
    "FAMILIES",
    "STRATEGIES",
    "strategy",
    "as_profile",
    "pressure_Pa",
]


@pytree_dataclass
class Linear:
    """P = rate·t (paper P_e1: 793625.45 Pa/s, reaching 1 MPa at 1.26 s)."""

    rate_Pa_s: Any = 793625.45

    def raw(self, t, p_max, xp=jnp):
        return self.rate_Pa_s * t


@pytree_dataclass
class Sigmoid:
    """P = P_max / (1 + exp(−rate·(t − midpoint))) (paper P_e2 and Sec. 3.2: rate 10 1/s,
    midpoint 0.5 s, i.e. exp(−10 t + 5))."""

    rate_per_s: Any = 10.0
    midpoint_s: Any = 0.5

    def raw(self, t, p_max, xp=jnp):
        return p_max / (1.0 + xp.exp(-self.rate_per_s * (t - self.midpoint_s)))


@pytree_dataclass
class Exponential:
    """P = P_max·(1 − exp(−rate·t)) (paper P_e3: rate 6.0323 1/s)."""

    rate_per_s: Any = 6.0323

    def raw(self, t, p_max, xp=jnp):
        return p_max * (1.0 - xp.exp(-self.rate_per_s * t))


@pytree_dataclass
class Quartic:
    """P = coef·t⁴ (paper P_e4: 396700 Pa/s⁴, reaching 1 MPa at 1.26 s)."""

    coef_Pa_s4: Any = 396700.0

    def raw(self, t, p_max, xp=jnp):
        return self.coef_Pa_s4 * t**4


@pytree_dataclass
class Tabulated:
    """Piecewise-linear P(t) through ``(times_s[i], pressures_Pa[i])``, held constant
    outside the table. Differentiable with respect to ``pressures_Pa``."""

    times_s: Any
    pressures_Pa: Any

    def __post_init__(self):
        t, p = _concrete(self.times_s), _concrete(self.pressures_Pa)
        if t is not None:
            if t.ndim != 1 or t.size < 2:
                raise ParameterError(f"Tabulated.times_s must be a 1-D array of at least 2 times, got shape {t.shape}")
            if not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
                raise ParameterError("Tabulated.times_s must be finite and strictly increasing")
            if p is not None and p.shape[-1:] != t.shape:
                raise ParameterError(f"Tabulated.pressures_Pa must have shape {t.shape}, got {p.shape}")
        if p is not None and not np.all(np.isfinite(p)):
            raise ParameterError("Tabulated.pressures_Pa must be finite")

    def raw(self, t, p_max, xp=jnp):
        return xp.interp(t, self.times_s, self.pressures_Pa)


@pytree_dataclass(static=("fn",))
class FunctionProfile:
    """Any callable ``fn(t_s) -> P_Pa`` written with ``jax.numpy`` (static: the function's
    identity is part of the compiled program)."""

    fn: Callable

    def raw(self, t, p_max, xp=jnp):
        return self.fn(t)


def _concrete(x):
    """``x`` as a NumPy array when it is a concrete number or array; None for tracers and
    for the placeholders JAX puts in the leaves when it rebuilds a pytree (lowering)."""
    if isinstance(x, jax.core.Tracer) or not isinstance(x, (np.ndarray, jax.Array, list, tuple, int, float, np.number)) or isinstance(x, bool):
        return None
    return np.asarray(x)


def _check_family(name, field, values, t_span_s, rate_limit=None):
    if _concrete(values) is None or _concrete(t_span_s) is None:
        return
    v = np.asarray(values)
    if v.ndim < 1 or v.shape[-1] < 1:
        raise ParameterError(f"{name}.{field} must be a 1-D array of at least 1 value, got shape {v.shape}")
    if not np.all(np.isfinite(v)):
        raise ParameterError(f"{name}.{field} must be finite")
    ts = np.asarray(t_span_s)
    if not np.all(np.isfinite(ts)) or np.any(ts <= 0) or np.any(ts > 3600):
        raise ParameterError(f"{name}.t_span_s = {t_span_s} must be in (0, 3600] s")
    if rate_limit is not None and not (isinstance(rate_limit, (int, float)) and math.isfinite(rate_limit) and rate_limit > 0):
        raise ParameterError(f"{name}.rate_limit_Pa_s = {rate_limit!r} must be a finite number > 0 Pa/s (or None: no limit)")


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
        increments: Δ_i, shape (K,) [fraction of P_max] (differentiable).
        t_span_s: time of the last knot [s].
        rate_limit_Pa_s: static actuator limit on dP/dt [Pa/s], or None.
    """

    increments: Any
    t_span_s: Any = 1.5
    rate_limit_Pa_s: float | None = None

    def __post_init__(self):
        _check_family("Monotone", "increments", self.increments, self.t_span_s, self.rate_limit_Pa_s)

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

    def raw(self, t, p_max, xp=jnp):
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
        p = np.maximum.accumulate(np.clip(np.asarray(profile.raw(t, p_max, np), dtype=float), 0.0, p_max))
        inc = np.diff(np.concatenate([[0.0], p[1:]])) / p_max
        if rate_limit_Pa_s is not None:
            inc = np.minimum(inc, rate_limit_Pa_s * h / p_max)
        return cls(increments=inc, t_span_s=t_span_s, rate_limit_Pa_s=rate_limit_Pa_s)


def _bernstein_basis(s, n, xp):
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
        coefficients: b_k, shape (n + 1,) [fraction of P_max] (differentiable).
        t_span_s: end of the polynomial [s].
    """

    coefficients: Any
    t_span_s: Any = 1.5

    def __post_init__(self):
        _check_family("Bernstein", "coefficients", self.coefficients, self.t_span_s)

    def bounds(self, p_max):
        """(lower, upper) box of each coefficient [fractions of P_max]."""
        return 0.0, 1.0

    def control(self, xp=jnp):
        """Control values b_k clipped to [0, 1]."""
        return xp.clip(xp.asarray(self.coefficients), 0.0, 1.0)

    def raw(self, t, p_max, xp=jnp):
        b = self.control(xp)
        s = xp.clip(xp.asarray(t) / self.t_span_s, 0.0, 1.0)[..., None]
        return p_max * xp.sum(_bernstein_basis(s, b.shape[-1] - 1, xp) * b, axis=-1)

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
        p = np.clip(np.asarray(profile.raw(t, p_max, np), dtype=float), 0.0, p_max) / p_max
        basis = _bernstein_basis(t[:, None] / t_span_s, n, np)
        greville = np.arange(n + 1) / max(n, 1) * t_span_s
        b = np.clip(np.asarray(profile.raw(greville, p_max, np), dtype=float) / p_max, 0.0, 1.0)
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


def as_profile(profile):
    """Accept a profile pytree, a strategy name or a plain callable."""
    if isinstance(profile, str):
        return strategy(profile)
    if hasattr(profile, "raw"):
        return profile
    if callable(profile):
        return FunctionProfile(profile)
    raise ParameterError(f"profile must be a strategy name, a profile object or a callable t -> P, got {type(profile).__name__}")


def pressure_Pa(profile, t, p_max, xp=jnp):
    """Engagement pressure at time ``t`` [s], clipped to ``[0, p_max]`` [Pa]."""
    return xp.clip(profile.raw(t, p_max, xp), 0.0, p_max)
