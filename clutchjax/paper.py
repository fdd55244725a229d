"""What the paper reports, and how each number is measured on our results.

The numbers are those of the paper's prose (docs/MODEL.md §8), shipped with the package as
``data/reported_values.json`` (a copy; nothing here reads ../shared at run time). Each
:class:`Target` says which case it belongs to, how we compute it from a
:class:`~clutchjax.simulate.Result`, and whether the calibration fits it (``weight > 0``) or
only shows it beside ours, with the reason.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Callable
from importlib import resources

import jax.numpy as jnp

from .fan import fan_load_Nm

__all__ = ["REPORTED", "Target", "TARGETS", "CASES", "measure", "reported_values"]


def reported_values() -> dict:
    """The paper's reported numbers, by case (sigmoid, linear, exponential, quartic)."""
    text = resources.files("clutchjax").joinpath("data/reported_values.json").read_text(encoding="utf-8")
    data = json.loads(text)
    data.pop("_about", None)
    return data


REPORTED = reported_values()
CASES = ("sigmoid", "linear", "exponential", "quartic")


def _peak_index(result):
    return jnp.argmax(jnp.abs(result.history.friction_torque_Nm))


def _load_part(params, result):
    return fan_load_Nm(params.fan, result.history.speed_fan_rad_s[_peak_index(result)])


def _temperature_at(result, t_s):
    i = jnp.argmin(jnp.abs(result.history.time_s - t_s))
    return result.thermal.history.peak_temperature_C[i]


def _m(name):
    return lambda params, r: getattr(r.metrics, name)


def _t(name):
    return lambda params, r: getattr(r.thermal.metrics, name)


@dataclasses.dataclass(frozen=True)
class Target:
    """One reported number: ``case``, ``key`` in :data:`REPORTED`, our ``measure`` of it,
    its ``unit``, the calibration ``weight`` (0: shown, not fitted) and a ``note``."""

    case: str
    key: str
    label: str
    unit: str
    measure: Callable
    weight: float = 1.0
    note: str = ""

    @property
    def paper(self) -> float:
        return float(REPORTED[self.case][self.key])


_NOT_FITTED_TIME = "time of a maximum: piecewise constant in the parameters, shown, not fitted"
_APPROX = "the paper says 'about'"


def _radial_uniformity_as_for_sigmoid(case):
    """The radial uniformity target of ``case``: not fitted, for the sigmoid case's reason."""
    return Target(
        case, "uniformity_radial_max", "radial uniformity coefficient, max", "-", _t("uniformity_radial_max"), 0.0, "see the sigmoid case (docs/MODEL.md §9)"
    )


TARGETS = (
    Target(
        "sigmoid", "response_time_s", "response time", "s", _m("response_time_s"), 0.0, "not defined in the paper; ours: driven disc at 10 % of the input speed"
    ),
    Target("sigmoid", "engagement_time_s", "engagement time", "s", _m("engagement_time_s")),
    Target(
        "sigmoid",
        "sliding_end_s",
        "end of sliding",
        "s",
        _m("engagement_time_s"),
        0.0,
        "the paper's 1.094 s and 1.049 s are one number typed twice (docs/MODEL.md §9); fitted as 1.049",
    ),
    Target("sigmoid", "initial_clutch_torque_Nm", "initial clutch torque", "N·m", _m("initial_torque_Nm")),
    Target("sigmoid", "peak_torque_Nm", "peak torque", "N·m", _m("peak_torque_Nm")),
    Target("sigmoid", "peak_torque_load_part_Nm", "peak torque: fan load part", "N·m", _load_part, 0.5, "fan load at the time of the peak torque"),
    Target(
        "sigmoid",
        "peak_torque_inertia_part_Nm",
        "peak torque: inertia part",
        "N·m",
        lambda p, r: r.metrics.peak_torque_Nm - _load_part(p, r),
        0.5,
        "peak torque minus its fan load part",
    ),
    Target("sigmoid", "friction_work_J", "friction work", "J", _m("friction_work_J")),
    Target(
        "sigmoid",
        "peak_jerk_rad_s3",
        "peak jerk",
        "rad/s³",
        _m("peak_jerk_rad_s3"),
        1.0,
        "ours through a 1 ms speed sensor (the paper's sampling is not stated)",
    ),
    Target("sigmoid", "peak_jerk_time_s", "peak jerk time", "s", _m("peak_jerk_time_s"), 0.0, _NOT_FITTED_TIME),
    Target("sigmoid", "peak_temperature_C", "peak temperature", "°C", _t("peak_temperature_C")),
    Target("sigmoid", "peak_temperature_time_s", "peak temperature time", "s", _t("peak_temperature_time_s"), 0.0, _NOT_FITTED_TIME),
    Target("sigmoid", "temperature_max_at_2s_C_approx", "peak temperature at 2 s", "°C", lambda p, r: _temperature_at(r, 2.0), 0.3, _APPROX),
    Target("sigmoid", "temperature_max_at_3s_C_approx", "peak temperature at 3 s", "°C", lambda p, r: _temperature_at(r, 3.0), 0.3, _APPROX),
    Target(
        "sigmoid",
        "initial_temperature_C_approx",
        "initial temperature",
        "°C",
        lambda p, r: r.thermal.history.peak_temperature_C[0],
        0.0,
        "an input (T0 = 30 °C)",
    ),
    Target("sigmoid", "max_axial_delta_C", "max axial temperature difference", "°C", _t("max_axial_delta_C")),
    Target("sigmoid", "max_axial_delta_time_s", "max axial difference time", "s", _t("max_axial_delta_time_s"), 0.0, _NOT_FITTED_TIME),
    Target("sigmoid", "max_radial_delta_C", "max radial temperature difference", "°C", _t("max_radial_delta_C")),
    Target("sigmoid", "max_radial_delta_time_s", "max radial difference time", "s", _t("max_radial_delta_time_s"), 0.0, _NOT_FITTED_TIME),
    Target(
        "sigmoid",
        "uniformity_radial_max",
        "radial uniformity coefficient, max",
        "-",
        _t("uniformity_radial_max"),
        0.0,
        "cannot come from the face row under Eq. 19 with the paper's own 35.9 °C range (docs/MODEL.md §9)",
    ),
    Target("sigmoid", "uniformity_radial_max_time_s", "radial uniformity max time", "s", _t("uniformity_radial_max_time_s"), 0.0, _NOT_FITTED_TIME),
    Target("sigmoid", "uniformity_axial_max", "axial uniformity coefficient, max", "-", _t("uniformity_axial_max")),
    Target("sigmoid", "uniformity_axial_max_time_s", "axial uniformity max time", "s", _t("uniformity_axial_max_time_s"), 0.0, _NOT_FITTED_TIME),
    Target("linear", "friction_work_J", "friction work", "J", _m("friction_work_J")),
    Target("linear", "peak_jerk_rad_s3", "peak jerk", "rad/s³", _m("peak_jerk_rad_s3")),
    Target("linear", "peak_temperature_C", "peak temperature", "°C", _t("peak_temperature_C")),
    Target("linear", "uniformity_axial_max", "axial uniformity coefficient, max", "-", _t("uniformity_axial_max")),
    _radial_uniformity_as_for_sigmoid("linear"),
    Target("linear", "max_axial_delta_C", "max axial temperature difference", "°C", _t("max_axial_delta_C")),
    Target("exponential", "friction_work_J", "friction work", "J", _m("friction_work_J")),
    Target("exponential", "peak_temperature_C", "peak temperature", "°C", _t("peak_temperature_C")),
    Target("exponential", "peak_temperature_time_s", "peak temperature time", "s", _t("peak_temperature_time_s"), 0.0, _NOT_FITTED_TIME),
    _radial_uniformity_as_for_sigmoid("exponential"),
    Target("exponential", "uniformity_axial_max", "axial uniformity coefficient, max", "-", _t("uniformity_axial_max")),
    Target("exponential", "peak_jerk_rad_s3_approx", "peak jerk", "rad/s³", _m("peak_jerk_rad_s3"), 0.3, _APPROX),
    Target("quartic", "friction_work_J_approx", "friction work", "J", _m("friction_work_J"), 0.3, _APPROX),
    Target("quartic", "peak_jerk_rad_s3", "peak jerk", "rad/s³", _m("peak_jerk_rad_s3")),
    Target("quartic", "peak_temperature_time_s", "peak temperature time", "s", _t("peak_temperature_time_s"), 0.0, _NOT_FITTED_TIME),
)


def measure(params, results: dict) -> dict:
    """Our value of every target, ``{(case, key): value}``, from ``results`` by case."""
    return {(t.case, t.key): t.measure(params, results[t.case]) for t in TARGETS}
