"""Every metric of a run, described once: its name, unit, label and which part of the model
computes it.

The name is the field of :class:`clutchjax.sim.results.Metrics` (``layer`` "driveline") or
:class:`clutchjax.sim.results.ThermalMetrics` (``layer`` "thermal"), and the key of the
metric in every output: ``simulate --json``, ``cycle --json``, the sweep's CSV, targets
files, the robust Monte Carlo. The command line's result table, the figures' axis labels,
the batch units, the targets files' units and the Monte Carlo's table all read it from
here. A name's unit suffix follows the naming rule of docs/ARCHITECTURE.md (``_rad_s3``:
rad/s³); :func:`metric_unit` checks the two agree (tested for every entry).
"""

from __future__ import annotations

import dataclasses

from .results import Metrics, ThermalMetrics

__all__ = ["MetricSpec", "METRICS", "METRIC_NAMES", "metric_unit", "metric_label", "suffix_unit", "table_rows"]


@dataclasses.dataclass(frozen=True)
class MetricSpec:
    """One metric: ``name`` (its key everywhere), ``label`` (for tables), ``unit`` (as
    printed; "-" when dimensionless), ``layer`` ("driveline" or "thermal": the tally that
    computes it), ``fmt`` (the command line's format) and ``short`` (a short label for figure
    axes and compact tables; the label when not given)."""

    name: str
    label: str
    unit: str
    layer: str
    fmt: str = "{:.6g}"
    short: str = ""

    @property
    def axis_label(self) -> str:
        return f"{self.short or self.label} [{self.unit}]"


_SUFFIX_UNITS = (("_rad_s3", "rad/s³"), ("_rad_s", "rad/s"), ("_Nm", "N·m"), ("_J", "J"), ("_C", "°C"), ("_s", "s"), ("_m", "m"))


def suffix_unit(name: str) -> str:
    """The unit a name's suffix states ("-" when it states none)."""
    for suffix, unit in _SUFFIX_UNITS:
        if name.endswith(suffix):
            return unit
    return "-"


def _d(name, label, fmt="{:.6g}", short=""):
    return MetricSpec(name, label, suffix_unit(name), "driveline", fmt, short)


def _t(name, label, fmt="{:.6g}", short=""):
    return MetricSpec(name, label, suffix_unit(name), "thermal", fmt, short)


_SPECS = (
    _d("engagement_time_s", "engagement (lock-up) time", "{:.4f}", "lock-up time"),
    _d("response_time_s", "response time (driven disc at 10 % speed)", "{:.4f}", "response time"),
    _d("initial_torque_Nm", "initial clutch torque", "{:.2f}"),
    _d("peak_torque_Nm", "peak transmitted torque", "{:.2f}", "peak torque"),
    _d("peak_torque_time_s", "time of the peak torque", "{:.4f}"),
    _d("peak_torque_continuous_Nm", "peak torque, continuous form (at the lock-up instant)", "{:.2f}"),
    _d("friction_work_J", "friction work W_f", "{:.1f}", "friction work W_f"),
    _d("peak_jerk_rad_s3", "peak jerk (sensor-filtered)", "{:.4g}", "peak jerk"),
    _d("peak_jerk_time_s", "time of the peak jerk", "{:.4f}"),
    _d("peak_jerk_smooth_rad_s3", "smooth peak jerk (log-sum-exp)", "{:.4g}"),
    _d("peak_raw_jerk_rad_s3", "peak unfiltered jerk", "{:.4g}"),
    _d("locked", "locked by the end"),
    _d("final_slip_rad_s", "final slip speed", "{:.3f}"),
    _d("final_fan_speed_rad_s", "final fan speed", "{:.3f}"),
    _d("final_engine_speed_rad_s", "final engine speed", "{:.3f}"),
    _d("min_engine_speed_rad_s", "lowest engine speed", "{:.3f}"),
    _d("engine_work_J", "engine work", "{:.1f}"),
    _d("damping_loss_J", "damping loss", "{:.1f}"),
    _d("load_work_J", "work against the fan load", "{:.1f}"),
    _d("kinetic_energy_change_J", "change of kinetic energy", "{:.1f}"),
    _d("spring_energy_change_J", "change of shaft spring energy", "{:.3g}"),
    _d("energy_residual_J", "energy balance residual", "{:.3g}"),
    _d("finite", "every value finite"),
    _d("params_valid", "parameters within their ranges"),
    _t("peak_temperature_C", "peak temperature", "{:.3f}", "peak temperature"),
    _t("peak_temperature_time_s", "time of the peak temperature", "{:.4f}"),
    _t("peak_temperature_smooth_C", "smooth peak temperature (log-sum-exp)", "{:.3f}"),
    _t("max_axial_delta_C", "largest axial temperature difference", "{:.3f}"),
    _t("max_axial_delta_time_s", "time of the largest axial difference", "{:.4f}"),
    _t("max_radial_delta_C", "largest radial temperature difference", "{:.3f}"),
    _t("max_radial_delta_time_s", "time of the largest radial difference", "{:.4f}"),
    _t("uniformity_radial_max", "radial uniformity coefficient U_T, max", "{:.4f}"),
    _t("uniformity_radial_max_time_s", "time of the largest radial U_T", "{:.4f}"),
    _t("uniformity_axial_max", "axial uniformity coefficient U_T, max", "{:.4f}"),
    _t("uniformity_axial_max_time_s", "time of the largest axial U_T", "{:.4f}"),
    _t("final_peak_temperature_C", "peak temperature at the end", "{:.3f}"),
    _t("heat_in_J", "heat into the disc", "{:.1f}"),
    _t("convective_loss_J", "convective loss at the rims", "{:.1f}"),
    _t("heat_content_change_J", "change of the disc's heat content", "{:.1f}"),
    _t("thermal_energy_residual_J", "disc heat balance residual", "{:.3g}"),
    _t("axial_line_r_m", "radius of the axial line", "{:.4f}"),
    _t("radial_line_z_m", "depth of the radial line", "{:.4f}"),
    _t("thermal_dt_s", "thermal step", "{:.3g}"),
    _t("thermal_steps", "thermal steps", "{:.4g}"),
    _t("thermal_node_updates", "thermal node updates", "{:.4g}"),
)

METRICS: dict[str, MetricSpec] = {s.name: s for s in _SPECS}
METRIC_NAMES = tuple(f.name for f in dataclasses.fields(Metrics)) + tuple(f.name for f in dataclasses.fields(ThermalMetrics))


def metric_unit(name: str) -> str:
    """The unit of a metric (of :data:`METRICS`, or any name by its suffix: "-" when
    dimensionless)."""
    spec = METRICS.get(name)
    return spec.unit if spec is not None else suffix_unit(name)


def metric_label(name: str, short: bool = False) -> str:
    """The label of a metric (its name when it is not in :data:`METRICS`)."""
    spec = METRICS.get(name)
    if spec is None:
        return name
    return (spec.short or spec.label) if short else spec.label


def table_rows(names) -> list[tuple[str, str, str, str]]:
    """``(name, label, unit, format)`` for each of ``names``: a result table's rows."""
    return [(n, METRICS[n].label, METRICS[n].unit, METRICS[n].fmt) for n in names]
