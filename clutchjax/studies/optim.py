"""Pieces of gradient-based optimisation under box bounds and several objectives, for any
parameter vector (profile coefficients, calibrated parameters) and any objectives.

- :func:`project` and :func:`projected_step`: one optimiser step, then the parameters are
  projected back onto their box (elementwise bounds); :func:`cosine_adam` is the optimiser
  ``clutchjax optimize`` uses, :func:`projected_adam` a whole run of it for one problem.
- :func:`percent_change` and :func:`dominance_loss`: a smooth (C¹) loss that is near zero
  exactly when every objective is at least ``margin_pct`` per cent below its reference, so
  that minimising it looks for a point that dominates the reference; with
  ``dominance_weight=0, mean_weight=1`` it is the plain weighted sum of the per-cent changes.
- :func:`simplex_weights`: the scalarisation weights of a Pareto study (a regular grid on the
  simplex); :func:`non_dominated`: the points of a set that no other point beats.

Everything here is a pure function of arrays (``jit``/``vmap``-able) except
:func:`projected_adam` (a Python loop) and :func:`non_dominated` (on plain numbers).
"""

from __future__ import annotations

import itertools

import jax
import jax.numpy as jnp
import numpy as np
import optax

from ..model.params import ParameterError
from ..sim.objectives import MAIN_OBJECTIVES

__all__ = [
    "setting_label",
    "check_whole_settings",
    "MARGIN_PCT",
    "DOMINANCE_WEIGHT",
    "MEAN_WEIGHT",
    "project",
    "cosine_adam",
    "projected_step",
    "projected_adam",
    "percent_change",
    "dominance_loss",
    "simplex_weights",
    "non_dominated",
]

# The default dominance loss, in per cent: with d_i = 100·(f_i/ref_i − 1),
#     DOMINANCE_WEIGHT·Σ w_i·max(0, d_i + MARGIN_PCT)² + MEAN_WEIGHT·Σ w_i·d_i.
# The quadratic term pushes every objective at least MARGIN_PCT below its reference
# (dominance); the small linear term keeps improving them beyond it without letting the
# easy one (for profiles: jerk, which drops by 20–30 %) buy the others' losses; everything is
# C¹. (A hard or sharply smoothed Chebyshev maximum was measured to oscillate under adam.)
MARGIN_PCT = 0.05
DOMINANCE_WEIGHT = 10.0
MEAN_WEIGHT = 0.01


def project(theta, lower, upper):
    """``theta`` projected onto the box [lower, upper] (elementwise; the bounds broadcast)."""
    return jnp.clip(theta, lower, upper)


def cosine_adam(learning_rate: float, steps: int, final_fraction: float = 0.05):
    """optax adam whose rate decays along a cosine from ``learning_rate`` to
    ``final_fraction`` of it over ``steps`` steps: large moves first, then settling."""
    return optax.adam(optax.cosine_decay_schedule(learning_rate, steps, final_fraction))


def projected_step(optimizer, grad, state, theta, lower, upper):
    """One step of the optax ``optimizer`` along ``grad`` from ``theta``, then the projection
    onto [lower, upper]; returns ``(theta, state)``."""
    updates, state = optimizer.update(grad, state, theta)
    return project(optax.apply_updates(theta, updates), lower, upper), state


def projected_adam(loss, theta0, lower, upper, steps: int, learning_rate: float = 0.01, final_fraction: float = 0.05):
    """Minimise ``loss`` from ``theta0`` by :func:`cosine_adam` with the projection onto
    [lower, upper] after every step (one jit-compiled step, ``steps`` times).

    Args:
        loss: ``theta -> (value, aux)``, differentiable in ``theta``.
        theta0: the starting parameters (inside the box).
        lower, upper: the box (arrays or numbers that broadcast against ``theta0``).
        steps: number of steps (also the length of the rate schedule).
        learning_rate, final_fraction: see :func:`cosine_adam`.

    Returns:
        ``(theta, history)``: the parameters after the last step and the loss before each
        step (a NumPy array of ``steps`` values).
    """
    optimizer = cosine_adam(learning_rate, steps, final_fraction)

    @jax.jit
    def update(theta, state):
        (value, _), grad = jax.value_and_grad(loss, has_aux=True)(theta)
        theta, state = projected_step(optimizer, grad, state, theta, lower, upper)
        return theta, state, value

    theta, state, history = theta0, optimizer.init(theta0), []
    for _ in range(steps):
        theta, state, value = update(theta, state)
        history.append(np.asarray(value))
    return theta, np.array(history)


def percent_change(values, reference):
    """100·(values/reference − 1): the change of each objective against its reference [%]."""
    return 100.0 * (values / reference - 1.0)


def dominance_loss(values, reference, weights=None, scale=None, margin_pct=MARGIN_PCT, dominance_weight=DOMINANCE_WEIGHT, mean_weight=MEAN_WEIGHT):
    """The dominance loss of objectives ``values`` (last axis) against ``reference``:
    ``dominance_weight·Σ w·max(0, d + margin_pct)² + mean_weight·Σ w·d`` with
    ``d = scale·percent_change(values, reference)`` (per cent; see :data:`MARGIN_PCT`).

    Args:
        values, reference: the objectives and their reference values (same units; lower is
            better), e.g. ``Objectives.main()`` of a candidate and of a paper strategy.
        weights: per-objective weights ``w`` (default: 1 each).
        scale: per-objective factors on the per-cent changes (default: 1 each), to put
            objectives that move by tenths of a per cent on one footing with ones that move
            by tens.
        margin_pct: how far below the reference [%] an objective must be for its hinge term
            to vanish.
        dominance_weight, mean_weight: the weights of the hinge and of the linear term.

    Returns:
        The loss summed over the last axis [%² and %, dimensionless].
    """
    d = percent_change(values, reference)
    if scale is not None:
        d = d * scale
    hinge = jnp.maximum(d + margin_pct, 0.0) ** 2
    if weights is None:
        return dominance_weight * jnp.sum(hinge, axis=-1) + mean_weight * jnp.sum(d, axis=-1)
    return dominance_weight * jnp.sum(weights * hinge, axis=-1) + mean_weight * jnp.sum(weights * d, axis=-1)


def simplex_weights(levels: int, n_objectives: int = 3) -> np.ndarray:
    """Every weight vector (i, j, ..., k)/L of whole numbers that sum to L = ``levels``, one per
    row, in lexicographic order: (L + 1)(L + 2)/2 rows for three objectives."""
    if isinstance(levels, bool) or not isinstance(levels, (int, np.integer)) or levels < 1:
        raise ValueError(f"levels = {levels!r} must be a whole number >= 1")
    head = [c for c in itertools.product(range(levels + 1), repeat=n_objectives - 1) if sum(c) <= levels]
    return np.array([(*c, levels - sum(c)) for c in head], dtype=float) / levels


def non_dominated(points, keys=MAIN_OBJECTIVES) -> list:
    """Indices of the ``points`` (mappings of objective name to value; lower is better) that
    no other point beats: at least as good on every one of ``keys`` and better on one.
    Equal points are all kept."""
    keep = []
    for i, p in enumerate(points):
        if not any(all(q[k] <= p[k] for k in keys) and any(q[k] < p[k] for k in keys) for j, q in enumerate(points) if j != i):
            keep.append(i)
    return keep


def setting_label(names: dict | None):
    """How a study's settings are named in its messages: by their field (``knots``), or by
    ``names[field]`` where given (the command line passes its options' names)."""
    return (lambda field: names.get(field, field)) if names else (lambda field: field)


def check_whole_settings(settings, specs, label) -> None:
    """Each ``(field, lo, hi)`` of ``specs`` a whole number (not a bool) in [lo, hi] on
    ``settings``; a :class:`ParameterError` naming ``label(field)``, the value and the range."""
    for field, lo, hi in specs:
        v = getattr(settings, field)
        if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
            raise ParameterError(f"{label(field)} = {v!r} must be a whole number in [{lo}, {hi}]")
