"""Physical parameters of the clutch driveline, as immutable pytrees.

One frozen dataclass per subsystem (:class:`Engine`, :class:`Shafts`, :class:`Clutch`,
:class:`Fan`), grouped in :class:`Params`. Every physical value is a differentiable pytree
leaf in SI units (the unit is in the field name and in its metadata); the few discrete
choices (the engine model) are static metadata.

Every field carries, in its metadata, its unit, the range in which the model is meant to
work, a one-line description and where its default value comes from. :func:`validate`
checks a parameter set against those ranges; :func:`parameter_table` renders them as the
Markdown table in the README. The default set is the paper's case as far as the paper's
text reports it; the paper's Table 1 is lost, so most values are reconstructions (see the
``source`` of each field).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import jax
import numpy as np

from ._pytree import pytree_dataclass

__all__ = [
    "Engine",
    "Shafts",
    "Clutch",
    "Fan",
    "Thermal",
    "Params",
    "ParameterError",
    "default_params",
    "validate",
    "parameter_table",
    "rpm_to_rad_s",
    "ENGINE_MODELS",
]

ENGINE_MODELS = ("governed", "ideal")

# Where a default comes from; each field's ``source`` starts with one of these words.
PAPER = "paper"
ESTIMATE = "engineering estimate"
CALIBRATION = "calibration (optimize/calibrate.py)"


class ParameterError(ValueError):
    """A parameter, file or option is not valid. The message names the field, the value
    and the valid range; the CLI prints it as one line and exits with status 2."""


def rpm_to_rad_s(rpm):
    """Convert a rotation speed from r/min to rad/s (works on arrays and tracers)."""
    return rpm * (2.0 * math.pi / 60.0)


def _field(default, unit, lo, hi, doc, source, *, lo_open=True, hi_open=False):
    """A parameter field: ``default`` with its unit, valid range and provenance."""
    return dataclasses.field(
        default=default,
        metadata=dict(unit=unit, lo=lo, hi=hi, lo_open=lo_open, hi_open=hi_open, doc=doc, source=source),
    )


def _static(default, choices, doc, source):
    return dataclasses.field(default=default, metadata=dict(static=True, choices=choices, doc=doc, source=source, unit=""))


def _table(default, unit, lo, hi, doc, source, *, increasing=False):
    """A short table of values (a tuple of floats, differentiable leaves)."""
    return dataclasses.field(
        default=default,
        metadata=dict(unit=unit, lo=lo, hi=hi, lo_open=True, hi_open=False, doc=doc, source=source, table=True, increasing=increasing),
    )


@pytree_dataclass
class Engine:
    """Engine (input side) of the driveline, paper Eq. 1 (DOF ``e``).

    ``model="governed"``: a speed governor (PI on the engine speed) whose torque is limited
    by the rated power, ``T_e <= P_rated / max(omega_e, omega_rated)``. ``model="ideal"``: an
    ideal speed source, ``omega_e`` held exactly at the set speed (the engine inertia and
    governor gains are then unused).
    """

    model: str = _static(
        "governed",
        ENGINE_MODELS,
        "engine model: PI-governed with a power limit, or ideal speed source",
        f"{ESTIMATE}: a real engine has finite power; the paper rates it at 600 kW",
    )
    speed_rpm: Any = _field(6000.0, "r/min", 0.0, 20000.0, "governor set speed = clutch input speed", f"{PAPER} (Sec. 3.2)")
    rated_speed_rpm: Any = _field(6000.0, "r/min", 0.0, 20000.0, "speed at which the rated power is reached", f"{PAPER} (Sec. 3.2: 600 kW at 6000 r/min)")
    power_limit_W: Any = _field(600e3, "W", 0.0, 1e8, "rated (maximum) shaft power", f"{PAPER} (Sec. 3.2)")
    inertia_kg_m2: Any = _field(
        1.5,
        "kg·m²",
        0.0,
        1e4,
        "I_e, engine low-pressure spool and drive train reflected to the clutch input",
        f"{ESTIMATE} (LP spool of a 600 kW-class turboshaft drive)",
    )
    damping_N_m_s: Any = _field(0.005, "N·m·s/rad", 0.0, 1e3, "c_e, engine absolute (bearing/windage) damping", f"{ESTIMATE}", lo_open=False)
    governor_kp_N_m_s: Any = _field(
        75.0, "N·m·s/rad", 0.0, 1e7, "proportional gain of the speed governor", f"{ESTIMATE}: 2·ζ·ω_b·I_e with ζ = 1, ω_b = 25 rad/s", lo_open=False
    )
    governor_ki_N_m: Any = _field(
        940.0,
        "N·m/rad",
        0.0,
        1e9,
        "integral gain of the speed governor (per rad of speed error integral)",
        f"{ESTIMATE}: ω_b²·I_e with ω_b = 25 rad/s",
        lo_open=False,
    )


@pytree_dataclass
class Shafts:
    """Torsional shafts, paper Eq. 1: input ``ec`` (engine to driving discs) and output
    ``cv`` (driven discs to lift fan)."""

    input_stiffness_N_m_rad: Any = _field(
        3.5e4, "N·m/rad", 0.0, 1e9, "k_ec, input shaft torsional stiffness", f"{ESTIMATE}: G·J/L of a hollow steel shaft 60/50 mm, 1.5 m"
    )
    input_damping_N_m_s: Any = _field(
        1.7, "N·m·s/rad", 0.0, 1e5, "c_ec, input shaft equivalent damping", f"{ESTIMATE}: ≈ 2 % of critical for the shaft mode", lo_open=False
    )
    output_stiffness_N_m_rad: Any = _field(
        10710.0, "N·m/rad", 0.0, 1e9, "k_cv, output shaft torsional stiffness", f"{CALIBRATION}, bounds 1e4–2e5 (G·J/L of a hollow steel shaft 60/50 mm, 4.4 m)"
    )
    output_damping_N_m_s: Any = _field(
        1.7, "N·m·s/rad", 0.0, 1e5, "c_cv, output shaft equivalent damping", f"{ESTIMATE}: ≈ 2 % of critical for the shaft mode", lo_open=False
    )


@pytree_dataclass
class Clutch:
    """Clutch discs and friction law, paper Eq. 1, 3, 4, 5."""

    inertia_driving_kg_m2: Any = _field(0.05, "kg·m²", 0.0, 1e3, "I_c1, clutch driving discs", f"{ESTIMATE}: steel plates and hub, r2 = 0.1 m")
    inertia_driven_kg_m2: Any = _field(
        0.02161, "kg·m²", 0.0, 1e3, "I_c2, clutch driven discs", f"{CALIBRATION}, bounds 0.02–0.3 (friction disc and hub, r2 = 0.1 m)"
    )
    damping_driving_N_m_s: Any = _field(0.002, "N·m·s/rad", 0.0, 1e3, "c_c1, driving discs absolute damping", ESTIMATE, lo_open=False)
    damping_driven_N_m_s: Any = _field(0.002, "N·m·s/rad", 0.0, 1e3, "c_c2, driven discs absolute damping", ESTIMATE, lo_open=False)
    n_pairs: Any = _field(2.0, "-", 1.0, 64.0, "N, number of friction pairs (surfaces in contact)", f"{ESTIMATE}: one friction disc, two faces", lo_open=False)
    radius_inner_m: Any = _field(0.05663, "m", 0.0, 2.0, "r1, inner friction radius", f"{CALIBRATION}, bounds 0.03–0.085 m")
    radius_outer_m: Any = _field(
        0.10,
        "m",
        0.0,
        2.0,
        "r2, outer friction radius (must exceed r1)",
        f"{ESTIMATE}: fixed; the calibration fits r1 and the friction coefficients against it",
    )
    mu_static: Any = _field(
        0.308, "-", 0.0, 2.0, "u_s, static friction coefficient (zero slip)", f"{CALIBRATION}, bounds 0.15–0.6 (copper-based sintered on steel, dry: 0.2–0.5)"
    )
    mu_coulomb: Any = _field(
        0.2449, "-", 0.0, 2.0, "u_c, Coulomb (high-slip) friction coefficient", f"{CALIBRATION}, bounds 0.15–0.6 (copper-based sintered on steel, dry: 0.2–0.5)"
    )
    stribeck_speed_rad_s: Any = _field(24.9, "rad/s", 0.0, 1e4, "γ1, Stribeck velocity of Eq. 4", f"{CALIBRATION}, bounds 5–600 rad/s")
    stribeck_exponent: Any = _field(
        1.0,
        "-",
        1.0,
        4.0,
        "γ2, Stribeck exponent of Eq. 4 (≥ 1: finite slope at zero slip)",
        f"{CALIBRATION}, bounds 1–3 (fit at the lower bound, 1.0004)",
        lo_open=False,
    )
    pressure_max_Pa: Any = _field(1.0e6, "Pa", 0.0, 1e8, "P_max, maximum engagement pressure (profiles are clipped to [0, P_max])", f"{PAPER} (Eq. 20)")
    lock_tolerance_rad_s: Any = _field(0.01, "rad/s", 0.0, 10.0, "Δω, slip below which the clutch counts as locked (Eq. 5)", ESTIMATE)


@pytree_dataclass
class Fan:
    """Lift fan (DOF ``v``) and its load curve, paper Eq. 6."""

    inertia_kg_m2: Any = _field(0.61, "kg·m²", 0.0, 1e4, "I_v, lift fan rotor inertia", f"{PAPER} (Sec. 2.3)")
    damping_N_m_s: Any = _field(
        0.0003729, "N·m·s/rad", 0.0, 1e3, "c_v, fan absolute damping (aerodynamic load is in the load curve)", f"{CALIBRATION}, bounds 1e-4–0.05", lo_open=False
    )
    reference_speed_rpm: Any = _field(
        8500.0, "r/min", 0.0, 1e5, "ω_0, fan reference speed of Eq. 6", f"{CALIBRATION}: Eq. 6 gives the paper's 526.45 N·m load at 6000 r/min (MODEL.md §9)"
    )
    load_scale_N_m: Any = _field(92.14025, "N·m", 0.0, 1e6, "a in T_v = a·exp(ω/(b·ω_0)) − c", f"{PAPER} (Eq. 6)", lo_open=False)
    load_rate: Any = _field(0.36064, "-", 0.0, 100.0, "b in T_v = a·exp(ω/(b·ω_0)) − c", f"{PAPER} (Eq. 6)")
    load_offset_N_m: Any = _field(125.92074, "N·m", 0.0, 1e6, "c in T_v = a·exp(ω/(b·ω_0)) − c", f"{PAPER} (Eq. 6)", lo_open=False)
    cut_in_ratio: Any = _field(0.1126, "-", 0.0, 1.0, "ω_v/ω_0 below which the fan load is zero", f"{PAPER} (Eq. 6)", lo_open=False)


@pytree_dataclass
class Thermal:
    """The friction disc's transient temperature field, paper Eq. 9–15.

    The modelled body is one friction disc, r1 ≤ r ≤ r2 (the clutch radii), 0 ≤ z ≤ H_f,
    heated on both faces; a fraction ``heat_partition`` of each interface's frictional heat
    enters the disc (the rest goes to the mating plate). The paper puts all of it into the
    disc (``heat_partition = 1``); MODEL.md §9 explains why about one half is physical.
    """

    thickness_m: Any = _field(0.017, "m", 0.0, 0.5, "H_f, friction disc thickness", f"{CALIBRATION}, bounds 3–40 mm")
    density_kg_m3: Any = _field(
        7455.0, "kg/m³", 0.0, 3e4, "ρ, disc density", f"{CALIBRATION}, bounds 5000–7500 (copper-based sintered friction material, porous to dense)"
    )
    specific_heat_J_kg_K: Any = _field(
        548.0, "J/(kg·K)", 0.0, 1e4, "c, disc specific heat", f"{CALIBRATION}, bounds 380–550 (copper-based sintered friction material)"
    )
    conductivity_W_m_K: Any = _field(
        59.19, "W/(m·K)", 0.0, 2000.0, "λ, disc thermal conductivity", f"{CALIBRATION}, bounds 15–60 (copper-based sintered friction material)"
    )
    heat_partition: Any = _field(
        0.304,
        "-",
        0.0,
        1.0,
        "η, fraction of each interface's heat that enters the disc",
        f"{CALIBRATION}, bounds 0.3–1 (equal effusivities would give 0.5; the paper uses 1)",
    )
    initial_temperature_C: Any = _field(
        30.0, "°C", 0.0, 500.0, "T_0, initial disc temperature (> 0 °C: U_T of Eq. 19 divides by the mean in °C)", f"{PAPER} (Sec. 3.2: about 30 °C)"
    )
    ambient_temperature_C: Any = _field(
        30.0, "°C", 0.0, 500.0, "air temperature for convection at r1 and r2", f"{PAPER} (Sec. 2.5.3: environment = initial temperature)"
    )
    air_conductivity_W_m_K: Any = _field(0.0263, "W/(m·K)", 0.0, 1.0, "λ_air in Eq. 13 (0 switches convection off)", f"{ESTIMATE}: air at 300 K", lo_open=False)
    air_viscosity_m2_s: Any = _field(1.59e-5, "m²/s", 0.0, 1e-2, "η_air, kinematic viscosity of air in Eq. 14", f"{ESTIMATE}: air at 300 K")
    fade_temperatures_C: Any = _table(
        (0.0, 250.0, 300.0, 400.0),
        "°C",
        -100.0,
        2000.0,
        "temperatures of the μ(T) fade table (two-way coupling only)",
        f"{ESTIMATE}: fade above the 250–300 °C threshold the paper cites",
        increasing=True,
    )
    fade_factors: Any = _table((1.0, 1.0, 0.85, 0.6), "-", 0.0, 2.0, "friction multipliers at fade_temperatures_C (two-way coupling only)", ESTIMATE)
    disc_speed: str = _static(
        "driven",
        ("driven", "driving"),
        "which clutch speed the heated disc turns at (for convection, Eq. 14)",
        f"{ESTIMATE}: the friction discs are the driven discs",
    )
    coupling: str = _static(
        "one-way",
        ("one-way", "two-way"),
        "two-way: friction coefficient scaled by the μ(T) table at the torque-weighted face temperature",
        "off by default: the paper's case",
    )


@pytree_dataclass
class Params:
    """The whole parameter set: one pytree of the five subsystems."""

    engine: Engine = dataclasses.field(default_factory=Engine)
    shafts: Shafts = dataclasses.field(default_factory=Shafts)
    clutch: Clutch = dataclasses.field(default_factory=Clutch)
    fan: Fan = dataclasses.field(default_factory=Fan)
    thermal: Thermal = dataclasses.field(default_factory=Thermal)


SUBSYSTEMS = {"engine": Engine, "shafts": Shafts, "clutch": Clutch, "fan": Fan, "thermal": Thermal}


def default_params() -> Params:
    """The built-in default parameter set (the paper's case, reconstructed)."""
    return Params()


def _range_text(meta) -> str:
    lo = "(" if meta["lo_open"] else "["
    hi = ")" if meta["hi_open"] else "]"
    return f"{lo}{meta['lo']:g}, {meta['hi']:g}{hi}"


def _in_range(value: float, meta) -> bool:
    lo, hi = meta["lo"], meta["hi"]
    above = value > lo if meta["lo_open"] else value >= lo
    below = value < hi if meta["hi_open"] else value <= hi
    return above and below


def _concrete(x):
    """The value as a numpy array, or None when it is a tracer (inside jit/vmap/grad)."""
    try:
        return np.asarray(x, dtype=float)
    except (TypeError, jax.errors.TracerArrayConversionError, jax.errors.ConcretizationTypeError):
        return None


def validate(params: Params) -> Params:
    """Check every field against its documented range and the cross-field rules.

    Leaves may be scalars or arrays (a batch); every element is checked. Tracers are
    skipped (validate before transforming). Returns ``params`` unchanged.

    Raises:
        ParameterError: naming the field, the offending value and the valid range.
    """
    if not isinstance(params, Params):
        raise ParameterError(f"params must be a clutchjax.Params, got {type(params).__name__}")
    for name, cls in SUBSYSTEMS.items():
        sub = getattr(params, name)
        if not isinstance(sub, cls):
            raise ParameterError(f"params.{name} must be a clutchjax.{cls.__name__}, got {type(sub).__name__}")
        for f in dataclasses.fields(sub):
            value = getattr(sub, f.name)
            meta = f.metadata
            if meta.get("static"):
                if value not in meta["choices"]:
                    raise ParameterError(f"{name}.{f.name} = {value!r} is not valid; choose one of {', '.join(meta['choices'])}")
                continue
            arr = _concrete(value)
            if arr is None:
                continue
            if meta.get("table"):
                if arr.ndim < 1 or arr.shape[-1] < 2:
                    raise ParameterError(f"{name}.{f.name} must list at least 2 values, got {value!r}")
                if meta["increasing"] and np.any(np.diff(arr, axis=-1) <= 0):
                    raise ParameterError(f"{name}.{f.name} = {list(np.ravel(arr))} must be strictly increasing")
            for v in np.atleast_1d(arr).ravel():
                if not np.isfinite(v):
                    raise ParameterError(f"{name}.{f.name} = {v} is not finite; valid range {_range_text(meta)} {meta['unit']}")
                if not _in_range(float(v), meta):
                    raise ParameterError(f"{name}.{f.name} = {v:g} is outside the valid range {_range_text(meta)} {meta['unit']}")
    r1 = _concrete(params.clutch.radius_inner_m)
    r2 = _concrete(params.clutch.radius_outer_m)
    if r1 is not None and r2 is not None and np.any(r2 <= r1):
        raise ParameterError(f"clutch.radius_outer_m = {np.max(r2):g} must be greater than clutch.radius_inner_m = {np.max(r1):g} (valid: r2 > r1)")
    th = params.thermal
    temps, factors = _concrete(th.fade_temperatures_C), _concrete(th.fade_factors)
    if temps is not None and factors is not None and temps.shape[-1] != factors.shape[-1]:
        raise ParameterError(f"thermal.fade_factors has {factors.shape[-1]} values but thermal.fade_temperatures_C has {temps.shape[-1]}; they must match")
    h = _concrete(th.thickness_m)
    if h is not None and r1 is not None and r2 is not None and np.any(h > (r2 - r1) * 10):
        raise ParameterError(f"thermal.thickness_m = {np.max(h):g} is more than 10 × the friction ring width r2 − r1; not a disc")
    return params


def parameter_table(params: Params | None = None) -> str:
    """A Markdown table of every parameter: value, unit, valid range, meaning, source."""
    params = params or default_params()
    rows = ["| parameter | value | unit | valid range | meaning | source |", "|---|---|---|---|---|---|"]
    for name in SUBSYSTEMS:
        sub = getattr(params, name)
        for f in dataclasses.fields(sub):
            meta = f.metadata
            value = getattr(sub, f.name)
            rng = " / ".join(meta["choices"]) if meta.get("static") else _range_text(meta)
            if meta.get("static"):
                shown = value
            elif meta.get("table"):
                shown = ", ".join(f"{float(v):g}" for v in value)
            else:
                shown = f"{float(value):g}"
            rows.append(f"| `{name}.{f.name}` | {shown} | {meta['unit']} | {rng} | {meta['doc']} | {meta['source']} |")
    return "\n".join(rows)
