"""Engagement metrics as running tallies (paper Eq. 7–8, 19 and Sections 2.4, 3.2).

Every metric that a run reports and that is not read off the final state is accumulated
step by step in a named tally carried through the scan: :class:`DrivelineTally` (works,
peaks, lock-up and response times) and :class:`ThermalTally` (temperature peaks, line
differences, uniformity, heat balance). Two helpers define the running quantities once:
:func:`running_peak` (a maximum and when it occurred) and :func:`smooth_max_update` (a
streaming log-sum-exp, the differentiable peak). The line metrics of the temperature field
(:func:`uniformity`, :func:`line_delta`) and the cheap-to-differentiate field reductions
(:func:`field_max`, :func:`faces_and_lines`) are here too.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Any

import jax
import jax.numpy as jnp

from .pytree import pytree_dataclass

__all__ = [
    "Peak",
    "SmoothMax",
    "running_peak",
    "smooth_max_update",
    "smooth_max_value",
    "DrivelineTally",
    "ThermalTally",
    "driveline_tally",
    "update_driveline_tally",
    "continuous_peak_torque",
    "thermal_tally",
    "update_thermal_tally",
    "update_thermal_tally_rows",
    "uniformity",
    "line_delta",
    "line_indices",
    "field_max",
    "faces_and_lines",
    "update_field_peak",
]


@jax.custom_jvp
def field_max(x):
    """``jnp.max(x)`` whose derivative is the derivative at one maximising node (the first).

    The same value and the same derivative almost everywhere (wherever the maximum is
    unique) as ``jnp.max``, but its linearisation is one gather instead of a full-size
    mask, count and division: the peak temperature is taken every thermal step, and with
    ``jnp.max`` its backward pass cost more than the heat equation's (measured in
    ``benchmarks/gradient_memory.py``)."""
    return jnp.max(x)


@field_max.defjvp
def _field_max_jvp(primals, tangents):
    (x,), (dx,) = primals, tangents
    i = jnp.argmax(x.ravel())
    return x.ravel()[i], dx.ravel()[i]


@functools.partial(jax.custom_vjp, nondiff_argnums=(1, 2))
def faces_and_lines(field, j_line, k_line):
    """The rows of ``field`` (Nr, Nz) the metrics read: the faces z = 0 and z = H_f (each
    (Nr,)), the axial line at radial node ``j_line`` (Nz,) and the radial line at axial node
    ``k_line`` (Nr,).

    Differentiating four slices the plain way pads each cotangent to a full field and adds
    them, pass after pass, every thermal step; here the backward pass builds the field's
    cotangent in one elementwise pass (measured in ``benchmarks/gradient_memory.py``)."""
    return field[:, 0], field[:, -1], field[j_line, :], field[:, k_line]


def _faces_and_lines_fwd(field, j_line, k_line):
    return faces_and_lines(field, j_line, k_line), jnp.zeros((), field.dtype)


def _faces_and_lines_bwd(j_line, k_line, res, cts):
    c0, c1, ca, cr = cts
    nr, nz = c0.shape[0], ca.shape[0]
    r = jnp.arange(nr)[:, None]
    z = jnp.arange(nz)[None, :]
    zero = jnp.zeros((), c0.dtype) + res
    ct = jnp.where(z == 0, c0[:, None], zero) + jnp.where(z == nz - 1, c1[:, None], zero)
    ct = ct + jnp.where(r == j_line, ca[None, :], zero) + jnp.where(z == k_line, cr[:, None], zero)
    return (ct,)


faces_and_lines.defvjp(_faces_and_lines_fwd, _faces_and_lines_bwd)


def uniformity(values_C):
    """Uniformity coefficient U_T = T_std / T_ave of node temperatures in °C (Eq. 19), with
    the sample standard deviation (n − 1). Dimensionless; 0 for a uniform line. Over the last
    axis (a stack of lines gives one coefficient each)."""
    mean = jnp.mean(values_C, axis=-1, keepdims=True)
    ss = jnp.sum((values_C - mean) ** 2, axis=-1) / (values_C.shape[-1] - 1)
    mean = mean[..., 0]
    # sqrt has an infinite slope at 0 (a uniform line: no heat yet), which would turn the
    # gradient into NaN; the guarded form has slope 0 there and is exact elsewhere.
    positive = ss > 0
    std = jnp.where(positive, jnp.sqrt(jnp.where(positive, ss, 1.0)), 0.0)
    return std / mean


def line_delta(values_C):
    """Largest temperature difference along a line of nodes [K] (the paper's "maximum
    temperature gradient", quoted in °C), over the last axis."""
    return jnp.max(values_C, axis=-1) - jnp.min(values_C, axis=-1)


def line_indices(config):
    """Zero-based node indices (radial node of the axial line, axial node of the radial
    line) for ``config`` (the paper's nodes (398, :) and (:, 60) on its 401 × 61 grid)."""
    j = int(round(config.axial_line_r_fraction * (config.n_radial - 1)))
    k = int(round(config.radial_line_z_fraction * (config.n_axial - 1)))
    return j, k


@pytree_dataclass
class Peak:
    """A running maximum ``value`` and the time it was reached ``time_s`` [s]."""

    value: Any
    time_s: Any


def running_peak(peak: Peak, value, time_s) -> Peak:
    """``peak`` updated with ``value`` seen at ``time_s``: a strictly larger value replaces
    it (the first time a maximum is reached is kept)."""
    better = value > peak.value
    return Peak(jnp.where(better, value, peak.value), jnp.where(better, time_s, peak.time_s))


@pytree_dataclass
class SmoothMax:
    """A streaming log-sum-exp (1/β)·log Σ exp(β·x): a running ``shift`` (the largest x so
    far, which keeps exp in range) and the ``total`` Σ exp(β·(x − shift))."""

    shift: Any
    total: Any


def smooth_max_update(acc: SmoothMax, values, sharpness, copies=1) -> SmoothMax:
    """``acc`` with ``values`` (a scalar or an array) added, at sharpness β; each value
    ``copies`` times (the two faces of a symmetric field: one row, counted twice)."""
    # The log-sum-exp does not depend on the shift, so the shift carries no derivative:
    # that saves differentiating a maximum (over the face nodes: a full gather per step).
    scalar = jnp.ndim(values) == 0  # a reduction over no axes is still an op of its own, every step
    largest = values if scalar else jnp.max(values)
    shift = jax.lax.stop_gradient(jnp.maximum(acc.shift, largest))
    terms = jnp.exp(sharpness * (values - shift))
    added = terms if scalar else jnp.sum(terms)
    total = acc.total * jnp.exp(sharpness * (acc.shift - shift)) + (added if copies == 1 else copies * added)
    return SmoothMax(shift, total)


def smooth_max_value(acc: SmoothMax, sharpness):
    """The smooth maximum of everything added to ``acc``; ≥ the true maximum, by at most
    log(count)/β."""
    return acc.shift + jnp.log(acc.total) / sharpness


@pytree_dataclass
class DrivelineTally:
    """Running driveline metrics (paper Eq. 7–8), all named as in :class:`~clutchjax.Metrics`.

    Attributes:
        friction_work_J, engine_work_J, damping_loss_J, load_work_J: accumulated works [J].
        peak_torque: largest |T_f| [N·m] and when; peak_jerk: largest |sensor jerk|
            [rad/s³] and when; peak_raw_jerk_rad_s3: largest step-wise second difference.
        engagement_time_s, response_time_s: lock-up and response times [s] (NaN: not yet).
        smooth_jerk: log-sum-exp of |sensor jerk| over all steps.
        last_torque_Nm, torque_before_Nm: |T_f| of the last two steps [N·m].
        lockup_torque_Nm: the sliding |T_f| extrapolated linearly from the two steps
            before the lock-up step to the lock-up instant [N·m] (NaN: not yet locked).
    """

    friction_work_J: Any
    engine_work_J: Any
    damping_loss_J: Any
    load_work_J: Any
    peak_torque: Peak
    peak_jerk: Peak
    peak_raw_jerk_rad_s3: Any
    engagement_time_s: Any
    response_time_s: Any
    smooth_jerk: SmoothMax
    last_torque_Nm: Any
    torque_before_Nm: Any
    lockup_torque_Nm: Any


def driveline_tally(dtype) -> DrivelineTally:
    """The tally before the first step: zero works and peaks, no lock-up or response yet."""
    zero, nan = jnp.zeros((), dtype), jnp.asarray(jnp.nan, dtype)
    return DrivelineTally(zero, zero, zero, zero, Peak(zero, zero), Peak(zero, zero), zero, nan, nan, SmoothMax(zero, zero), zero, zero, nan)


def update_driveline_tally(tally: DrivelineTally, out, t, dt, lock_tolerance_rad_s, response_speed_rad_s, jerk_sharpness) -> DrivelineTally:
    """``tally`` after one driveline step from ``t`` to ``t + dt`` [s] whose outputs are
    ``out`` (a :class:`~clutchjax.model.driveline.StepOutputs`)."""
    t_end = t + dt
    # Lock-up time, on the step where the slip falls below Δω: where the slip would cross
    # zero if the clutch kept sliding at full torque, t + dt·s/(s − s_slide). Not clipped to
    # the step: when the smooth clip leaves a residual slip below Δω the fraction is
    # slightly above 1, which keeps t_lock continuous and differentiable as the crossing
    # moves from one step to the next.
    slip, slip_end = out.slip_rad_s, out.slip_end_rad_s
    locking = (jnp.abs(slip) >= lock_tolerance_rad_s) & (jnp.abs(slip_end) < lock_tolerance_rad_s)
    frac = jnp.clip(slip / jnp.where(locking, slip - out.slip_sliding_rad_s, 1.0), 0.0, 2.0)
    t_lock = jnp.where(locking, t + dt * frac, tally.engagement_time_s)
    # The peak torque is reached on the last sliding step, so the sampled peak jumps by one
    # step's torque rise whenever the lock-up crosses a step. The sliding torque carried on
    # to the lock-up instant (the same fraction of a step) does not: as the crossing moves
    # into the next step, frac falls by one while that step becomes a sliding sample.
    torque = jnp.abs(out.friction_torque_Nm)
    at_lock = tally.last_torque_Nm + frac * (tally.last_torque_Nm - tally.torque_before_Nm)
    lock_torque = jnp.where(locking, at_lock, tally.lockup_torque_Nm)
    w_2, w_2_end = out.speed_driven_rad_s, out.speed_driven_end_rad_s
    rising = jnp.isnan(tally.response_time_s) & (w_2 < response_speed_rad_s) & (w_2_end >= response_speed_rad_s)
    t_resp = jnp.where(rising, t + dt * (response_speed_rad_s - w_2) / jnp.where(rising, w_2_end - w_2, 1.0), tally.response_time_s)
    abs_jerk = jnp.abs(out.jerk_rad_s3)
    return DrivelineTally(
        friction_work_J=tally.friction_work_J + dt * out.friction_power_W,
        engine_work_J=tally.engine_work_J + dt * out.engine_power_W,
        damping_loss_J=tally.damping_loss_J + dt * out.damping_power_W,
        load_work_J=tally.load_work_J + dt * out.load_power_W,
        peak_torque=running_peak(tally.peak_torque, torque, t_end),
        peak_jerk=running_peak(tally.peak_jerk, abs_jerk, t_end),
        peak_raw_jerk_rad_s3=jnp.maximum(jnp.abs(out.raw_jerk_rad_s3), tally.peak_raw_jerk_rad_s3),
        engagement_time_s=t_lock,
        response_time_s=t_resp,
        smooth_jerk=smooth_max_update(tally.smooth_jerk, abs_jerk, jerk_sharpness),
        last_torque_Nm=torque,
        torque_before_Nm=tally.last_torque_Nm,
        lockup_torque_Nm=lock_torque,
    )


def continuous_peak_torque(tally: DrivelineTally):
    """The peak |T_f| [N·m] in a form continuous in the parameters: the larger of the
    sampled peak and the sliding torque carried on to the lock-up instant
    (``lockup_torque_Nm``; the sampled peak alone before any lock-up). It differs from the
    sampled peak by at most one step's torque rise."""
    peak = tally.peak_torque.value
    missing = jnp.isnan(tally.lockup_torque_Nm)
    return jnp.maximum(peak, jnp.where(missing, peak, tally.lockup_torque_Nm))


@pytree_dataclass
class ThermalTally:
    """Running thermal metrics (paper Eq. 19, Sec. 3.2), named as in
    :class:`~clutchjax.ThermalMetrics`: peaks (value and time) of the hottest node, of the
    max − min along the axial and the radial line and of the two uniformity coefficients;
    the log-sum-exp of the face temperatures; the heat in through the faces and lost at the
    rims [J]."""

    peak_temperature: Peak
    max_axial_delta: Peak
    max_radial_delta: Peak
    uniformity_radial_max: Peak
    uniformity_axial_max: Peak
    smooth_peak: SmoothMax
    heat_in_J: Any
    convective_loss_J: Any


def thermal_tally(field_C) -> ThermalTally:
    """The tally before the first thermal step of a run starting from ``field_C``."""
    zero = jnp.zeros((), field_C.dtype)
    hottest = field_max(field_C)
    return ThermalTally(Peak(hottest, zero), Peak(zero, zero), Peak(zero, zero), Peak(zero, zero), Peak(zero, zero), SmoothMax(hottest, zero), zero, zero)


def update_thermal_tally(tally: ThermalTally, field_C, lines, heat_in_J, loss_J, t_end, sharpness) -> ThermalTally:
    """``tally`` after a thermal macro step ending at ``t_end`` [s], with the field
    ``field_C``, the line nodes ``lines`` = (j_line, k_line) and the heat that came in and
    went out during the step [J]."""
    # The running peak is taken over the two heated faces every thermal step (the hottest
    # nodes while heat flows in: the flux enters there) and over the whole field at every
    # saved point (update_field_peak): a full-field maximum every thermal step cost 40 % of
    # the forward pass and more of the backward one.
    face_0, face_1, axial, radial = faces_and_lines(field_C, *lines)
    faces = jnp.concatenate([face_0, face_1])
    return update_thermal_tally_rows(tally, faces[None], axial[None], radial[None], heat_in_J, loss_J, jnp.reshape(t_end, (1,)), sharpness)


def _block_peak(peak: Peak, values, times_s) -> Peak:
    """:func:`running_peak` over a block of values (B,) seen at ``times_s`` (B,) in order:
    the first of the block's largest, if it beats the peak so far."""
    if values.shape[0] == 1:
        return running_peak(peak, values[0], times_s[0])
    i = jnp.argmax(values)
    return running_peak(peak, values[i], times_s[i])


def update_thermal_tally_rows(tally: ThermalTally, faces_C, axial_C, radial_C, heat_in_J, loss_J, t_end, sharpness, face_copies=1) -> ThermalTally:
    """``tally`` after a block of B thermal macro steps ending at ``t_end`` (B,) [s], from
    the rows the metrics read at the end of each: ``faces_C`` (B, 2·Nr) both friction faces
    (or (B, Nr) one of two equal faces, with ``face_copies`` = 2), ``axial_C`` (B, Nz) the
    axial line, ``radial_C`` (B, Nr) the radial line, and the heat in and out during the
    block [J] (summed)."""
    hottest = field_max(faces_C) if faces_C.shape[0] == 1 else jnp.max(faces_C, axis=-1)
    return ThermalTally(
        peak_temperature=_block_peak(tally.peak_temperature, jnp.reshape(hottest, (-1,)), t_end),
        max_axial_delta=_block_peak(tally.max_axial_delta, line_delta(axial_C), t_end),
        max_radial_delta=_block_peak(tally.max_radial_delta, line_delta(radial_C), t_end),
        uniformity_radial_max=_block_peak(tally.uniformity_radial_max, uniformity(radial_C), t_end),
        uniformity_axial_max=_block_peak(tally.uniformity_axial_max, uniformity(axial_C), t_end),
        smooth_peak=smooth_max_update(tally.smooth_peak, faces_C, sharpness, face_copies),
        heat_in_J=tally.heat_in_J + jnp.sum(heat_in_J),
        convective_loss_J=tally.convective_loss_J + jnp.sum(loss_J),
    )


def update_field_peak(tally: ThermalTally, hottest_C, time_s) -> ThermalTally:
    """``tally`` with the whole field's hottest node ``hottest_C`` seen at ``time_s``."""
    return dataclasses.replace(tally, peak_temperature=running_peak(tally.peak_temperature, hottest_C, time_s))
