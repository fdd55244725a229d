"""The coupled simulation: one jit-compiled scan over named state.

A run is the driveline (:mod:`clutchjax.model.driveline`) and the disc's temperature field
(:mod:`clutchjax.model.thermal`) advanced together, with the running metrics
(:mod:`clutchjax.model.metrics`) accumulated in the same carry. Three pure functions make it:

- :func:`macro_step` advances the whole model by one macro step: ``plan.every`` driveline
  steps, then one thermal update with their mean friction power (the two-way coupling's
  μ(T) fade is read from the field at the start of the step);
- :func:`observe` returns one row of the decimated histories (named fields);
- :func:`finalize` turns the final carry into the :class:`~clutchjax.sim.results.Result`.

The outer scan runs one block of ``config.save_every`` steps per saved history point; the
inner scan runs the macro steps. With one-way coupling (no μ(T) fade) the same steps run as
two scans, the driveline alone and then the field driven by its mean friction power and disc
speed per macro step (:func:`_one_way_scans`): the same arithmetic, but a gradient of a
driveline metric then skips the field's reverse pass. Scalar metrics are accumulated every step, so the saved
histories never hold every step unless asked to (``save_dt_s = dt_s``).

:class:`Simulation` is the entry point for transformed use: built once from concrete
parameters and a configuration (validated, step checked, thermal sub-cycling planned), it is
called with a profile, optionally traced parameters and an initial state, and can be lowered
and compiled ahead of time. :func:`simulate` is one validated call of it; :func:`rollout`
the same scan for callers that hold their own thermal plan.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from ..model import control as ctl
from ..model import driveline as dl
from ..model import modal
from ..model import thermal
from ..model.pytree import pytree_dataclass
from ..model.config import SimConfig
from ..model.driveline import check_step
from ..model.fan import fan_load_Nm
from ..model.friction import sliding_torque_Nm
from ..model.metrics import (
    DrivelineTally,
    ThermalTally,
    driveline_tally,
    field_max,
    line_delta,
    line_indices,
    running_peak,
    smooth_max_value,
    continuous_peak_torque,
    thermal_tally,
    uniformity,
    update_driveline_tally,
    update_field_peak,
    update_thermal_tally,
    update_thermal_tally_rows,
)
from ..model.params import ParameterError, Params, short_repr, rpm_to_rad_s, validate
from ..model.pressure import as_profile, pressure_Pa
from .results import HISTORY_FIELDS, History, Metrics, Result, ThermalHistory, ThermalMetrics, ThermalResult, plain_value  # noqa: F401 - importable from here as before the move to results.py
from ..model.state import State, check_state, initial_state
from ..model.thermal import ThermalPlan, heat_content_J, make_grid, thermal_plan
from ..model.validity import params_in_range, warn_if_imprecise
from ..model.wear import wear_depth_m, wear_radii_m

__all__ = ["simulate", "rollout", "Simulation", "macro_step", "observe", "finalize", "Model", "Carry"]


@pytree_dataclass(static=("config", "plan", "lines"))
class Model:
    """What every step reads and none changes: ``params`` and ``profile`` (differentiable),
    the thermal ``grid`` (None without the field), and the static ``config``, thermal
    ``plan`` and ``lines`` (the nodes (j, k) of the axial and the radial line);
    ``start_mean_C``, the disc's mean temperature at the start (None until the start is
    known, and without the field); for the modal solver its operator ``modal`` and the
    per-mode factors of one macro step ``modal_factors`` (else None)."""

    params: Params
    profile: Any
    grid: Any
    config: SimConfig
    plan: ThermalPlan
    lines: tuple
    start_mean_C: Any = None
    modal: Any = None
    modal_factors: Any = None

    @property
    def is_modal(self) -> bool:
        """Whether the field is solved by the modal solver (its state a ModalState)."""
        return self.config.thermal and self.plan.solver == "modal"

    @property
    def controlled(self) -> bool:
        """Whether ``profile`` is a controller (:mod:`clutchjax.model.control`) rather than a
        bare pressure profile."""
        return ctl.is_controller(self.profile)

    @property
    def thermal_on(self) -> bool:
        return self.config.thermal

    @property
    def every(self) -> int:
        """Driveline steps per macro step."""
        return self.plan.every if self.config.thermal else 1


@pytree_dataclass
class Recent:
    """The last driveline step's values that the history rows show."""

    pressure_Pa: Any
    friction_torque_Nm: Any
    engine_torque_Nm: Any
    jerk_rad_s3: Any


@pytree_dataclass
class Carry:
    """The scan's carry: the model ``state``, the running ``driveline`` and ``thermal``
    tallies (the latter None without the field) and the ``recent`` step's values."""

    state: State
    driveline: DrivelineTally
    thermal: Any
    recent: Recent


def _driveline_step(model: Model, inner, n, mu_scale):
    """One driveline step number ``n`` (from t = n·dt) inside a macro step; ``inner`` is
    (driveline state, control state or None, tally, recent, friction energy of the macro
    step so far [J])."""
    p, config = model.params, model.config
    y, cs, tally, _, energy = inner
    dt = config.dt_s
    t = n * dt
    if cs is None:
        pressure = pressure_Pa(model.profile, t + 0.5 * dt, p.clutch.pressure_max_Pa)
    else:
        pressure, cs = ctl.command(model.profile, cs, p, t, dt)
    y, out = dl.step(p, config, y, pressure, mu_scale)
    if cs is not None:
        cs = ctl.sense(cs, y, dt, config.jerk_filter_s)
    w_resp = config.response_speed_fraction * rpm_to_rad_s(p.engine.speed_rpm)
    tally = update_driveline_tally(tally, out, t, dt, p.clutch.lock_tolerance_rad_s, w_resp, config.jerk_sharpness_s3_rad)
    recent = Recent(pressure, out.friction_torque_Nm, out.engine_torque_Nm, out.jerk_rad_s3)
    return (y, cs, tally, recent, energy + dt * out.friction_power_W), None


def _fade(model: Model, field_C):
    """Factor on μ from the mean friction-face temperature (the two-way coupling), else 1."""
    th = model.params.thermal
    if not model.thermal_on or th.coupling != "two-way":
        return 1.0
    if model.is_modal:
        dtype = field_C.coeffs.dtype
        face_mean = modal.face_mean_C(model.modal, field_C, th.ambient_temperature_C)
    else:
        dtype = field_C.dtype
        face_mean = jnp.sum(model.grid.face_weight * field_C[:, -1])
    return jnp.interp(face_mean, jnp.asarray(th.fade_temperatures_C, dtype), jnp.asarray(th.fade_factors, dtype))


def _driveline_steps(model: Model, carry: Carry, n0, mu_scale):
    """``model.every`` driveline steps from step number ``n0``: the new driveline state,
    control state, tally and recent values, and the friction energy of those steps [J]."""
    every = model.every
    inner = (carry.state.driveline, carry.state.control, carry.driveline, carry.recent, jnp.zeros((), n0.dtype))
    if every <= _INLINE_STEPS:
        # A few steps are traced inline: a loop of two iterations cost more in its
        # bookkeeping than its steps, and much more in reverse mode.
        for i in range(every):
            inner, _ = _driveline_step(model, inner, n0 + i, mu_scale)
    else:
        steps = n0 + jnp.arange(every, dtype=n0.dtype)
        inner, _ = jax.lax.scan(lambda cr, n: _driveline_step(model, cr, n, mu_scale), inner, steps, unroll=_unroll(every))
    return inner


def _disc_speed(model: Model, y):
    """The speed of the disc whose rims convect [rad/s] (``thermal.disc_speed``)."""
    return y.speed_driven_rad_s if model.params.thermal.disc_speed == "driven" else y.speed_driving_rad_s


def _thermal_update(model: Model, field, ttally, power_W, speed_rad_s, t_end):
    """One thermal macro step ending at ``t_end`` [s]: the field advanced with the mean
    friction power ``power_W`` [W] at disc speed ``speed_rad_s``, and the running tally."""
    field, heat, loss = thermal.advance(model.params, model.grid, field, model.plan, power_W, speed_rad_s)
    return field, update_thermal_tally(ttally, field, model.lines, heat, loss, t_end, model.config.peak_sharpness_per_K)


def macro_step(model: Model, carry: Carry, n0) -> Carry:
    """Advance the whole model by one macro step from step number ``n0``: ``model.every``
    driveline steps, then (with the field) one thermal update with their mean friction
    power and the running thermal metrics at its end."""
    every, dt = model.every, model.config.dt_s
    mu_scale = _fade(model, carry.state.field_C)
    y, cs, tally, recent, energy = _driveline_steps(model, carry, n0, mu_scale)
    field, ttally = carry.state.field_C, carry.thermal
    if model.thermal_on:
        field, ttally = _thermal_update(model, field, ttally, energy / (every * dt), _disc_speed(model, y), (n0 + every) * dt)
    return Carry(State(y, field, carry.state.wear_depth_m, cs), tally, ttally, recent)


def observe(model: Model, carry: Carry, time_s):
    """One row of the decimated histories at ``time_s`` [s]: a :class:`History` of
    scalars and, with the field, a :class:`ThermalHistory` of the lines (else None)."""
    row = _driveline_row(model, carry, time_s)
    if not model.thermal_on:
        return row, None
    return row, _thermal_row(model, carry.state.field_C, carry.thermal)


def _driveline_row(model: Model, carry: Carry, time_s) -> History:
    p, y, recent = model.params, carry.state.driveline, carry.recent
    t_ec, t_cv = dl.shaft_torques_Nm(p, y)
    return History(
        time_s=time_s,
        pressure_Pa=recent.pressure_Pa,
        speed_engine_rad_s=y.speed_engine_rad_s,
        speed_driving_rad_s=y.speed_driving_rad_s,
        speed_driven_rad_s=y.speed_driven_rad_s,
        speed_fan_rad_s=y.speed_fan_rad_s,
        friction_torque_Nm=recent.friction_torque_Nm,
        engine_torque_Nm=recent.engine_torque_Nm,
        input_shaft_torque_Nm=t_ec,
        output_shaft_torque_Nm=t_cv,
        fan_load_Nm=fan_load_Nm(p.fan, y.speed_fan_rad_s),
        jerk_rad_s3=recent.jerk_rad_s3,
        friction_work_J=carry.driveline.friction_work_J,
    )


def _thermal_row(model: Model, field, tally) -> ThermalHistory:
    j_line, k_line = model.lines
    axial, radial = field[j_line, :], field[:, k_line]
    # the mean from the heat balance (the field's heat content changes by exactly the heat in
    # less the heat convected): no pass over the field, which every saved row would pay
    mean = model.start_mean_C + (tally.heat_in_J - tally.convective_loss_J) / jnp.sum(model.grid.capacity_J_K)
    return ThermalHistory(field_max(field), line_delta(axial), line_delta(radial), uniformity(radial), uniformity(axial), radial, axial, jnp.min(field), mean)


def _all_finite(*trees):
    leaves = [x for t in trees for x in jax.tree_util.tree_leaves(t)]
    return functools.reduce(jnp.logical_and, [jnp.all(jnp.isfinite(x)) for x in leaves])


def _driveline_metrics(model: Model, start: State, carry: Carry, history: History, finite) -> Metrics:
    p, config = model.params, model.config
    c, y0, y, tally = p.clutch, start.driveline, carry.state.driveline, carry.driveline
    d_ke = dl.kinetic_energy_J(p, y) - dl.kinetic_energy_J(p, y0)
    d_pe = dl.spring_energy_J(p, y) - dl.spring_energy_J(p, y0)
    p0 = _pressure0(model, start)
    losses = d_ke + d_pe + tally.damping_loss_J + tally.load_work_J + tally.friction_work_J
    return Metrics(
        engagement_time_s=tally.engagement_time_s,
        response_time_s=tally.response_time_s,
        initial_torque_Nm=sliding_torque_Nm(c, p0, y0.speed_driving_rad_s - y0.speed_driven_rad_s),
        peak_torque_Nm=tally.peak_torque.value,
        peak_torque_time_s=tally.peak_torque.time_s,
        peak_torque_continuous_Nm=continuous_peak_torque(tally),
        friction_work_J=tally.friction_work_J,
        peak_jerk_rad_s3=tally.peak_jerk.value,
        peak_jerk_time_s=tally.peak_jerk.time_s,
        peak_jerk_smooth_rad_s3=smooth_max_value(tally.smooth_jerk, config.jerk_sharpness_s3_rad),
        peak_raw_jerk_rad_s3=tally.peak_raw_jerk_rad_s3,
        locked=jnp.abs(y.speed_driving_rad_s - y.speed_driven_rad_s) < c.lock_tolerance_rad_s,
        final_slip_rad_s=y.speed_driving_rad_s - y.speed_driven_rad_s,
        final_fan_speed_rad_s=y.speed_fan_rad_s,
        final_engine_speed_rad_s=y.speed_engine_rad_s,
        min_engine_speed_rad_s=jnp.min(history.speed_engine_rad_s),
        engine_work_J=tally.engine_work_J,
        damping_loss_J=tally.damping_loss_J,
        load_work_J=tally.load_work_J,
        kinetic_energy_change_J=d_ke,
        spring_energy_change_J=d_pe,
        energy_residual_J=tally.engine_work_J - losses,
        finite=finite,
        # traced with the run, so a vmap-ed batch flags its out-of-range members
        params_valid=params_in_range(p),
    )


def _thermal_metrics(model: Model, start: State, field, tally: ThermalTally, n_thermal: int) -> ThermalMetrics:
    grid, th, config = model.grid, model.params.thermal, model.config
    j_line, k_line = model.lines
    dtype = field.dtype
    content = heat_content_J(grid, field, th.initial_temperature_C) - heat_content_J(grid, start.field_C, th.initial_temperature_C)
    return ThermalMetrics(
        peak_temperature_C=tally.peak_temperature.value,
        peak_temperature_time_s=tally.peak_temperature.time_s,
        peak_temperature_smooth_C=smooth_max_value(tally.smooth_peak, config.peak_sharpness_per_K),
        max_axial_delta_C=tally.max_axial_delta.value,
        max_axial_delta_time_s=tally.max_axial_delta.time_s,
        max_radial_delta_C=tally.max_radial_delta.value,
        max_radial_delta_time_s=tally.max_radial_delta.time_s,
        uniformity_radial_max=tally.uniformity_radial_max.value,
        uniformity_radial_max_time_s=tally.uniformity_radial_max.time_s,
        uniformity_axial_max=tally.uniformity_axial_max.value,
        uniformity_axial_max_time_s=tally.uniformity_axial_max.time_s,
        final_peak_temperature_C=jnp.max(field),
        heat_in_J=tally.heat_in_J,
        convective_loss_J=tally.convective_loss_J,
        heat_content_change_J=content,
        thermal_energy_residual_J=tally.heat_in_J - tally.convective_loss_J - content,
        axial_line_r_m=grid.r_m[j_line],
        radial_line_z_m=grid.z_m[k_line],
        thermal_dt_s=jnp.asarray(model.plan.dt_s, dtype),
        thermal_steps=jnp.asarray(n_thermal),
        thermal_node_updates=jnp.asarray(n_thermal * config.n_radial * config.n_axial, jnp.float64 if dtype == jnp.float64 else jnp.float32),
    )


def finalize(model: Model, start: State, carry: Carry, history: History, lines, snapshots) -> Result:
    """The :class:`Result` of a run that started from ``start`` and ended with ``carry``,
    with its saved ``history`` and ``lines`` (a :class:`ThermalHistory` or None) and the
    field ``snapshots`` (times, fields)."""
    finite = _all_finite(carry.state, history, lines)
    metrics = _driveline_metrics(model, start, carry, history, finite)
    final = carry.state
    if final.wear_depth_m is not None:
        r = wear_radii_m(model.params, model.config.n_radial)
        final = dataclasses.replace(final, wear_depth_m=final.wear_depth_m + wear_depth_m(model.params, metrics.friction_work_J, r))
    if not model.thermal_on:
        return Result(metrics, history, None, final)
    config = model.config
    n_blocks = config.n_steps // config.save_every
    n_macro = n_blocks * (config.save_every // model.every) + (config.n_steps - n_blocks * config.save_every) // model.every
    tm = _thermal_metrics(model, start, carry.state.field_C, carry.thermal, n_macro * model.plan.substeps)
    times, fields = snapshots
    grid = model.grid
    return Result(metrics, history, ThermalResult(tm, lines, times, fields, grid.r_m, grid.z_m), final)


def _unroll(n: int, per: int = 1) -> int:
    """Iterations unrolled per loop iteration for a scan of length ``n`` whose body holds
    ``per`` driveline steps: the largest divisor of ``n`` that keeps at most 10 driveline
    steps per loop iteration and still leaves a loop. A CPU while-loop iteration costs a few
    µs, several times a driveline step (measured: a 100-step block runs 5× faster unrolled by
    10), while unrolling a whole block was slower (2×) than keeping a short loop. The bound is
    on the steps, not the iterations: 5 macro steps of 10 inlined driveline steps each, 50
    steps per iteration, made a gradient's program take 170 s to 15 min and more to compile
    (against 7-23 s), for no faster run (``benchmarks/unroll_compile.py``)."""
    return max(d for d in range(1, 11) if n % d == 0 and d * per <= max(per, 10) and (d < n or n == 1))


def _macro_unroll(model, n: int) -> int:
    """:func:`_unroll` for a scan of ``n`` macro steps of the coupled model or the driveline
    (``model.every`` driveline steps each, inlined up to :data:`_INLINE_STEPS`)."""
    return _unroll(n, min(model.every, _INLINE_STEPS))


# Inner loops this short are traced inline rather than as a scan.
_INLINE_STEPS = 10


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


def _packed_scan(body, carry, xs, **kwargs):
    """``lax.scan(body, carry, xs)`` with the carry's scalar leaves packed into one vector
    at the loop boundary (the arrays, the field, stay as they are). The step functions see
    the named carry; the loop carries one buffer instead of ~40 scalars, each of which XLA
    would otherwise copy every iteration (seen in the compiled program's while body)."""
    leaves, treedef = jax.tree_util.tree_flatten(carry)
    scalar = [i for i, x in enumerate(leaves) if jnp.ndim(x) == 0]
    if len(scalar) < 2 or len({jnp.result_type(leaves[i]) for i in scalar}) != 1:
        return jax.lax.scan(body, carry, xs, **kwargs)
    where = {i: k for k, i in enumerate(scalar)}

    def pack(tree):
        flat = jax.tree_util.tree_leaves(tree)
        return jnp.stack([flat[i] for i in scalar]), [x for i, x in enumerate(flat) if i not in where]

    def unpack(packed):
        vector, arrays = packed
        rest = iter(arrays)
        return jax.tree_util.tree_unflatten(treedef, [vector[where[i]] if i in where else next(rest) for i in range(len(leaves))])

    def packed_body(packed, x):
        new, y = body(unpack(packed), x)
        return pack(new), y

    packed, ys = jax.lax.scan(packed_body, pack(carry), xs, **kwargs)
    return unpack(packed), ys


def _macro_body(model: Model, carry: Carry, n0):
    return macro_step(model, carry, n0), None


def _block_step(model: Model, carry, xs):
    """One saved block: ``config.save_every`` driveline steps (as macro steps), then one
    history row, the whole-field peak and, where one is due, a field snapshot."""
    b, slot = xs
    state, snaps = carry
    n_block, dt = model.config.save_every, model.config.dt_s
    starts = _macro_starts(model, b, n_block // model.every)
    # With the field, each macro step is one loop iteration, and XLA copies every loop-carried
    # scalar it cannot update in place, so the carry is packed there. The driveline alone
    # (several steps per iteration) ran faster unpacked in exploratory timings; the paper
    # case's before/after timings are benchmarks/core_refactor.py's.
    scan = _packed_scan if model.thermal_on else jax.lax.scan
    state, _ = scan(functools.partial(_macro_body, model), state, starts, unroll=_macro_unroll(model, n_block // model.every))
    row, lines = observe(model, state, (b + 1) * (n_block * dt))
    if model.thermal_on:
        ttally, snaps = _saved_point_field(model, state.state.field_C, state.thermal, lines, b, slot, snaps)
        state = dataclasses.replace(state, thermal=ttally)
    return (state, snaps), _pack_row((row, lines))


def _saved_point_field(model: Model, field, ttally, lines, b, slot, snaps):
    """At the end of saved block ``b``: the whole field's peak (from its history row
    ``lines``) into the tally, and the field into its snapshot slot when one is due
    (the explicit solver; the modal one saves its states, :func:`_modal_block_end`)."""
    ttally = update_field_peak(ttally, lines.peak_temperature_C, (b + 1) * model.config.save_every * model.config.dt_s)
    if snaps.shape[0]:
        snaps = jax.lax.cond(slot >= 0, lambda s: s.at[jnp.maximum(slot, 0)].set(field), lambda s: s, snaps)
    return ttally, snaps


def _field_of(model: Model, field):
    """The field [°C] of the scan's thermal state (the state itself for the explicit solver)."""
    if model.is_modal:
        return modal.full_field(model.modal, field, model.params.thermal.ambient_temperature_C)
    return field


def _one_way(model: Model) -> bool:
    """Whether the field is on and does not act back on the driveline (no μ(T) fade)."""
    return model.thermal_on and model.params.thermal.coupling != "two-way"


def _driveline_macro(model: Model, carry: Carry, n0):
    """:func:`macro_step` without the field (one-way coupling): the driveline steps, and as
    output what the field's update needs, the mean friction power [W] and the disc speed
    [rad/s] of the macro step."""
    every, dt = model.every, model.config.dt_s
    y, cs, tally, recent, energy = _driveline_steps(model, carry, n0, 1.0)
    carry = Carry(State(y, None, carry.state.wear_depth_m, cs), tally, None, recent)
    return carry, jnp.stack([energy / (every * dt), _disc_speed(model, y)])


def _macro_starts(model: Model, b, count):
    """Step numbers of the ``count`` macro steps of block ``b``."""
    return b * model.config.save_every + model.every * jnp.arange(count, dtype=b.dtype)


def _driveline_block(model: Model, carry: Carry, b):
    """One saved block of the driveline alone (one-way coupling): its macro steps, then one
    history row; outputs the row and the field's inputs of each macro step."""
    n_block, dt = model.config.save_every, model.config.dt_s
    count = n_block // model.every
    carry, drive = jax.lax.scan(functools.partial(_driveline_macro, model), carry, _macro_starts(model, b, count), unroll=_macro_unroll(model, count))
    return carry, (_pack_row(_driveline_row(model, carry, (b + 1) * (n_block * dt))), drive)


def _thermal_macro(model: Model, carry, x):
    field, ttally = carry
    n0, drive = x
    return _thermal_update(model, field, ttally, drive[0], drive[1], (n0 + model.every) * model.config.dt_s), None


def _thermal_block(model: Model, carry, xs):
    """One saved block of the field driven by the driveline's outputs (one-way coupling):
    its thermal macro steps, then the lines, the whole-field peak and a due snapshot."""
    b, slot, drive = xs
    (field, ttally), snaps = carry
    count = model.config.save_every // model.every
    (field, ttally), _ = _packed_scan(functools.partial(_thermal_macro, model), (field, ttally), (_macro_starts(model, b, count), drive), unroll=_unroll(count))
    lines = _thermal_row(model, field, ttally)
    ttally, snaps = _saved_point_field(model, field, ttally, lines, b, slot, snaps)
    return ((field, ttally), snaps), _pack_row(lines)


def _one_way_scans(model: Model, carry0: Carry, snaps0, xs, n_blocks, n_tail, scan, remat):
    """The run with one-way coupling as two scans: the driveline alone, saving the mean
    friction power and the disc speed of every macro step, then the field driven by them.
    The same arithmetic as the coupled scan (:func:`macro_step`); but an objective of the
    driveline alone no longer carries the field through its reverse pass (nothing of the
    field scan reaches it, so its transpose is skipped), and each loop is the simpler one.
    Returns the final carry and the saved rows, as the coupled scan does (the field's rows
    unpacked for the modal solver, which saves them by super block)."""
    b, slots = xs
    dcarry0 = Carry(dataclasses.replace(carry0.state, field_C=None), carry0.driveline, None, carry0.recent)
    dcarry, (rows, drive) = scan(functools.partial(_driveline_block, model), dcarry0, b)
    dtype = b.dtype
    tail_starts = n_blocks * model.config.save_every + model.every * jnp.arange(n_tail, dtype=dtype)
    if n_tail:
        dcarry, drive_tail = jax.lax.scan(functools.partial(_driveline_macro, model), dcarry, tail_starts)
    tcarry0 = ((carry0.state.field_C, carry0.thermal), snaps0)
    if model.is_modal:
        tcarry, lines = _modal_supers(model, functools.partial(_modal_thermal_super, model), tcarry0, (b, slots, drive), n_blocks, remat)
    else:
        tcarry, lines = scan(functools.partial(_thermal_block, model), tcarry0, (b, slots, drive))
    (field, ttally), snaps = tcarry
    if n_tail and model.is_modal:
        field, ttally = _modal_steps(model, field, ttally, drive_tail, tail_starts)
    elif n_tail:
        (field, ttally), _ = jax.lax.scan(functools.partial(_thermal_macro, model), (field, ttally), (tail_starts, drive_tail))
    carry = Carry(dataclasses.replace(dcarry.state, field_C=field), dcarry.driveline, ttally, dcarry.recent)
    return carry, snaps, rows, lines


# -- The modal solver's scans. Its state is a ModalState in place of the field; each macro
# step outputs the few numbers from which the rows the metrics read are matrix products,
# done once per saved block for all its macro steps (update_thermal_tally_rows).


def _line_on_face(model: Model) -> bool:
    return model.lines[1] in (0, model.config.n_axial - 1)


def _modal_inputs(model: Model, power_W, speed_rad_s):
    """The face heat [W] and rim sink gains (:func:`~clutchjax.model.modal.sink_gain`) of
    macro steps with mean friction power ``power_W`` [W] at disc speed ``speed_rad_s``
    [rad/s] (scalars or arrays of steps)."""
    p = model.params
    c, th = p.clutch, p.thermal
    h_in = thermal.convection_coefficient(th, speed_rad_s, c.radius_inner_m)
    h_out = thermal.convection_coefficient(th, speed_rad_s, c.radius_outer_m)
    return thermal.face_heat_W(p, power_W), modal.sink_gain(model.modal, h_in, h_out)


def _modal_features(model: Model, mstate):
    """What the metrics need of one modal state, as few numbers: the face's and the radial
    line's features (:func:`~clutchjax.model.modal.face_features`; None when the radial line
    is a face), the axial line's amplitudes, and the heat convected in the step [J]."""
    op = model.modal
    face = modal.face_features(op, mstate, op.from_z[0])
    line = None if _line_on_face(model) else modal.face_features(op, mstate, op.from_z[model.lines[1]])
    return face, line, modal.axial_amplitudes(op, mstate), modal.convective_loss_J(op, mstate.rim_sink_K_s, model.plan.dt_s)


def _modal_advance(model: Model, mstate, face_heat_W, gain):
    """The modal state after macro steps with face heat (B,) [W] and sink gains (B, …),
    and the stacked features (:func:`_modal_features`) after each step."""
    op, factors = model.modal, model.modal_factors
    count = face_heat_W.shape[0]

    def body(ms, x):
        ms = modal.advance(op, factors, ms, *x)
        return ms, _modal_features(model, ms)

    if count <= _INLINE_STEPS:
        out = []
        for i in range(count):
            mstate, f = body(mstate, (face_heat_W[i], gain[i]))
            out.append(f)
        return mstate, jax.tree_util.tree_map(lambda *x: jnp.stack(x), *out)
    return jax.lax.scan(body, mstate, (face_heat_W, gain), unroll=_unroll(count))


def _modal_rows(model: Model, features):
    """The face, radial-line and axial-line rows [°C] of stacked features (B, …)."""
    op, ambient = model.modal, model.params.thermal.ambient_temperature_C
    face, line, axial, _ = features
    faces = modal.rows_from_features(op.face_weights, face, ambient)
    radial = faces if line is None else modal.rows_from_features(op.line_weights, line, ambient)
    return faces, radial, axial @ op.from_z.T + ambient


def _modal_tally(model: Model, ttally, features, face_heat_W, t_end, rows=None):
    """The thermal tally after the macro steps whose stacked ``features`` (B, …) and face
    heat (B,) [W] end at ``t_end`` (B,) [s]: the rows (:func:`_modal_rows`, unless given)
    as matrix products for all B at once. The two faces are equal (the field is symmetric
    about the mid-plane in the even modes), so one is taken, counted twice."""
    faces, radial, axial = _modal_rows(model, features) if rows is None else rows
    heat = 2.0 * model.plan.dt_s * face_heat_W
    return update_thermal_tally_rows(ttally, faces, axial, radial, heat, features[3], t_end, model.config.peak_sharpness_per_K, face_copies=2)


def _modal_steps(model: Model, mstate, ttally, drive, starts):
    """The field's macro steps from step numbers ``starts`` driven by ``drive`` (count, 2)
    (mean friction power [W], disc speed [rad/s]), and the tally after them."""
    q, gain = _modal_inputs(model, drive[:, 0], drive[:, 1])
    mstate, features = _modal_advance(model, mstate, q, gain)
    return mstate, _modal_tally(model, ttally, features, q, (starts + model.every) * model.config.dt_s)


def _modal_block_end(model: Model, mstate, slot, snaps):
    """At a saved point: the mid-plane row's features, and the modal state into its
    snapshot slot when one is due (``snaps``: the states of the snapshots, stacked; the
    fields are made from them after the run, so that a batch under ``vmap``, where the
    condition becomes a select, does not build a whole field at every saved point)."""
    op = model.modal
    if snaps.coeffs.shape[0]:
        # a select, not a cond: the slot's own value is written back when none is due, in
        # place, where a cond in the loop cost 10 % of the paper case's run (copies of its operands)
        i = jnp.maximum(slot, 0)
        snaps = jax.tree_util.tree_map(lambda a, x: a.at[i].set(jnp.where(slot >= 0, x, a[i])), snaps, mstate)
    return modal.face_features(op, mstate, op.from_z[model.config.n_axial // 2]), snaps


def _modal_saved(model: Model, ttally, features, face_heat_W, mids, b):
    """After the S saved blocks ``b`` (S,) of one super block, whose macro steps' stacked
    features are ``features`` (S, count, …) with face heat (S, count) [W], and whose
    mid-plane features at their ends are ``mids`` (S, F): the tally, and the S history rows
    (a :class:`ThermalHistory` of (S, …) arrays).

    The extremes of a row are over the rows that hold them: the hottest node is on a face and
    the coolest on the mid-plane (the field is symmetric about it and falls from the heated
    faces towards it)."""
    config, every = model.config, model.every
    n_block, dt = config.save_every, config.dt_s
    s, count = face_heat_W.shape
    flat = jax.tree_util.tree_map(lambda x: x.reshape((s * count,) + x.shape[2:]), features)
    starts = (b[:, None] * n_block + every * jnp.arange(count, dtype=b.dtype)[None, :]).reshape(-1)
    ttally0 = ttally
    rows = _modal_rows(model, flat)
    ttally = _modal_tally(model, ttally, flat, face_heat_W.reshape(-1), (starts + every) * dt, rows)
    faces, radial, axial = (x.reshape((s, count) + x.shape[1:])[:, -1] for x in rows)
    mid = modal.rows_from_features(model.modal.mid_weights, mids, model.params.thermal.ambient_temperature_C)
    rows = jnp.concatenate([faces, radial, mid, axial], axis=-1)
    net = (2.0 * model.plan.dt_s * face_heat_W - features[3]).sum(axis=1)
    content = ttally0.heat_in_J - ttally0.convective_loss_J + jnp.cumsum(net)
    mean = model.start_mean_C + content / jnp.sum(model.grid.capacity_J_K)
    lines = ThermalHistory(
        jnp.max(rows, axis=-1), line_delta(axial), line_delta(radial), uniformity(radial), uniformity(axial), radial, axial, jnp.min(rows, axis=-1), mean
    )
    block_end = (b + 1) * (n_block * dt)
    peak = ttally.peak_temperature
    best = jnp.argmax(lines.peak_temperature_C)
    ttally = dataclasses.replace(ttally, peak_temperature=running_peak(peak, lines.peak_temperature_C[best], block_end[best]))
    return ttally, lines


def _modal_thermal_super(model: Model, carry, xs):
    """S saved blocks of the field driven by the driveline's outputs (one-way coupling):
    the macro steps block by block (features only), then the rows of all of them."""
    b, slots, drive = xs
    (mstate, ttally), snaps = carry
    q, gain = _modal_inputs(model, drive[..., 0], drive[..., 1])

    def block(c, x):
        ms, sn = c
        slot, qb, gb = x
        ms, features = _modal_advance(model, ms, qb, gb)
        mid, sn = _modal_block_end(model, ms, slot, sn)
        return (ms, sn), (features, mid)

    (mstate, snaps), (features, mids) = jax.lax.scan(block, (mstate, snaps), (slots, q, gain))
    ttally, lines = _modal_saved(model, ttally, features, q, mids, b)
    return ((mstate, ttally), snaps), lines


def _modal_macro(model: Model, carry: Carry, n0):
    """:func:`macro_step` for the modal solver (two-way coupling): the fade from the modal
    state's face, the driveline steps, one modal step; outputs the step's face heat [W] and
    features."""
    every, dt = model.every, model.config.dt_s
    mstate = carry.state.field_C
    y, cs, tally, recent, energy = _driveline_steps(model, carry, n0, _fade(model, mstate))
    q, gain = _modal_inputs(model, energy / (every * dt), _disc_speed(model, y))
    mstate = modal.advance(model.modal, model.modal_factors, mstate, q, gain)
    return Carry(State(y, mstate, carry.state.wear_depth_m, cs), tally, carry.thermal, recent), (q, _modal_features(model, mstate))


def _modal_coupled(model: Model, carry: Carry, starts):
    """The coupled macro steps from step numbers ``starts``: the carry (its tally not yet
    updated), and the face heat [W] and features of each step."""
    return _packed_scan(functools.partial(_modal_macro, model), carry, starts, unroll=_macro_unroll(model, starts.shape[0]))


def _modal_coupled_super(model: Model, carry, xs):
    """S saved blocks of the coupled run (two-way coupling), then the rows of all of them."""
    b, slots = xs
    state, snaps = carry
    n_block, dt = model.config.save_every, model.config.dt_s

    def block(c, x):
        st, sn = c
        bb, slot = x
        st, (q, features) = _modal_coupled(model, st, _macro_starts(model, bb, n_block // model.every))
        mid, sn = _modal_block_end(model, st.state.field_C, slot, sn)
        return (st, sn), (_pack_row(_driveline_row(model, st, (bb + 1) * (n_block * dt))), q, features, mid)

    (state, snaps), (rows, q, features, mids) = jax.lax.scan(block, (state, snaps), (b, slots))
    ttally, lines = _modal_saved(model, state.thermal, features, q, mids, b)
    return (dataclasses.replace(state, thermal=ttally), snaps), (rows, lines)


def _modal_supers(model: Model, body, carry, xs, n_blocks, remat):
    """``body`` (one super block of S saved blocks) over the run's ``n_blocks`` blocks:
    a scan over the whole super blocks, then one call for the blocks left over. Outputs
    one entry per saved block. S is about 200 macro steps' worth: the rows are then one
    matrix product of a useful size, where one saved block's (5 steps by default) cost
    more in overhead than in arithmetic."""
    s = _super_size(n_blocks, max(1, round(_SUPER_STEPS / (model.config.save_every // model.every))))
    n_full = n_blocks // s

    def split(lo, hi, shape):
        return jax.tree_util.tree_map(lambda a: a[lo:hi].reshape(shape + a.shape[1:]), xs)

    outs = []
    if n_full:
        scan = functools.partial(_checkpointed_scan, n=n_full) if remat else jax.lax.scan
        carry, ys = scan(body, carry, split(0, n_full * s, (n_full, s)))
        outs.append(jax.tree_util.tree_map(lambda a: a.reshape((n_full * s,) + a.shape[2:]), ys))
    if n_blocks > n_full * s:
        carry, ys = body(carry, split(n_full * s, n_blocks, (n_blocks - n_full * s,)))
        outs.append(ys)
    return carry, jax.tree_util.tree_map(lambda *a: jnp.concatenate(a, axis=0), *outs)


# Macro steps per super block of the modal solver (_modal_supers).
_SUPER_STEPS = 200


def _super_size(n_blocks: int, target: int) -> int:
    """Saved blocks per super block: a divisor of ``n_blocks`` near ``target`` (within a
    factor 2), so that no left-over call compiles the body a second time; else ``target``."""
    if n_blocks <= target:
        return n_blocks
    near = [d for d in range(max(1, target // 2), 2 * target + 1) if n_blocks % d == 0]
    return min(near, key=lambda d: abs(d - target)) if near else target


def _start(model: Model, start: State | None, dtype) -> State:
    """The initial state in the run's dtype (default: the steady pre-engagement state).
    A controlled run without a control state starts its controller at rest
    (:func:`~clutchjax.model.control.initial_control`); a run of a bare profile drops one."""
    if start is None:
        start = initial_state(model.params, model.config, dtype)
    else:
        start = jax.tree_util.tree_map(lambda x: jnp.asarray(x).astype(dtype), start)
    if not model.controlled:
        return dataclasses.replace(start, control=None) if start.control is not None else start
    if start.control is None:
        start = dataclasses.replace(start, control=ctl.initial_control(model.profile, model.params, start.driveline, dtype))
    return start


def _pressure0(model: Model, start: State):
    """The plate pressure at t = 0 [Pa]."""
    if model.controlled:
        return start.control.pressure_Pa
    return pressure_Pa(model.profile, 0.0 * model.config.dt_s, model.params.clutch.pressure_max_Pa)


def _initial_carry(model: Model, start: State) -> Carry:
    dtype = start.driveline.speed_engine_rad_s.dtype
    p0 = _pressure0(model, start)
    zero = jnp.zeros((), dtype)
    thermal_tally0 = thermal_tally(start.field_C) if model.thermal_on else None
    return Carry(start, driveline_tally(dtype), thermal_tally0, Recent(jnp.asarray(p0, dtype), zero, zero, zero))


def _pack_row(row):
    """A history row with its scalars stacked into one vector (and its lines as they are):
    the scan then writes one output per saved block instead of one per field (a separate
    dynamic-update-slice each, every block)."""
    leaves = jax.tree_util.tree_leaves(row)
    return jnp.stack([x for x in leaves if jnp.ndim(x) == 0]), [x for x in leaves if jnp.ndim(x) != 0]


def _unpack_rows(packed, like):
    """The stacked rows of :func:`_pack_row` (one per saved block) as the pytree ``like``."""
    vector, arrays = packed
    leaves, treedef = jax.tree_util.tree_flatten(like)
    columns, rest = iter(range(vector.shape[-1])), iter(arrays)
    return jax.tree_util.tree_unflatten(treedef, [vector[:, next(columns)] if jnp.ndim(x) == 0 else next(rest) for x in leaves])


def _concat(first, rest):
    return jax.tree_util.tree_map(lambda a, b: jnp.concatenate([a[None], b], axis=0), first, rest)


@functools.partial(jax.jit, static_argnames=("n_radial", "n_axial", "n_modes", "lines"))
def _modal_operator(params, n_radial, n_axial, n_modes, lines):
    return modal.modal_operator(params, n_radial, n_axial, n_modes, lines)


def _operator_of(params, config, plan):
    """The modal operator of concrete ``params``, computed now (also inside a trace)."""
    args = (params, config.n_radial, config.n_axial, plan.modes, line_indices(config))
    op = _modal_operator(*args)
    if any(isinstance(x, jax.core.Tracer) for x in jax.tree_util.tree_leaves(op)):
        # called under a trace (jit of a function that calls the Simulation), which staged
        # the call: evaluate it here instead. Only then, as this evaluates op by op, 0.5 s in
        # a fresh process where the compiled call above is loaded from the cache in 0.04 s.
        with jax.ensure_compile_time_eval():
            op = _modal_operator(*args)
    return op


@functools.partial(jax.jit, static_argnames=("config", "plan", "remat"))
def rollout_unchecked(params, profile, start, config, plan, remat=False, operator=None):
    """The run (unvalidated); ``operator``: the modal operator of ``params`` when it is
    already at hand (:class:`Simulation` keeps its own parameters' one), else None to build
    it in the program (as it must be for traced parameters)."""
    # Follow the dtype of the parameters (float64 under x64 for Python floats).
    dtype = jnp.result_type(*jax.tree_util.tree_leaves(params))
    grid = make_grid(params.clutch, params.thermal, config.n_radial, config.n_axial) if config.thermal else None
    model = Model(params, profile, grid, config, plan or ThermalPlan(1, 0, config.dt_s, math.inf), line_indices(config))
    if model.is_modal:
        op = modal.modal_operator(params, config.n_radial, config.n_axial, plan.modes, model.lines) if operator is None else operator
        model = dataclasses.replace(model, modal=op, modal_factors=modal.modal_factors(op, plan.dt_s))
    start = _start(model, start, dtype)
    if config.thermal:
        model = dataclasses.replace(model, start_mean_C=jnp.sum(grid.capacity_J_K * start.field_C) / jnp.sum(grid.capacity_J_K))
    carry0 = _initial_carry(model, start)
    n_block, every = config.save_every, model.every
    n_blocks = config.n_steps // n_block
    n_tail = (config.n_steps - n_blocks * n_block) // every
    slots, snap_times, initial_snapshot = _snapshot_blocks(config, n_blocks) if config.thermal else (np.full(n_blocks, -1, np.int32), [], False)
    snaps0 = jnp.zeros((len(snap_times), config.n_radial, config.n_axial), dtype)
    if initial_snapshot:
        snaps0 = snaps0.at[0].set(start.field_C)
    snap_fields0 = snaps0
    if model.is_modal:  # the snapshots' modal states (their fields are made after the run)
        snaps0 = jax.tree_util.tree_map(
            lambda x: jnp.zeros((len(snap_times),) + x.shape, x.dtype), modal.initial_modes(model.modal, start.field_C, params.thermal.ambient_temperature_C)
        )
    xs = (jnp.arange(n_blocks, dtype=dtype), jnp.asarray(slots))
    scan = functools.partial(_checkpointed_scan, n=n_blocks) if remat else jax.lax.scan
    row0, lines0 = observe(model, carry0, jnp.zeros((), dtype))
    if model.is_modal:
        ambient = params.thermal.ambient_temperature_C
        carry0 = dataclasses.replace(carry0, state=dataclasses.replace(start, field_C=modal.initial_modes(model.modal, start.field_C, ambient)))
    tail_starts = n_blocks * n_block + every * jnp.arange(n_tail, dtype=dtype)
    if _one_way(model):
        carry, snaps, packed_rows, packed_lines = _one_way_scans(model, carry0, snaps0, xs, n_blocks, n_tail, scan, remat)
        rows, lines = _unpack_rows(packed_rows, row0), packed_lines if model.is_modal else _unpack_rows(packed_lines, lines0)
    elif model.is_modal:
        (carry, snaps), (packed, lines) = _modal_supers(model, functools.partial(_modal_coupled_super, model), (carry0, snaps0), xs, n_blocks, remat)
        rows = _unpack_rows(packed, row0)
        if n_tail:
            carry, (q, features) = _modal_coupled(model, carry, tail_starts)
            carry = dataclasses.replace(carry, thermal=_modal_tally(model, carry.thermal, features, q, (tail_starts + every) * config.dt_s))
    else:
        (carry, snaps), packed = scan(functools.partial(_block_step, model), (carry0, snaps0), xs)
        if n_tail:
            carry, _ = jax.lax.scan(functools.partial(_macro_body, model), carry, tail_starts)
        rows, lines = _unpack_rows(packed, (row0, lines0))
    if model.is_modal:
        carry = dataclasses.replace(carry, state=dataclasses.replace(carry.state, field_C=_field_of(model, carry.state.field_C)))
    history = _concat(row0, rows)
    lines = _concat(lines0, lines) if config.thermal else None
    if model.is_modal and len(snap_times):
        fields = jax.vmap(lambda st: _field_of(model, st))(snaps)
        snaps = fields.at[0].set(snap_fields0[0]) if initial_snapshot else fields
    elif model.is_modal:
        snaps = snap_fields0
    return finalize(model, start, carry, history, lines, (jnp.asarray(snap_times, dtype), snaps))


def _static_plan(config, plan):
    # Without the field any plan gives the same program: one cache entry for all of them.
    return plan if config.thermal else None


def _check_entry(params, config, default_hint=""):
    """The types at a public entry point (Python objects, so this is fine under ``jit``:
    the config is static and a traced ``params`` is still a :class:`Params`)."""
    if not isinstance(params, Params):
        raise ParameterError(f"params must be a clutchjax.Params, got {type(params).__name__}")
    if not isinstance(config, SimConfig):
        raise ParameterError(f"config = {short_repr(config)} must be a clutchjax.SimConfig{default_hint}, got {type(config).__name__}")


class Simulation:
    """A simulation prepared for many calls and for ``jax.grad``/``vmap``/``jit``.

    Built once from concrete parameters and a configuration, it validates the parameters
    (:func:`~clutchjax.model.params.validate`), checks the time step against the shafts
    (:func:`~clutchjax.model.driveline.check_step`) and plans the thermal sub-cycling
    (:func:`~clutchjax.model.thermal.thermal_plan`). Then::

        sim = Simulation(params, config)
        result = sim("sigmoid")                                      # a Result
        grad = jax.grad(lambda p: sim(profile, p).metrics.friction_work_J)(params)
        batch = jax.vmap(lambda q: sim(q).metrics)(profiles)
        compiled = sim.lower(profile).compile()                      # ahead of time
        later = sim(profile, initial_state=result.final_state)       # continue a run

    Parameters passed to a call are not validated (they may be tracers): they must keep the
    thermal plan stable (validate concrete ones, or plan from the worst case). With the modal
    solver, a call with the parameters it was built with passes their operator (the two
    eigen-decompositions and the row weights), computed once at the first such call; any
    other set builds its own inside the program. An
    ``initial_state`` is checked against the grid when it is concrete
    (:func:`~clutchjax.model.state.check_state`).

    Args:
        params: :class:`~clutchjax.model.params.Params` (default: the built-in set).
        config: static :class:`~clutchjax.model.config.SimConfig` (default: the paper's run).
        remat: checkpoint the scan over saved blocks in segments of about √n blocks
            (``jax.checkpoint``): reverse mode then stores about √n states and one
            segment's intermediates instead of every step's, for one extra forward pass
            (``benchmarks/gradient_memory.py`` measures both).

    Raises:
        ParameterError: ``params`` not a :class:`Params`, ``config`` not a
            :class:`SimConfig`, any value invalid or the step too coarse (named, with the
            valid range), before anything is computed.
    """

    def __init__(self, params: Params | None = None, config: SimConfig | None = None, *, remat: bool = False):
        params = Params() if params is None else params
        config = SimConfig() if config is None else config
        _check_entry(params, config, " (or None for the defaults)")
        validate(params)
        check_step(params, config)
        self.params, self.config, self.remat = params, config, bool(remat)
        self.plan = thermal_plan(params, config)
        self._operator = None

    def _operator_for(self, params):
        """The modal operator to pass to the program for ``params``: its own parameters'
        one, computed once and kept (the eigen-decompositions and the row weights are 12 %
        of a paper-case run), or None (another set, perhaps traced: built in the program)."""
        if params is not self.params or not (self.config.thermal and self.plan.solver == "modal"):
            return None
        if self._operator is None:
            self._operator = _operator_of(params, self.config, self.plan)
        return self._operator

    def _arguments(self, profile, params, initial_state):
        params = self.params if params is None else params
        if not isinstance(params, Params):
            raise ParameterError(f"params must be a clutchjax.Params, got {type(params).__name__}")
        if initial_state is not None:
            check_state(initial_state, self.config)
        if ctl.is_controller(profile):
            ctl.check_controller(profile)  # concrete values only: a traced controller passes
        return params, as_profile(profile), initial_state

    def __call__(self, profile="sigmoid", params: Params | None = None, initial_state: State | None = None) -> Result:
        """Run: a :class:`Result` for ``profile`` (a profile pytree, a strategy name or a
        callable ``t_s -> P_Pa``), with ``params`` (default: the ones built with) from
        ``initial_state`` (default: the steady pre-engagement state).

        Warns :class:`~clutchjax.model.validity.PrecisionWarning` when the result is concrete,
        float32, and its energy balance does not close (:func:`~clutchjax.model.validity.warn_if_imprecise`)."""
        result = self._run(profile, params, initial_state)
        warn_if_imprecise(result)
        return result

    def _run(self, profile, params, initial_state) -> Result:
        params, profile, start = self._arguments(profile, params, initial_state)
        return rollout_unchecked(params, profile, start, self.config, _static_plan(self.config, self.plan), self.remat, self._operator_for(params))

    def lower(self, profile="sigmoid", params: Params | None = None, initial_state: State | None = None):
        """The run lowered for these arguments (``jax.stages.Lowered``: ``.compile()``,
        ``.as_text()``, ``.cost_analysis()``)."""
        return self._lower(self._arguments(profile, params, initial_state))

    def _lower(self, arguments):
        params, profile, start = arguments
        return rollout_unchecked.lower(
            params, profile, start, config=self.config, plan=_static_plan(self.config, self.plan), remat=self.remat, operator=self._operator_for(params)
        )

    def compile(self, profile="sigmoid", params: Params | None = None, initial_state: State | None = None):
        """Compile ahead of time for arguments shaped like these; returns
        ``run(profile, params=None, initial_state=None) -> Result``, which neither traces
        nor compiles again (arguments of other shapes or dtypes are refused by JAX). Like a
        call, ``run`` warns :class:`~clutchjax.model.validity.PrecisionWarning` for an imprecise
        float32 result."""
        arguments = self._arguments(profile, params, initial_state)
        compiled = self._lower(arguments).compile()
        with_operator = self._operator_for(arguments[0]) is not None
        default = profile

        def run(profile=default, params: Params | None = None, initial_state: State | None = None) -> Result:
            arguments = self._arguments(profile, params, initial_state)
            operator = None
            if with_operator:  # the program takes the operator: the given parameters' own
                operator = self._operator_for(arguments[0])
                operator = _operator_of(arguments[0], self.config, self.plan) if operator is None else operator
            result = compiled(*arguments, operator=operator)
            warn_if_imprecise(result, stacklevel=3)
            return result

        return run

    def initial_state(self, params: Params | None = None) -> State:
        """The default initial state: the steady pre-engagement state of ``params``."""
        return initial_state(self.params if params is None else params, self.config)


def rollout(params: Params, profile, config: SimConfig, plan=None, remat: bool = False, initial_state: State | None = None) -> Result:
    """The jit-compiled simulation for callers that hold their own thermal ``plan``
    (for example one plan for a whole batch, from its worst case).

    Unlike :func:`simulate` it validates nothing about the parameters (they may be tracers):
    validate concrete ones first with :func:`~clutchjax.model.params.validate` and
    :func:`~clutchjax.model.driveline.check_step`, or use :class:`Simulation`, which does.
    ``profile`` must be a profile pytree (:func:`~clutchjax.model.pressure.as_profile`);
    ``plan`` is the static :func:`~clutchjax.model.thermal.thermal_plan` and is required when
    ``config.thermal`` is on; ``remat`` as for :class:`Simulation`.

    Raises:
        ParameterError: when ``params`` is not a :class:`Params`, ``config`` not a
            :class:`SimConfig`, ``config.thermal`` is on without a ``plan``, or a concrete
            ``initial_state`` does not fit the grid."""
    _check_entry(params, config)
    if config.thermal and not isinstance(plan, ThermalPlan):
        raise ParameterError(
            f"plan = {short_repr(plan)} must be a clutchjax.ThermalPlan when config.thermal is True: "
            "pass thermal_plan(params, config), or use clutchjax.Simulation, which plans it"
        )
    if initial_state is not None:
        check_state(initial_state, config)
    return rollout_unchecked(params, profile, initial_state, config, _static_plan(config, plan), remat)


def simulate(params: Params | None = None, profile="sigmoid", config: SimConfig | None = None, initial_state: State | None = None) -> Result:
    """Simulate one clutch engagement.

    Args:
        params: a :class:`~clutchjax.model.params.Params` (default: the built-in set). Validated
            here when its values are concrete; under ``jax.jit``/``vmap``/``grad`` use
            :class:`Simulation` (validated once, called with traced parameters).
        profile: a pressure profile pytree (:mod:`clutchjax.model.pressure`), a strategy name or
            a callable ``t_s -> P_Pa``; clipped to ``[0, P_max]``.
        config: a static :class:`~clutchjax.model.config.SimConfig` (default step 1e-4 s, 3 s,
            thermal field on the paper's 401 × 61 grid; ``thermal=False`` skips it).
        initial_state: a :class:`~clutchjax.model.state.State` to start from (for example the
            ``final_state`` of an earlier run, or :func:`~clutchjax.io.state_files.load_state`);
            default the steady pre-engagement state (fan at rest, disc at T0). The profile
            and every reported time start at 0 at this state.

    Returns:
        :class:`~clutchjax.sim.results.Result` with ``metrics``, decimated ``history``,
        ``thermal`` and ``final_state``. The dtype follows the parameters' (enable
        ``jax_enable_x64`` for float64, as the CLI does); a float32 result whose energy
        balance is off by more than :data:`~clutchjax.model.validity.PRECISION_RTOL` × the engine
        work warns :class:`~clutchjax.model.validity.PrecisionWarning`.

    Raises:
        ParameterError: ``params`` not a :class:`Params`, ``config`` not a
            :class:`SimConfig`, any value invalid, or an initial state that does not fit the
            grid (named, with its valid range), before anything is computed.
    """
    result = Simulation(params, config)._run(profile, None, initial_state)
    warn_if_imprecise(result)
    return result
