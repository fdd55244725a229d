"""Engagement pressure profiles P(t), paper Eq. 20 and Section 3.2.

A profile is a pytree whose numeric fields are differentiable, so gradients with respect to
a loading strategy's parameters flow through the simulation. :func:`pressure_Pa` evaluates
any profile and clips it to ``[0, P_max]``. The paper's four strategies are
:class:`Linear`, :class:`Sigmoid`, :class:`Exponential` and :class:`Quartic` with the
paper's coefficients as defaults; :func:`strategy` returns them by name. A user profile is
a :class:`Tabulated` curve (piecewise linear, differentiable in its values) or any
callable ``t -> P`` wrapped in :class:`FunctionProfile` (a plain callable passed to
``simulate`` is wrapped automatically).
"""

from __future__ import annotations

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
        t = np.asarray(self.times_s) if not isinstance(self.times_s, jax.core.Tracer) else None
        p = np.asarray(self.pressures_Pa) if not isinstance(self.pressures_Pa, jax.core.Tracer) else None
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
