"""What the paper reports, and how each number is measured on our results.

The numbers are those of the paper's prose (docs/MODEL.md §8), shipped with the package as
``data/reported_values.json`` (a copy; nothing here reads ../shared at run time). Each
:class:`Target` says which case it belongs to, how we compute it from a
:class:`~clutchjax.sim.results.Result`, and whether the calibration fits it (``weight > 0``) or
only shows it beside ours, with the reason.

The standard uncertainty σ of every reported number (:data:`PAPER_SIGMA`, used by
:func:`paper_targets` for a fit in σ units, ``optimize/refit.py``) follows these rules:

(a) **Printed digits.** A number printed to a last digit of unit u is known to within a
    rounding error uniform over ±u/2: σ_round = 0.5·u/√3 (1.049 s: 0.5e-3/√3 = 0.29 ms).
(b) **Model-form floor.** Table 1 is lost and our parameters are reconstructed, so no model
    value can be trusted to better than a relative floor that depends on the kind of
    quantity, combined with (a) in quadrature, σ² = σ_round² + (floor·scale)²:

    - energies (W_f), 2 %: with the engine holding its speed W_f is ½·J·ω² plus the fan's
      load work during the slip, and the fan inertia, load curve and speed are the paper's
      own (docs/MODEL.md §9), so little of it rests on reconstructed parameters;
    - event times (the engagement time; the times of maxima where shown), 3 %: set by the
      friction law against the paper's pressure laws;
    - torques, 5 %: they scale with the reconstructed friction coefficients and radii
      (Eq. 3–5; the Stribeck law's form and values were in Table 1);
    - temperatures and temperature differences, 5 %: they rest on the disc's reconstructed
      size, material and heat partition (docs/MODEL.md §9). For an absolute temperature the
      floor applies to its rise above the initial 30 °C (the zero of °C is not a scale);
    - uniformity coefficients (Eq. 19), 5 %: a ratio of temperature statistics along a line,
      with the same thermal reconstruction behind it;
    - the peak jerk, 40 %: the raw d²ω/dt² at lock-up grows like 1/Δt, ours is read through
      a speed sensor whose time constant (1 ms) is our definition, and the value scales with
      1/τ (docs/MODEL.md §4, §9); the paper states neither its sampling nor its filtering.
(c) **"About".** A number the paper gives as "about" / "approximately" gets a further 10 %
    of its value in quadrature (its printed digits say nothing of how it was read).
(d) **A definition the paper does not give.** The response time (0.314 s) is never defined;
    ours (10 % of the input speed) is a stated choice. It is *not fitted* and has no σ:
    fitting it would tune the parameters to our own definition.
(e) **Numbers the paper contradicts.** The end of sliding, 1.094 s, and the full engagement,
    1.049 s, are one event typed twice (docs/MODEL.md §9); 1.049 s is also the time of the
    peak jerk, which sits at lock-up, so 1.049 s is fitted and 1.094 s shown, not fitted.
    The radial uniformity coefficients (0.5351, 0.5056, 0.3971) cannot be Eq. 19 along a
    face row whose temperatures span the paper's own 35.9 °C (docs/MODEL.md §9): shown, not
    fitted (their σ is reported, their residual is not part of χ²).
(f) **Times of a maximum and inputs.** The time of a maximum is piecewise constant in the
    parameters (it jumps from one time step to another; zero gradient), and the initial
    temperature is an input (T0 = 30 °C): shown with a σ, not fitted.
(g) **A number that is the difference of two others.** The inertia part of the peak torque
    is the peak torque minus its fan-load part (939.99 = 526.45 + 413.54): fitting all three
    would count the same two numbers three times, so it is shown, not fitted.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Callable
from importlib import resources

import jax.numpy as jnp

from ..model.fan import fan_load_Nm
from ..model.params import default_params, validate
from ..model.pressure import strategy
from .targets import Case, Free, Measured, Targets

__all__ = [
    "REPORTED",
    "Target",
    "TARGETS",
    "CASES",
    "measure",
    "reported_values",
    "Sigma",
    "PAPER_SIGMA",
    "FLOORS",
    "ABOUT_SIGMA",
    "paper_sigma",
    "paper_targets",
    "paper_free",
]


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


# ---------------------------------------------------------------------------------------
# The standard uncertainty of every reported number (the rules are in the module docstring)
# ---------------------------------------------------------------------------------------

# model-form floors, relative, by kind of quantity (rule b)
FLOORS = {
    "energy": 0.02,
    "time": 0.03,
    "torque": 0.05,
    "temperature": 0.05,
    "uniformity": 0.05,
    "jerk": 0.40,
}
ABOUT_SIGMA = 0.10  # rule (c): a further 10 % of the value for "about"
_T0_C = 30.0  # the paper's initial temperature: absolute temperatures' floors apply to the rise above it


@dataclasses.dataclass(frozen=True)
class Sigma:
    """How the σ of one reported number is made: the unit of its last printed digit
    (``resolution``, in the number's unit), the ``kind`` of quantity (a key of
    :data:`FLOORS`), whether the paper says ``about``, the ``offset`` the floor's scale is
    measured from (30 °C for an absolute temperature: the floor is on the rise), whether it
    is ``fitted``, the ``rule`` applied (a–g of the module docstring) and the ``reason``.
    ``defined=False``: the quantity has no definition in the paper, so no σ (rule d)."""

    resolution: float
    kind: str
    rule: str
    reason: str
    fitted: bool = True
    about: bool = False
    offset: float = 0.0
    defined: bool = True

    @property
    def floor(self) -> float:
        return FLOORS[self.kind]

    def rounding(self) -> float:
        """σ of the rounding to the last printed digit, 0.5·resolution/√3 (rule a)."""
        return 0.5 * self.resolution / math.sqrt(3.0)

    def sigma(self, value: float) -> float | None:
        """σ of the number ``value``: rounding, floor and "about" in quadrature (None for a
        quantity the paper does not define)."""
        if not self.defined:
            return None
        floor = self.floor * abs(value - self.offset)
        about = ABOUT_SIGMA * abs(value) if self.about else 0.0
        return math.sqrt(self.rounding() ** 2 + floor**2 + about**2)


_PRINTED = "printed digits (a) and the model-form floor (b)"
_R_ENERGY = "W_f is pinned by ½Jω² plus the fan's load work during the slip (paper's fan inertia, load curve, speed): 2 % floor"
_R_TORQUE = "scales with the reconstructed friction coefficients and radii (Eq. 3–5): 5 % floor"
_R_TEMP = "rests on the reconstructed disc size, material and heat partition (docs/MODEL.md §9): 5 % floor on the rise above 30 °C"
_R_DELTA = "a temperature difference on the reconstructed disc (docs/MODEL.md §9): 5 % floor"
_R_UNIF = "a ratio of temperature statistics along a line (Eq. 19) on the reconstructed disc: 5 % floor"
_R_JERK = "read through a speed sensor whose time constant (ours 1 ms) the paper does not give; the value scales with 1/τ (docs/MODEL.md §4, §9): 40 % floor"
_R_ABOUT = "the paper says 'about': a further 10 % (c)"
_R_TMAX = "time of a maximum: piecewise constant in the parameters, zero gradient (f): shown, not fitted"
_R_UR = "cannot be Eq. 19 on the face row with the paper's own 35.9 °C radial range (docs/MODEL.md §9) (e): shown, not fitted"


def _s(resolution, kind, reason, rule="a+b", **kw):
    return Sigma(resolution, kind, rule, reason, **kw)


def _tmax(resolution=1e-3):
    return _s(resolution, "time", _R_TMAX, "f", fitted=False)


def _ur():
    return _s(1e-4, "uniformity", _R_UR, "e", fitted=False)


# (case, key) -> Sigma, for every entry of TARGETS
PAPER_SIGMA = {
    ("sigmoid", "response_time_s"): _s(
        1e-3,
        "time",
        "not defined in the paper; ours (10 % of the input speed) is our choice, so fitting it would tune the parameters to our definition (d): not fitted, no σ",
        "d",
        fitted=False,
        defined=False,
    ),
    ("sigmoid", "engagement_time_s"): _s(
        1e-3,
        "time",
        "printed 1.049 s (a); an event time set by the friction law against the paper's pressure law: 3 % floor; the peak jerk time 1.049 s confirms it",
    ),
    ("sigmoid", "sliding_end_s"): _s(
        1e-3,
        "time",
        "1.094 s and 1.049 s are one event typed twice (docs/MODEL.md §9); the peak jerk at 1.049 s sides with 1.049 (e): shown, not fitted",
        "e",
        fitted=False,
    ),
    ("sigmoid", "initial_clutch_torque_Nm"): _s(0.01, "torque", _R_TORQUE),
    ("sigmoid", "peak_torque_Nm"): _s(0.01, "torque", _R_TORQUE),
    ("sigmoid", "peak_torque_load_part_Nm"): _s(0.01, "torque", "Eq. 6 at the fan speed of the peak; " + _R_TORQUE),
    ("sigmoid", "peak_torque_inertia_part_Nm"): _s(
        0.01,
        "torque",
        "the peak torque minus its load part (939.99 = 526.45 + 413.54): fitting it would count those two numbers twice (g): shown, not fitted",
        "g",
        fitted=False,
    ),
    ("sigmoid", "friction_work_J"): _s(10.0, "energy", "printed 156.05 kJ (a); " + _R_ENERGY),
    ("sigmoid", "peak_jerk_rad_s3"): _s(100.0, "jerk", "printed 2.524 × 10⁵ (a); " + _R_JERK),
    ("sigmoid", "peak_jerk_time_s"): _tmax(),
    ("sigmoid", "peak_temperature_C"): _s(1e-3, "temperature", _R_TEMP, offset=_T0_C),
    ("sigmoid", "peak_temperature_time_s"): _tmax(),
    ("sigmoid", "temperature_max_at_2s_C_approx"): _s(1.0, "temperature", _R_ABOUT + "; " + _R_TEMP, "a+b+c", about=True, offset=_T0_C),
    ("sigmoid", "temperature_max_at_3s_C_approx"): _s(1.0, "temperature", _R_ABOUT + "; " + _R_TEMP, "a+b+c", about=True, offset=_T0_C),
    ("sigmoid", "initial_temperature_C_approx"): _s(
        1.0, "temperature", "an input (T0 = 30 °C), not a result (f): shown, not fitted", "f", fitted=False, about=True
    ),
    ("sigmoid", "max_axial_delta_C"): _s(1e-3, "temperature", _R_DELTA),
    ("sigmoid", "max_axial_delta_time_s"): _tmax(),
    ("sigmoid", "max_radial_delta_C"): _s(1e-3, "temperature", _R_DELTA),
    ("sigmoid", "max_radial_delta_time_s"): _tmax(),
    ("sigmoid", "uniformity_radial_max"): _ur(),
    ("sigmoid", "uniformity_radial_max_time_s"): _tmax(),
    ("sigmoid", "uniformity_axial_max"): _s(1e-4, "uniformity", _R_UNIF),
    ("sigmoid", "uniformity_axial_max_time_s"): _tmax(),
    ("linear", "friction_work_J"): _s(10.0, "energy", "printed 163.67 kJ (a); " + _R_ENERGY),
    ("linear", "peak_jerk_rad_s3"): _s(100.0, "jerk", "printed 2.353 × 10⁵ (a); " + _R_JERK),
    ("linear", "peak_temperature_C"): _s(1e-3, "temperature", _R_TEMP, offset=_T0_C),
    ("linear", "uniformity_axial_max"): _s(1e-4, "uniformity", _R_UNIF),
    ("linear", "uniformity_radial_max"): _ur(),
    ("linear", "max_axial_delta_C"): _s(1e-3, "temperature", _R_DELTA),
    ("exponential", "friction_work_J"): _s(10.0, "energy", "printed 155.94 kJ (a); " + _R_ENERGY),
    ("exponential", "peak_temperature_C"): _s(1e-3, "temperature", _R_TEMP, offset=_T0_C),
    ("exponential", "peak_temperature_time_s"): _tmax(),
    ("exponential", "uniformity_radial_max"): _ur(),
    ("exponential", "uniformity_axial_max"): _s(1e-4, "uniformity", _R_UNIF),
    ("exponential", "peak_jerk_rad_s3_approx"): _s(100.0, "jerk", _R_ABOUT + "; " + _R_JERK, "a+b+c", about=True),
    ("quartic", "friction_work_J_approx"): _s(1000.0, "energy", "printed 'approximately 156 kJ' (a, c); " + _R_ENERGY, "a+b+c", about=True),
    ("quartic", "peak_jerk_rad_s3"): _s(100.0, "jerk", "printed 3.166 × 10⁵ (a); " + _R_JERK),
    ("quartic", "peak_temperature_time_s"): _tmax(),
}


def paper_sigma(target: Target) -> float | None:
    """σ of a reported number (a :class:`Target`), in its unit, by :data:`PAPER_SIGMA`
    (None: the paper does not define the quantity)."""
    return PAPER_SIGMA[(target.case, target.key)].sigma(target.paper)


def paper_targets(params=None, fitted_only: bool = True):
    """The paper's numbers as :class:`clutchjax.studies.targets.Targets` for a fit in σ units: the
    four cases (sigmoid, linear, exponential, quartic, at the parameter set's speed, with the
    thermal field) and one :class:`~clutchjax.studies.targets.Measured` per target, σ from
    :data:`PAPER_SIGMA` (its reason as the note) and the target's own measure. With
    ``fitted_only`` (default) the numbers that are shown, not fitted, are left out (those
    without a σ always are). ``params`` (default: the default set) is checked to run."""
    validate(params if params is not None else default_params())
    cases = tuple(Case(name, strategy(name), name, None, (), True) for name in CASES)
    index = {name: i for i, name in enumerate(CASES)}
    measured = []
    for t in TARGETS:
        rule = PAPER_SIGMA[(t.case, t.key)]
        sigma = rule.sigma(t.paper)
        if sigma is None or (fitted_only and not rule.fitted):
            continue
        measured.append(Measured(index[t.case], t.key, t.paper, sigma, t.unit, rule.reason, t.measure))
    return Targets(cases, tuple(measured), "the paper's reported numbers (clutchjax.studies.paper.PAPER_SIGMA)")


def paper_free() -> tuple:
    """The 13 free parameters of the paper calibration (:data:`PAPER_FREE`)
    as :class:`clutchjax.studies.targets.Free`: path "subsystem.field", bounds, why; no priors."""
    return tuple(Free(f"{sub}.{field}", float(lo), float(hi), None, None, why) for sub, field, lo, hi, why in PAPER_FREE)


# The 13 parameters the paper does not state that its calibration fits:
# (subsystem, field, lower bound, upper bound, why these bounds)
PAPER_FREE = (
    ("clutch", "mu_static", 0.15, 0.60, "dry copper-based sintered material on steel: 0.2–0.5"),
    ("clutch", "mu_coulomb", 0.15, 0.60, "dry copper-based sintered material on steel: 0.2–0.5"),
    ("clutch", "stribeck_speed_rad_s", 5.0, 600.0, "Stribeck velocity; within the slip range of the engagement"),
    ("clutch", "stribeck_exponent", 1.0, 3.0, "Stribeck exponent; 1–2 in the literature"),
    ("clutch", "inertia_driven_kg_m2", 0.02, 0.30, "driven discs and hub of a 0.1 m clutch pack"),
    ("clutch", "radius_inner_m", 0.03, 0.085, "inner friction radius, below r2 = 0.1 m"),
    ("shafts", "output_stiffness_Nm_rad", 1.0e4, 2.0e5, "hollow steel shaft, 0.5–2 m"),
    ("fan", "damping_Nms_rad", 1e-4, 0.05, "bearing and seal drag of the fan rotor"),
    ("thermal", "thickness_m", 3e-3, 4e-2, "friction disc thickness"),
    ("thermal", "density_kg_m3", 5000.0, 7500.0, "copper-based sintered friction material, porous to dense"),
    ("thermal", "specific_heat_J_kg_K", 380.0, 550.0, "copper-based sintered friction material"),
    ("thermal", "conductivity_W_m_K", 15.0, 60.0, "copper-based sintered friction material"),
    ("thermal", "heat_partition", 0.3, 1.0, "share of the interface heat entering the disc"),
)
