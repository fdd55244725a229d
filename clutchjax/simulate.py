"""Roll the driveline step out in time: one jit-compiled nested ``lax.scan``.

The outer scan runs one block of ``config.save_every`` steps per saved history point; the
inner scan runs the steps. Scalar metrics are accumulated in the carry every step, so the
saved (decimated) histories never hold every step unless asked to (``save_dt_s = dt_s``).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from . import driveline as dl
from .config import SimConfig, check_step
from .fan import fan_load_Nm
from .friction import sliding_torque_Nm
from .params import Params, rpm_to_rad_s, validate
from .pressure import as_profile, pressure_Pa

__all__ = ["simulate", "Metrics", "History", "Result", "HISTORY_FIELDS"]


def _pytree(cls):
    cls = dataclasses.dataclass(frozen=True)(cls)
    return jax.tree_util.register_dataclass(cls, data_fields=[f.name for f in dataclasses.fields(cls)], meta_fields=[])


@_pytree
class Metrics:
    """Engagement metrics (paper Sec. 2.4, 3.2). All arrays (batched under vmap).

    Attributes:
        engagement_time_s: lock-up time, where the slip reaches zero [s] (NaN if never).
        response_time_s: when the driven disc first reaches ``config.response_speed_fraction``
            of the input speed [s] (our definition; the paper does not define its 0.314 s).
        initial_torque_Nm: sliding friction torque at t = 0 [N·m].
        peak_torque_Nm, peak_torque_time_s: largest |T_f| and when [N·m, s].
        friction_work_J: W_f = ∫ T_f·|ω_rel| dt, Eq. 8 [J].
        peak_jerk_rad_s3, peak_jerk_time_s: largest |d²ω_c2/dt²| seen through the speed
            sensor of time constant ``config.jerk_filter_s`` (step-converged) [rad/s³, s].
        peak_raw_jerk_rad_s3: largest step-wise second difference of ω_c2 [rad/s³]; grows
            like 1/dt at lock-up (MODEL.md §4), reported only to show that dependence.
        locked: True when the final slip is below the lock tolerance Δω.
        final_slip_rad_s, final_fan_speed_rad_s, final_engine_speed_rad_s: at t_end.
        min_engine_speed_rad_s: lowest engine speed seen in the saved history [rad/s].
        engine_work_J, damping_loss_J, load_work_J: work of the engine, losses in all
            dampers, work against the fan load [J].
        kinetic_energy_change_J, spring_energy_change_J: over the run [J].
        energy_residual_J: engine work − (ΔKE + ΔPE + damping + load + W_f) [J]; O(dt).
        finite: False if any state went non-finite.
    """

    engagement_time_s: Any
    response_time_s: Any
    initial_torque_Nm: Any
    peak_torque_Nm: Any
    peak_torque_time_s: Any
    friction_work_J: Any
    peak_jerk_rad_s3: Any
    peak_jerk_time_s: Any
    peak_raw_jerk_rad_s3: Any
    locked: Any
    final_slip_rad_s: Any
    final_fan_speed_rad_s: Any
    final_engine_speed_rad_s: Any
    min_engine_speed_rad_s: Any
    engine_work_J: Any
    damping_loss_J: Any
    load_work_J: Any
    kinetic_energy_change_J: Any
    spring_energy_change_J: Any
    energy_residual_J: Any
    finite: Any


HISTORY_FIELDS = {
    "time_s": "s",
    "pressure_Pa": "Pa",
    "speed_engine_rad_s": "rad/s",
    "speed_driving_rad_s": "rad/s",
    "speed_driven_rad_s": "rad/s",
    "speed_fan_rad_s": "rad/s",
    "friction_torque_Nm": "N·m",
    "engine_torque_Nm": "N·m",
    "input_shaft_torque_Nm": "N·m",
    "output_shaft_torque_Nm": "N·m",
    "fan_load_Nm": "N·m",
    "jerk_rad_s3": "rad/s³",
    "friction_work_J": "J",
}


@_pytree
class History:
    """Decimated time histories, one row per saved point, t = 0 first (units in
    :data:`HISTORY_FIELDS`). Each field has shape ``(n_saved,)`` (plus batch axes)."""

    time_s: Any
    pressure_Pa: Any
    speed_engine_rad_s: Any
    speed_driving_rad_s: Any
    speed_driven_rad_s: Any
    speed_fan_rad_s: Any
    friction_torque_Nm: Any
    engine_torque_Nm: Any
    input_shaft_torque_Nm: Any
    output_shaft_torque_Nm: Any
    fan_load_Nm: Any
    jerk_rad_s3: Any
    friction_work_J: Any


@_pytree
class Result:
    """What :func:`simulate` returns: ``metrics`` and decimated ``history``."""

    metrics: Metrics
    history: History

    def metrics_dict(self) -> dict:
        """Metrics as plain Python values (floats, bools; NaN becomes None)."""
        out = {}
        for f in dataclasses.fields(Metrics):
            v = np.asarray(getattr(self.metrics, f.name))
            if v.ndim:
                out[f.name] = [None if (x.dtype.kind == "f" and not math.isfinite(x)) else x.item() for x in v.ravel()]
            elif v.dtype == bool:
                out[f.name] = bool(v)
            else:
                out[f.name] = None if not math.isfinite(float(v)) else float(v)
        return out


def _record(params, y, acc):
    s, f = params.shafts, params.fan
    t_ec = s.input_stiffness_N_m_rad * y[dl.PHI_EC] + s.input_damping_N_m_s * (y[dl.W_E] - y[dl.W_C1])
    t_cv = s.output_stiffness_N_m_rad * y[dl.PHI_CV] + s.output_damping_N_m_s * (y[dl.W_C2] - y[dl.W_V])
    return jnp.stack([
        acc[dl.A["pressure_Pa"]], y[dl.W_E], y[dl.W_C1], y[dl.W_C2], y[dl.W_V],
        acc[dl.A["friction_torque_Nm"]], acc[dl.A["engine_torque_Nm"]], t_ec, t_cv,
        fan_load_Nm(f, y[dl.W_V]), acc[dl.A["jerk_rad_s3"]], acc[dl.A["friction_work_J"]],
    ])


@functools.partial(jax.jit, static_argnames=("config",))
def _rollout(params, profile, config):
    # Follow the dtype of the parameters (float64 under x64 for Python floats).
    dtype = jnp.result_type(*jax.tree_util.tree_leaves(params))
    y0 = dl.initial_state(params, dtype)
    acc0 = dl.initial_accumulators(y0.dtype)
    dt = config.dt_s
    p_max = params.clutch.pressure_max_Pa
    n_block, n_blocks = config.save_every, config.n_steps // config.save_every
    n_tail = config.n_steps - n_blocks * n_block

    def one(carry, n):
        y, acc = carry
        t = n * dt
        pressure = pressure_Pa(profile, t + 0.5 * dt, p_max)
        y, acc, _ = dl.step(params, config, y, acc, t, pressure)
        return (y, acc), None

    def block(carry, b):
        steps = b * n_block + jnp.arange(n_block, dtype=y0.dtype)
        carry, _ = jax.lax.scan(one, carry, steps)
        return carry, _record(params, *carry)

    acc0 = acc0.at[dl.A["pressure_Pa"]].set(pressure_Pa(profile, 0.0 * dt, p_max))
    carry, rows = jax.lax.scan(block, (y0, acc0), jnp.arange(n_blocks, dtype=y0.dtype))
    if n_tail:
        carry, _ = jax.lax.scan(one, carry, n_blocks * n_block + jnp.arange(n_tail, dtype=y0.dtype))
    rows = jnp.concatenate([_record(params, y0, acc0)[None], rows], axis=0)
    times = jnp.arange(n_blocks + 1, dtype=y0.dtype) * (n_block * dt)
    y, acc = carry

    w_in = rpm_to_rad_s(params.engine.speed_rpm)
    d_ke = dl.kinetic_energy_J(params, y) - dl.kinetic_energy_J(params, y0)
    d_pe = dl.spring_energy_J(params, y) - dl.spring_energy_J(params, y0)
    g = lambda k: acc[dl.A[k]]  # noqa: E731
    metrics = Metrics(
        engagement_time_s=g("engagement_time_s"),
        response_time_s=g("response_time_s"),
        initial_torque_Nm=sliding_torque_Nm(params.clutch, pressure_Pa(profile, 0.0 * dt, p_max), w_in),
        peak_torque_Nm=g("peak_torque_Nm"),
        peak_torque_time_s=g("peak_torque_time_s"),
        friction_work_J=g("friction_work_J"),
        peak_jerk_rad_s3=g("peak_jerk_rad_s3"),
        peak_jerk_time_s=g("peak_jerk_time_s"),
        peak_raw_jerk_rad_s3=g("peak_raw_jerk_rad_s3"),
        locked=jnp.abs(y[dl.W_C1] - y[dl.W_C2]) < params.clutch.lock_tolerance_rad_s,
        final_slip_rad_s=y[dl.W_C1] - y[dl.W_C2],
        final_fan_speed_rad_s=y[dl.W_V],
        final_engine_speed_rad_s=y[dl.W_E],
        min_engine_speed_rad_s=jnp.min(rows[:, 1]),
        engine_work_J=g("engine_work_J"),
        damping_loss_J=g("damping_loss_J"),
        load_work_J=g("load_work_J"),
        kinetic_energy_change_J=d_ke,
        spring_energy_change_J=d_pe,
        energy_residual_J=g("engine_work_J") - (d_ke + d_pe + g("damping_loss_J") + g("load_work_J") + g("friction_work_J")),
        finite=jnp.all(jnp.isfinite(y)) & jnp.all(jnp.isfinite(rows)),
    )
    history = History(times, *(rows[:, i] for i in range(rows.shape[1])))
    return Result(metrics, history)


def simulate(params: Params | None = None, profile="sigmoid", config: SimConfig | None = None) -> Result:
    """Simulate one clutch engagement.

    Args:
        params: a :class:`~clutchjax.params.Params` (default: the built-in set). Validated
            here when its values are concrete; under ``jax.jit``/``vmap``/``grad`` call
            :func:`~clutchjax.params.validate` yourself before transforming.
        profile: a pressure profile pytree (:mod:`clutchjax.pressure`), a strategy name or
            a callable ``t_s -> P_Pa``; clipped to ``[0, P_max]``.
        config: a static :class:`~clutchjax.config.SimConfig` (default step 1e-4 s, 3 s).

    Returns:
        :class:`Result` with ``metrics`` and decimated ``history``. The dtype follows
        JAX's default float (enable ``jax_enable_x64`` for float64, as the CLI does).
    """
    params = Params() if params is None else params
    config = SimConfig() if config is None else config
    validate(params)
    check_step(params, config)
    return _rollout(params, as_profile(profile), config)
