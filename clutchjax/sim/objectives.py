"""Differentiable engagement objectives and constraint penalties, for optimising the
pressure profile (issue 5; beyond the paper, whose four strategies are compared by hand).

:func:`objectives` reads the quantities an optimiser trades off from a :class:`Result`,
all of them differentiable with respect to the profile's parameters:

- ``friction_work_J``: W_f, Eq. 8 (an accumulated integral: smooth);
- ``peak_jerk_rad_s3``: the smooth maximum of the sensor jerk over all steps (log-sum-exp,
  sharpness ``SimConfig.jerk_sharpness_s3_rad``; ≥ the true peak, converges to it);
- ``peak_temperature_C``: the smooth maximum over the face nodes and thermal steps
  (sharpness ``SimConfig.peak_sharpness_per_K``; ≥ the true peak, converges to it);
- ``engagement_time_s``: the lock-up time, interpolated within its step so that it moves
  continuously with the parameters; where the clutch has not locked by ``t_end`` it is
  replaced by ``t_end·(1 + |final slip|/ω_in)``, which is continuous at locking and still
  has a gradient that pushes towards lock-up;
- ``peak_torque_Nm``: the largest |T_f| (a hard maximum: its derivative is the derivative
  at the peak step, piecewise smooth).

:class:`Constraints` holds the limits (a pytree, so a batch of problems can carry different
deadlines under ``vmap``), and :func:`penalty` turns them into a smooth quadratic exterior
penalty. :func:`weighted_sum` and :func:`chebyshev` are the two scalarisations of the three
main objectives (W_f, peak jerk, peak temperature).
"""

from __future__ import annotations

import math
from typing import Any

import jax
import jax.numpy as jnp

from ..model.pytree import pytree_dataclass
from ..model.params import rpm_to_rad_s

__all__ = ["Objectives", "Constraints", "objectives", "penalty", "weighted_sum", "chebyshev", "MAIN_OBJECTIVES"]

# The three objectives of the target and Pareto front, in this order.
MAIN_OBJECTIVES = ("friction_work_J", "peak_jerk_rad_s3", "peak_temperature_C")


@pytree_dataclass
class Objectives:
    """Differentiable engagement objectives (see the module docstring).

    Attributes:
        friction_work_J: W_f [J].
        peak_jerk_rad_s3: smooth peak sensor jerk [rad/s³].
        peak_temperature_C: smooth peak disc temperature [°C] (NaN without the thermal field).
        engagement_time_s: lock-up time, or its continuation when not locked [s].
        peak_torque_Nm: largest friction torque [N·m].
        max_rate_Pa_s: the profile's largest dP/dt [Pa/s] (0 when the profile cannot say).
    """

    friction_work_J: Any
    peak_jerk_rad_s3: Any
    peak_temperature_C: Any
    engagement_time_s: Any
    peak_torque_Nm: Any
    max_rate_Pa_s: Any

    def main(self):
        """(W_f, peak jerk, peak temperature) stacked along the last axis."""
        return jnp.stack([getattr(self, k) for k in MAIN_OBJECTIVES], axis=-1)


@pytree_dataclass
class Constraints:
    """Limits an optimised engagement must respect (``inf``: no limit).

    Attributes:
        deadline_s: lock-up no later than this [s].
        temperature_limit_C: peak disc temperature below this [°C]; default 250 °C, the
            lower end of the 250–300 °C range where copper-based dry friction material
            starts to fade.
        torque_cap_Nm: peak friction torque (the torque shock on the shafts) below this [N·m].
        rate_limit_Pa_s: actuator limit on dP/dt [Pa/s] (for families without a built-in
            limit; :class:`~clutchjax.model.pressure.Monotone` can enforce it by construction).
    """

    deadline_s: Any = math.inf
    temperature_limit_C: Any = 250.0
    torque_cap_Nm: Any = math.inf
    rate_limit_Pa_s: Any = math.inf


def objectives(result, params, profile=None, config=None) -> Objectives:
    """The :class:`Objectives` of one simulated engagement.

    Args:
        result: a :class:`~clutchjax.sim.results.Result` from ``rollout``/``simulate``.
        params: the :class:`~clutchjax.model.params.Params` it was run with.
        profile: the pressure profile (for ``max_rate_Pa_s``; optional).
        config: the :class:`~clutchjax.model.config.SimConfig` it was run with (for ``t_end``;
            default: the end of the saved history).
    """
    m = result.metrics
    t_end = result.history.time_s[..., -1] if config is None else config.t_end_s
    w_in = rpm_to_rad_s(params.engine.speed_rpm)
    unlocked_time = t_end * (1.0 + jnp.abs(m.final_slip_rad_s) / w_in)
    t_lock = jnp.where(m.locked & jnp.isfinite(m.engagement_time_s), m.engagement_time_s, unlocked_time)
    peak_t = result.thermal.metrics.peak_temperature_smooth_C if result.thermal is not None else jnp.nan * m.friction_work_J
    p_max = params.clutch.pressure_max_Pa
    rate = profile.max_rate_Pa_s(p_max) if profile is not None and hasattr(profile, "max_rate_Pa_s") else 0.0 * m.friction_work_J
    return Objectives(m.friction_work_J, m.peak_jerk_smooth_rad_s3, peak_t, t_lock, m.peak_torque_Nm, rate)


def _excess(value, limit, scale):
    return jnp.maximum(jnp.where(jnp.isfinite(limit), value - limit, -1.0), 0.0) / scale


def penalty(obj: Objectives, constraints: Constraints, time_scale_s=0.01, temperature_scale_K=1.0, torque_scale_Nm=10.0, rate_scale_Pa_s=1e4):
    """Quadratic exterior penalty Σ (max(0, g − limit)/scale)² of the constraints: zero
    when all hold, smooth (C¹) across their boundaries. The scales say how much violation
    counts as one unit (defaults: 10 ms late, 1 K too hot, 10 N·m over the cap, 10 kPa/s
    too fast)."""
    c = constraints
    terms = [
        _excess(obj.engagement_time_s, c.deadline_s, time_scale_s),
        _excess(obj.peak_temperature_C, c.temperature_limit_C, temperature_scale_K),
        _excess(obj.peak_torque_Nm, c.torque_cap_Nm, torque_scale_Nm),
        _excess(obj.max_rate_Pa_s, c.rate_limit_Pa_s, rate_scale_Pa_s),
    ]
    return sum(t**2 for t in terms)


def weighted_sum(obj: Objectives, weights, reference):
    """Σ w_i·f_i/ref_i over the three main objectives (W_f, peak jerk, peak temperature)."""
    return jnp.sum(jnp.asarray(weights) * obj.main() / jnp.asarray(reference), axis=-1)


def chebyshev(obj: Objectives, weights, reference, sharpness=200.0, augment=1e-2):
    """Smoothed augmented Chebyshev scalarisation of the three main objectives:
    smoothmax_i(w_i·(f_i/ref_i − 1)) + augment·Σ w_i·(f_i/ref_i − 1), with the smooth
    maximum a log-sum-exp of the given ``sharpness`` (it exceeds the maximum by at most
    log(3)/sharpness). Below zero exactly when every objective is better than its
    ``reference`` (for positive weights): minimising it against a paper strategy's values
    looks for a profile that dominates the strategy."""
    d = jnp.asarray(weights) * (obj.main() / jnp.asarray(reference) - 1.0)
    top = jax.lax.stop_gradient(jnp.max(d, axis=-1, keepdims=True))  # only keeps exp in range
    smooth = top[..., 0] + jnp.log(jnp.sum(jnp.exp(sharpness * (d - top)), axis=-1)) / sharpness
    return smooth + augment * jnp.sum(d, axis=-1)
