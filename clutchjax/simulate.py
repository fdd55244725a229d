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
from . import thermal
from ._pytree import pytree_dataclass
from .config import SimConfig, check_step, thermal_plan
from .fan import fan_load_Nm
from .friction import sliding_torque_Nm
from .metrics import N_TACC, TACC, edges, field_max, line_delta, line_indices, uniformity
from .params import ParameterError, Params, _show, rpm_to_rad_s, validate
from .pressure import as_profile, pressure_Pa
from .thermal import convection_coefficient, heat_content_J, make_grid

__all__ = ["simulate", "rollout", "Metrics", "History", "Result", "ThermalMetrics", "ThermalHistory", "ThermalResult", "HISTORY_FIELDS"]


@pytree_dataclass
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
        peak_jerk_smooth_rad_s3: the smooth maximum of the sensor jerk over all steps
            (sharpness ``config.jerk_sharpness_s3_per_rad``), for gradients; ≥ the true peak.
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
    peak_jerk_smooth_rad_s3: Any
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


@pytree_dataclass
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


@pytree_dataclass
class Result:
    """What :func:`simulate` returns: driveline ``metrics``, decimated ``history`` and,
    when the thermal field is solved, ``thermal`` (a :class:`ThermalResult`, else None)."""

    metrics: Metrics
    history: History
    thermal: Any = None

    def metrics_dict(self) -> dict:
        """Driveline and thermal metrics as plain Python values (floats, bools; NaN becomes
        None)."""
        out = {}
        sources = [(self.metrics, Metrics)] + ([(self.thermal.metrics, ThermalMetrics)] if self.thermal is not None else [])
        for obj, f in ((o, f) for o, cls in sources for f in dataclasses.fields(cls)):
            v = np.asarray(getattr(obj, f.name))
            out[f.name] = [plain_value(x) for x in v.ravel()] if v.ndim else plain_value(v)
        return out


def plain_value(x):
    """A scalar metric as a plain Python value for JSON and CSV: bools stay bools, numbers
    become floats, NaN and infinities become None."""
    x = np.asarray(x)
    if x.dtype == bool:
        return bool(x)
    x = float(x)
    return x if math.isfinite(x) else None


def _record(params, y, acc):
    s, f = params.shafts, params.fan
    t_ec = s.input_stiffness_N_m_rad * y[dl.PHI_EC] + s.input_damping_N_m_s * (y[dl.W_E] - y[dl.W_C1])
    t_cv = s.output_stiffness_N_m_rad * y[dl.PHI_CV] + s.output_damping_N_m_s * (y[dl.W_C2] - y[dl.W_V])
    return jnp.stack(
        [
            acc[dl.A["pressure_Pa"]],
            y[dl.W_E],
            y[dl.W_C1],
            y[dl.W_C2],
            y[dl.W_V],
            acc[dl.A["friction_torque_Nm"]],
            acc[dl.A["engine_torque_Nm"]],
            t_ec,
            t_cv,
            fan_load_Nm(f, y[dl.W_V]),
            acc[dl.A["jerk_rad_s3"]],
            acc[dl.A["friction_work_J"]],
        ]
    )


@pytree_dataclass
class ThermalMetrics:
    """Thermal metrics of the friction disc (paper Sec. 3.2, Eq. 19). Temperatures in °C.

    Attributes:
        peak_temperature_C, peak_temperature_time_s: hottest node over the run, and when.
        peak_temperature_smooth_C: the smooth maximum over face nodes and thermal steps
            (sharpness ``config.peak_sharpness_per_K``), for gradients; ≥ the true peak.
        max_axial_delta_C, max_axial_delta_time_s: largest max − min along the axial line.
        max_radial_delta_C, max_radial_delta_time_s: the same along the radial line.
        uniformity_radial_max(_time_s), uniformity_axial_max(_time_s): largest U_T (Eq. 19,
            °C, n − 1) along the radial and the axial line.
        final_peak_temperature_C: hottest node at t_end.
        heat_in_J: heat that entered the disc through both faces; convective_loss_J: heat
            lost from r1 and r2; heat_content_change_J: ρc∫(T − T0)dV at t_end;
            thermal_energy_residual_J: heat_in − loss − content change (round-off).
        axial_line_r_m, radial_line_z_m: where the lines are.
        thermal_dt_s, thermal_steps, thermal_node_updates: the thermal step, the number of
            thermal steps, and nodes × steps.
    """

    peak_temperature_C: Any
    peak_temperature_time_s: Any
    peak_temperature_smooth_C: Any
    max_axial_delta_C: Any
    max_axial_delta_time_s: Any
    max_radial_delta_C: Any
    max_radial_delta_time_s: Any
    uniformity_radial_max: Any
    uniformity_radial_max_time_s: Any
    uniformity_axial_max: Any
    uniformity_axial_max_time_s: Any
    final_peak_temperature_C: Any
    heat_in_J: Any
    convective_loss_J: Any
    heat_content_change_J: Any
    thermal_energy_residual_J: Any
    axial_line_r_m: Any
    radial_line_z_m: Any
    thermal_dt_s: Any
    thermal_steps: Any
    thermal_node_updates: Any


@pytree_dataclass
class ThermalHistory:
    """Decimated thermal histories at the saved times (``Result.history.time_s``).

    ``peak_temperature_C``, ``max_axial_delta_C``, ``max_radial_delta_C``,
    ``uniformity_radial``, ``uniformity_axial``: (n_saved,); ``radial_line_C``:
    (n_saved, n_radial) along the radial line; ``axial_line_C``: (n_saved, n_axial)."""

    peak_temperature_C: Any
    max_axial_delta_C: Any
    max_radial_delta_C: Any
    uniformity_radial: Any
    uniformity_axial: Any
    radial_line_C: Any
    axial_line_C: Any


@pytree_dataclass
class ThermalResult:
    """The thermal part of a :class:`Result`: metrics, decimated histories, field
    snapshots ``field_C`` (n_snapshots, n_radial, n_axial) at ``snapshot_times_s``, and the
    grid coordinates ``r_m`` (n_radial,), ``z_m`` (n_axial,)."""

    metrics: ThermalMetrics
    history: ThermalHistory
    snapshot_times_s: Any
    field_C: Any
    r_m: Any
    z_m: Any


_METRIC_NAMES = {f.name for f in dataclasses.fields(Metrics)}


def _unroll(n: int) -> int:
    """Steps unrolled per loop iteration for a scan of length ``n``: the largest divisor up
    to 10 that still leaves a loop. A CPU while-loop iteration costs a few µs, several
    times a driveline step (measured: a 100-step block runs 5× faster unrolled by 10),
    while unrolling a whole block was slower (2×) than keeping a short loop."""
    return max(d for d in range(1, 11) if n % d == 0 and (d < n or n == 1))


# Inner loops this short are traced inline rather than as a scan.
_INLINE_STEPS = 10

_THERMAL_METRIC_NAMES = {f.name for f in dataclasses.fields(ThermalMetrics)}


def _thermal_record(field, j_line, k_line, peak=None, lines=None):
    axial, radial = (field[j_line, :], field[:, k_line]) if lines is None else lines
    peak = field_max(field) if peak is None else peak
    return jnp.concatenate(
        [
            jnp.stack([peak, line_delta(axial), line_delta(radial), uniformity(radial), uniformity(axial)]),
            radial,
            axial,
        ]
    )


def _snapshot_blocks(config, n_blocks):
    """For each outer block, the snapshot slot it fills (−1: none), the slot times, and
    whether slot 0 is the initial field (a requested time of 0). Requests that fall on the
    same saved point share one slot; times after the last saved point are not saved (the
    returned times say what was)."""
    block_dt = config.save_every * config.dt_s
    slots = np.full(n_blocks, -1, dtype=np.int32)
    times, initial = [], False
    for t in sorted(set(config.snapshot_times_s)):
        b = int(math.ceil(t / block_dt - 1e-9))
        if b == 0:
            if not initial:
                times.append(0.0)
                initial = True
            continue
        if b > n_blocks:
            break
        if slots[b - 1] < 0:
            slots[b - 1] = len(times)
            times.append(b * block_dt)
    return slots, times, initial


def _checkpointed_scan(body, carry, xs, n):
    """``lax.scan(body, carry, xs)`` (length ``n``) in segments of about √n iterations,
    each under ``jax.checkpoint``. Reverse mode then keeps one carry per segment and, while
    it works back through one segment, that segment's intermediates: about √n of each
    instead of n, for one extra forward pass. (Checkpointing every iteration as well,
    Griewank's two-level scheme, would cut memory further for a second extra pass; measured
    slower and not needed within 4 GiB: ``benchmarks/gradient_memory.py``.)"""
    seg = max(1, int(round(math.sqrt(n))))
    n_outer = n // seg
    head = n_outer * seg
    if n_outer < 2:
        return jax.lax.scan(jax.checkpoint(body), carry, xs)

    @jax.checkpoint
    def segment(c, xs_seg):
        return jax.lax.scan(body, c, xs_seg)

    def split(lo, hi, shape):
        return jax.tree_util.tree_map(lambda a: a[lo:hi].reshape(shape + a.shape[1:]), xs)

    carry, ys = jax.lax.scan(segment, carry, split(0, head, (n_outer, seg)))
    ys = jax.tree_util.tree_map(lambda a: a.reshape((head,) + a.shape[2:]), ys)
    if head < n:
        carry, ys_tail = segment(carry, split(head, n, (n - head,)))
        ys = jax.tree_util.tree_map(lambda a, b: jnp.concatenate([a, b], axis=0), ys, ys_tail)
    return carry, ys


@functools.partial(jax.jit, static_argnames=("config", "plan", "remat"))
def _rollout(params, profile, config, plan=None, remat=False):
    # Follow the dtype of the parameters (float64 under x64 for Python floats).
    dtype = jnp.result_type(*jax.tree_util.tree_leaves(params))
    thermal_on = plan is not None and plan.substeps > 0
    every = plan.every if thermal_on else 1
    c, th = params.clutch, params.thermal
    y0 = dl.initial_state(params, dtype)
    acc0 = dl.initial_accumulators(y0.dtype)
    dt = config.dt_s
    p_max = c.pressure_max_Pa
    n_block = config.save_every
    n_blocks = config.n_steps // n_block
    n_tail = (config.n_steps - n_blocks * n_block) // every
    acc0 = acc0.at[dl.A["pressure_Pa"]].set(pressure_Pa(profile, 0.0 * dt, p_max))

    if thermal_on:
        grid = make_grid(c, th, config.n_radial, config.n_axial)
        j_line, k_line = line_indices(config)
        t0 = jnp.asarray(th.initial_temperature_C, dtype)
        field0 = jnp.full((config.n_radial, config.n_axial), t0, dtype)
        tacc0 = jnp.zeros(N_TACC, dtype).at[TACC.index("peak_temperature_C")].set(t0)
        tacc0 = tacc0.at[TACC.index("smooth_shift_C")].set(t0).at[TACC.index("smooth_sum")].set(0.0)
        slots, snap_times, initial_snapshot = _snapshot_blocks(config, n_blocks)
        snaps0 = jnp.zeros((len(snap_times), config.n_radial, config.n_axial), dtype)
        if initial_snapshot:
            snaps0 = snaps0.at[0].set(field0)
        beta = config.peak_sharpness_per_K
        heat_share = th.heat_partition / c.n_pairs  # of the clutch's friction power, per disc face
        if th.coupling == "two-way":
            temps, factors = jnp.asarray(th.fade_temperatures_C, dtype), jnp.asarray(th.fade_factors, dtype)
    else:
        field0 = tacc0 = snaps0 = jnp.zeros((0,), dtype)
        slots = np.full(n_blocks, -1, dtype=np.int32)

    def driveline_step(carry, n, mu_scale):
        y, acc, energy = carry
        t = n * dt
        pressure = pressure_Pa(profile, t + 0.5 * dt, p_max)
        y, acc, info = dl.step(params, config, y, acc, t, pressure, mu_scale)
        return (y, acc, energy + dt * info["friction_power_W"]), None

    def thermal_update(field, tacc, power_W, w_disc, t_end):
        h_in = convection_coefficient(th, w_disc, c.radius_inner_m)
        h_out = convection_coefficient(th, w_disc, c.radius_outer_m)
        q_face = heat_share * power_W
        heat = loss = 0.0
        for _ in range(plan.substeps):
            field, q_in, q_out = thermal.step(grid, field, plan.dt_s, q_face, h_in, h_out, c.radius_inner_m, c.radius_outer_m, th.ambient_temperature_C)
            heat, loss = heat + q_in * plan.dt_s, loss + q_out * plan.dt_s
        # The running peak is taken over the two heated faces every thermal step (the
        # hottest nodes while heat flows in: the flux enters there) and over the whole
        # field at every saved point (block_peak): a full-field maximum every thermal step
        # cost 40 % of the forward pass and more of the backward one.
        face_0, face_1, axial, radial = edges(field, j_line, k_line)
        faces = jnp.concatenate([face_0, face_1])
        rec = _thermal_record(field, j_line, k_line, peak=field_max(faces), lines=(axial, radial))
        g = lambda k: tacc[TACC.index(k)]  # noqa: E731
        out = []
        for value, key in zip(rec[:5], ("peak_temperature_C", "max_axial_delta_C", "max_radial_delta_C", "uniformity_radial_max", "uniformity_axial_max")):
            better = value > g(key)
            out += [jnp.where(better, value, g(key)), jnp.where(better, t_end, g(key.removesuffix("_C") + "_time_s"))]
        # The log-sum-exp does not depend on the shift (it only keeps exp in range), so it
        # carries no derivative: that saves differentiating a max over the faces.
        shift = jax.lax.stop_gradient(jnp.maximum(g("smooth_shift_C"), jnp.max(faces)))
        total = g("smooth_sum") * jnp.exp(beta * (g("smooth_shift_C") - shift)) + jnp.sum(jnp.exp(beta * (faces - shift)))
        out += [shift, total, g("heat_in_J") + heat, g("convective_loss_J") + loss]
        return field, jnp.stack(out)

    def macro(carry, n0):
        y, acc, field, tacc = carry
        if thermal_on and th.coupling == "two-way":
            face_mean = jnp.sum(grid.face_weight * field[:, -1])
            mu_scale = jnp.interp(face_mean, temps, factors)
        else:
            mu_scale = 1.0
        inner = (y, acc, jnp.zeros((), dtype))
        if every <= _INLINE_STEPS:
            # A few steps are traced inline: a loop of two iterations cost more in its
            # bookkeeping than its steps, and much more in reverse mode.
            for i in range(every):
                inner, _ = driveline_step(inner, n0 + i, mu_scale)
        else:
            steps = n0 + jnp.arange(every, dtype=y0.dtype)
            inner, _ = jax.lax.scan(lambda cr, n: driveline_step(cr, n, mu_scale), inner, steps, unroll=_unroll(every))
        y, acc, energy = inner
        if thermal_on:
            w_disc = y[dl.W_C2] if th.disc_speed == "driven" else y[dl.W_C1]
            field, tacc = thermal_update(field, tacc, energy / (every * dt), w_disc, (n0 + every) * dt)
        return (y, acc, field, tacc), None

    def block(carry, xs):
        b, slot = xs
        state, snaps = carry
        starts = b * n_block + every * jnp.arange(n_block // every, dtype=y0.dtype)
        state, _ = jax.lax.scan(macro, state, starts, unroll=_unroll(n_block // every))
        y, acc, field, tacc = state
        rec = _record(params, y, acc)
        if thermal_on:
            trec = _thermal_record(field, j_line, k_line)
            i_peak = TACC.index("peak_temperature_C")
            hotter = trec[0] > tacc[i_peak]
            tacc = tacc.at[i_peak].set(jnp.where(hotter, trec[0], tacc[i_peak]))
            tacc = tacc.at[i_peak + 1].set(jnp.where(hotter, (b + 1) * n_block * dt, tacc[i_peak + 1]))
            state = (y, acc, field, tacc)
            rec = jnp.concatenate([rec, trec])
            if snaps.shape[0]:
                snaps = jax.lax.cond(slot >= 0, lambda s: s.at[jnp.maximum(slot, 0)].set(field), lambda s: s, snaps)
        return (state, snaps), rec

    state0 = (y0, acc0, field0, tacc0)
    xs = (jnp.arange(n_blocks, dtype=y0.dtype), jnp.asarray(slots))
    if remat:
        (state, snaps), rows = _checkpointed_scan(block, (state0, snaps0), xs, n_blocks)
    else:
        (state, snaps), rows = jax.lax.scan(block, (state0, snaps0), xs)
    if n_tail:
        state, _ = jax.lax.scan(macro, state, n_blocks * n_block + every * jnp.arange(n_tail, dtype=y0.dtype))
    y, acc, field, tacc = state
    row0 = _record(params, y0, acc0)
    if thermal_on:
        row0 = jnp.concatenate([row0, _thermal_record(field0, j_line, k_line)])
    rows = jnp.concatenate([row0[None], rows], axis=0)
    times = jnp.arange(n_blocks + 1, dtype=y0.dtype) * (n_block * dt)

    w_in = rpm_to_rad_s(params.engine.speed_rpm)
    d_ke = dl.kinetic_energy_J(params, y) - dl.kinetic_energy_J(params, y0)
    d_pe = dl.spring_energy_J(params, y) - dl.spring_energy_J(params, y0)
    g = lambda k: acc[dl.A[k]]  # noqa: E731
    n_dl = len(HISTORY_FIELDS) - 1
    # Accumulators named like Metrics fields go straight in; the rest are derived here.
    carried = {name: acc[i] for i, name in enumerate(dl.ACC) if name in _METRIC_NAMES}
    metrics = Metrics(
        **carried,
        initial_torque_Nm=sliding_torque_Nm(c, pressure_Pa(profile, 0.0 * dt, p_max), w_in),
        peak_jerk_smooth_rad_s3=g("jerk_smooth_shift") + jnp.log(g("jerk_smooth_sum")) / config.jerk_sharpness_s3_per_rad,
        locked=jnp.abs(y[dl.W_C1] - y[dl.W_C2]) < c.lock_tolerance_rad_s,
        final_slip_rad_s=y[dl.W_C1] - y[dl.W_C2],
        final_fan_speed_rad_s=y[dl.W_V],
        final_engine_speed_rad_s=y[dl.W_E],
        min_engine_speed_rad_s=jnp.min(rows[:, 1]),
        kinetic_energy_change_J=d_ke,
        spring_energy_change_J=d_pe,
        energy_residual_J=g("engine_work_J") - (d_ke + d_pe + g("damping_loss_J") + g("load_work_J") + g("friction_work_J")),
        finite=jnp.all(jnp.isfinite(y)) & jnp.all(jnp.isfinite(rows)) & jnp.all(jnp.isfinite(field)),
    )
    history = History(times, *(rows[:, i] for i in range(n_dl)))
    thermal_result = None
    if thermal_on:
        tg = lambda k: tacc[TACC.index(k)]  # noqa: E731
        trows = rows[:, n_dl:]
        nr, nz = config.n_radial, config.n_axial
        content = heat_content_J(grid, field, th.initial_temperature_C)
        n_thermal = (n_blocks * (n_block // every) + n_tail) * plan.substeps
        tm = ThermalMetrics(
            **{name: tacc[i] for i, name in enumerate(TACC) if name in _THERMAL_METRIC_NAMES},
            peak_temperature_smooth_C=tg("smooth_shift_C") + jnp.log(tg("smooth_sum")) / beta,
            final_peak_temperature_C=jnp.max(field),
            heat_content_change_J=content,
            thermal_energy_residual_J=tg("heat_in_J") - tg("convective_loss_J") - content,
            axial_line_r_m=grid.r_m[j_line],
            radial_line_z_m=grid.z_m[k_line],
            thermal_dt_s=jnp.asarray(plan.dt_s, dtype),
            thermal_steps=jnp.asarray(n_thermal),
            thermal_node_updates=jnp.asarray(n_thermal * nr * nz, jnp.float64 if dtype == jnp.float64 else jnp.float32),
        )
        th_hist = ThermalHistory(trows[:, 0], trows[:, 1], trows[:, 2], trows[:, 3], trows[:, 4], trows[:, 5 : 5 + nr], trows[:, 5 + nr :])
        thermal_result = ThermalResult(tm, th_hist, jnp.asarray(snap_times, dtype), snaps, grid.r_m, grid.z_m)
    return Result(metrics, history, thermal_result)


def _check_entry(params, config, default_hint=""):
    """The types at a public entry point (Python objects, so this is fine under ``jit``:
    the config is static and a traced ``params`` is still a :class:`Params`)."""
    if not isinstance(params, Params):
        raise ParameterError(f"params must be a clutchjax.Params, got {type(params).__name__}")
    if not isinstance(config, SimConfig):
        raise ParameterError(f"config = {_show(config)} must be a clutchjax.SimConfig{default_hint}, got {type(config).__name__}")


def rollout(params: Params, profile, config: SimConfig, plan=None, remat: bool = False) -> Result:
    """The jit-compiled simulation itself, for use inside ``jax.grad``/``vmap``/``jit``.

    Unlike :func:`simulate` it validates nothing (the parameters may be tracers): validate
    concrete parameters first with :func:`~clutchjax.params.validate` and
    :func:`~clutchjax.config.check_step`, and pass the static thermal ``plan`` from
    :func:`~clutchjax.config.thermal_plan` (``None``: driveline only). ``profile`` must be a
    profile pytree (see :func:`~clutchjax.pressure.as_profile`). ``remat=True`` checkpoints
    the scan over saved blocks in segments of about √n blocks (``jax.checkpoint``):
    reverse mode then stores about √n states and one segment's intermediates instead of
    every step's, for one extra forward pass. Use it for gradients of long or
    finely-gridded coupled runs (``benchmarks/gradient_memory.py`` measures both).

    Raises:
        ParameterError: when ``params`` is not a :class:`Params` or ``config`` not a
            :class:`SimConfig` (the only checks made here)."""
    _check_entry(params, config)
    return _rollout(params, profile, config, plan, remat)


def simulate(params: Params | None = None, profile="sigmoid", config: SimConfig | None = None) -> Result:
    """Simulate one clutch engagement.

    Args:
        params: a :class:`~clutchjax.params.Params` (default: the built-in set). Validated
            here when its values are concrete; under ``jax.jit``/``vmap``/``grad`` call
            :func:`~clutchjax.params.validate` yourself before transforming.
        profile: a pressure profile pytree (:mod:`clutchjax.pressure`), a strategy name or
            a callable ``t_s -> P_Pa``; clipped to ``[0, P_max]``.
        config: a static :class:`~clutchjax.config.SimConfig` (default step 1e-4 s, 3 s,
            thermal field on the paper's 401 × 61 grid; ``thermal=False`` skips it).

    Returns:
        :class:`Result` with ``metrics``, decimated ``history`` and ``thermal``. The dtype follows
        JAX's default float (enable ``jax_enable_x64`` for float64, as the CLI does).

    Raises:
        ParameterError: ``params`` not a :class:`Params`, ``config`` not a
            :class:`SimConfig`, or any value invalid (named, with its valid range), before
            anything is computed.
    """
    params = Params() if params is None else params
    config = SimConfig() if config is None else config
    _check_entry(params, config, " (or None for the defaults)")
    validate(params)
    check_step(params, config)
    plan = thermal_plan(params, config) if config.thermal else None
    return _rollout(params, as_profile(profile), config, plan)
