"""What a simulation returns: metrics, decimated histories, the thermal part, the final state.

Every class here is a pytree of arrays (batched along leading axes under ``vmap``); units
are in the field names and docstrings, equation numbers are the paper's.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from ..model.pytree import pytree_dataclass

__all__ = [
    "Metrics",
    "History",
    "Result",
    "ThermalMetrics",
    "ThermalHistory",
    "ThermalResult",
    "HISTORY_FIELDS",
    "THERMAL_HISTORY_FIELDS",
    "THERMAL_ARRAYS",
    "VARIABLE_UNITS",
    "plain_value",
]


@pytree_dataclass
class Metrics:
    """Engagement metrics (paper Sec. 2.4, 3.2). All arrays (batched under vmap).

    Attributes:
        engagement_time_s: lock-up time, where the slip reaches zero [s] (NaN if never).
        response_time_s: when the driven disc first reaches ``config.response_speed_fraction``
            of the input speed [s] (our definition; the paper does not define its 0.314 s).
        initial_torque_Nm: sliding friction torque at t = 0 [N·m].
        peak_torque_Nm, peak_torque_time_s: largest |T_f| and when [N·m, s].
        peak_torque_continuous_Nm: the peak |T_f| in a form continuous in the parameters
            [N·m]: where the peak is at lock-up (the paper's profiles), the sliding torque
            carried on to the lock-up instant, which does not jump as lock-up crosses a time
            step as the sampled peak does (by one step's torque rise, about 0.8 N·m at
            1e-4 s on the paper's case); what calibration fits to a measured peak torque.
        friction_work_J: W_f = ∫ T_f·|ω_rel| dt, Eq. 8 [J].
        peak_jerk_rad_s3, peak_jerk_time_s: largest |d²ω_c2/dt²| seen through the speed
            sensor of time constant ``config.jerk_filter_s`` (step-converged) [rad/s³, s].
        peak_jerk_smooth_rad_s3: the smooth maximum of the sensor jerk over all steps
            (sharpness ``config.jerk_sharpness_s3_rad``), for gradients; ≥ the true peak.
        peak_raw_jerk_rad_s3: largest step-wise second difference of ω_c2 [rad/s³]; grows
            like 1/dt at lock-up (docs/MODEL.md §4), reported only to show that dependence.
        locked: True when the final slip is below the lock tolerance Δω.
        final_slip_rad_s, final_fan_speed_rad_s, final_engine_speed_rad_s: at t_end.
        min_engine_speed_rad_s: lowest engine speed seen in the saved history [rad/s].
        engine_work_J, damping_loss_J, load_work_J: work of the engine, losses in all
            dampers, work against the fan load [J].
        kinetic_energy_change_J, spring_energy_change_J: over the run [J].
        energy_residual_J: engine work − (ΔKE + ΔPE + damping + load + W_f) [J]; round-off
            (about 1e-7 J in float64 on the paper case, 1e2 J in float32).
        finite: False if any state went non-finite.
        params_valid: True when every parameter lies in its documented range
            (:func:`clutchjax.model.validity.params_in_range`, the ranges
            :func:`~clutchjax.model.params.validate` enforces); computed inside the run, so it is
            the per-member flag of a ``vmap``-ed batch, where ``validate`` cannot run.
    """

    engagement_time_s: Any
    response_time_s: Any
    initial_torque_Nm: Any
    peak_torque_Nm: Any
    peak_torque_time_s: Any
    peak_torque_continuous_Nm: Any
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
    params_valid: Any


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
    """What :func:`~clutchjax.sim.simulate` returns: driveline ``metrics``, decimated
    ``history``, ``thermal`` (a :class:`ThermalResult` when the thermal field is solved,
    else None) and ``final_state`` (a :class:`~clutchjax.model.state.State` at t_end, with the
    temperature field: the ``initial_state`` of a run that continues this one)."""

    metrics: Metrics
    history: History
    thermal: Any = None
    final_state: Any = None

    def metrics_dict(self) -> dict:
        """Driveline and thermal metrics as plain Python values (floats, bools, and ints for
        the counts in :data:`COUNT_FIELDS`; NaN becomes None)."""
        out = {}
        sources = [(self.metrics, Metrics)] + ([(self.thermal.metrics, ThermalMetrics)] if self.thermal is not None else [])
        for obj, f in ((o, f) for o, cls in sources for f in dataclasses.fields(cls)):
            v = np.asarray(getattr(obj, f.name))
            plain = _count_value if f.name in COUNT_FIELDS else plain_value
            out[f.name] = [plain(x) for x in v.ravel()] if v.ndim else plain(v)
        return out

    def to_dict(self) -> dict:
        """The run as plain Python and NumPy values::

            {"metrics": metrics_dict(),
             "history": {name: ndarray (n_saved,)},            # HISTORY_FIELDS
             "thermal": {name: ndarray} or None,               # THERMAL_HISTORY_FIELDS, THERMAL_ARRAYS
             "units": {name: unit}}                            # for every array above

        ``thermal`` (with the field on) holds the thermal histories at the saved times
        (``radial_line_C`` (n_saved, n_radial), ``axial_line_C`` (n_saved, n_axial)), the
        snapshots ``field_C`` (n_snapshots, n_radial, n_axial) at ``snapshot_times_s``, the
        field at t_end ``final_field_C`` (n_radial, n_axial) and the node coordinates
        ``r_m``, ``z_m`` and line positions ``axial_line_r_m``, ``radial_line_z_m`` [m].
        Batch axes, if any, lead every array."""
        history = {f.name: np.asarray(getattr(self.history, f.name)) for f in dataclasses.fields(History)}
        units = {name: HISTORY_FIELDS[name] for name in history}
        thermal = None
        if self.thermal is not None:
            th = self.thermal
            thermal = {f.name: np.asarray(getattr(th.history, f.name)) for f in dataclasses.fields(ThermalHistory)}
            thermal.update(snapshot_times_s=np.asarray(th.snapshot_times_s), field_C=np.asarray(th.field_C))
            final = getattr(self.final_state, "field_C", None)
            if final is not None:
                thermal["final_field_C"] = np.asarray(final)
            thermal.update(
                r_m=np.asarray(th.r_m),
                z_m=np.asarray(th.z_m),
                axial_line_r_m=np.asarray(th.metrics.axial_line_r_m),
                radial_line_z_m=np.asarray(th.metrics.radial_line_z_m),
            )
            units.update({name: VARIABLE_UNITS[name] for name in thermal})
        return {"metrics": self.metrics_dict(), "history": history, "thermal": thermal, "units": units}


# Metrics that count things: whole numbers, which JSON and CSV should show as such
# (15000, not 15000.0); the pytree holds them as floats so that they batch with the rest.
COUNT_FIELDS = frozenset({"thermal_steps", "thermal_node_updates"})


def _count_value(x):
    v = plain_value(x)
    return int(v) if isinstance(v, float) and v.is_integer() else v


def plain_value(x):
    """A scalar metric as a plain Python value for JSON and CSV: bools stay bools, numbers
    become floats, NaN and infinities become None."""
    x = np.asarray(x)
    if x.dtype == bool:
        return bool(x)
    x = float(x)
    return x if math.isfinite(x) else None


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
    (n_saved, n_radial) along the radial line; ``axial_line_C``: (n_saved, n_axial);
    ``min_temperature_C`` the coldest node and ``mean_temperature_C`` the disc's
    heat-capacity-weighted mean temperature, (n_saved,) [°C]."""

    peak_temperature_C: Any
    max_axial_delta_C: Any
    max_radial_delta_C: Any
    uniformity_radial: Any
    uniformity_axial: Any
    radial_line_C: Any
    axial_line_C: Any
    min_temperature_C: Any
    mean_temperature_C: Any


# The units of the thermal histories, one entry per ThermalHistory field (U_T is a ratio of
# temperatures in °C, Eq. 19: dimensionless, written "-").
THERMAL_HISTORY_FIELDS = {
    "peak_temperature_C": "°C",
    "max_axial_delta_C": "°C",
    "max_radial_delta_C": "°C",
    "uniformity_radial": "-",
    "uniformity_axial": "-",
    "radial_line_C": "°C",
    "axial_line_C": "°C",
    "min_temperature_C": "°C",
    "mean_temperature_C": "°C",
}

# The thermal arrays that are not histories: the field snapshots and their times, the field
# at t_end, the grid coordinates and where the two lines are.
THERMAL_ARRAYS = {
    "snapshot_times_s": "s",
    "field_C": "°C",
    "final_field_C": "°C",
    "r_m": "m",
    "z_m": "m",
    "axial_line_r_m": "m",
    "radial_line_z_m": "m",
}

# Every named array of a run and its unit: the one table that Result.to_dict, the run folder
# (clutchjax.io.export) and the plots (clutchjax.report.run_plots) read.
VARIABLE_UNITS = {**HISTORY_FIELDS, **THERMAL_HISTORY_FIELDS, **THERMAL_ARRAYS}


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
