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
import sys
import numbers
from typing import Any

import jax
import numpy as np

from .pytree import pytree_dataclass

__all__ = [
    "Engine",
    "Shafts",
    "Clutch",
    "Fan",
    "Thermal",
    "Params",
    "ParameterError",
    "RecompileWarning",
    "default_params",
    "validate",
    "set_param",
    "get_param",
    "parameter_table",
    "parameter_ranges",
    "rpm_to_rad_s",
    "is_real_number",
    "check_number",
    "check_scalar",
    "ENGINE_MODELS",
    "RENAMED_KEYS",
]

# Keys renamed to the one unit grammar (N·m as ``Nm``, N·m·s as ``Nms``, numerator first, then
# each denominator): a file with an old key is refused with the new one named.
RENAMED_KEYS = {
    "engine.damping_N_m_s": "engine.damping_Nms_rad",
    "engine.governor_kp_N_m_s": "engine.governor_kp_Nms_rad",
    "engine.governor_ki_N_m": "engine.governor_ki_Nm_rad",
    "shafts.input_stiffness_N_m_rad": "shafts.input_stiffness_Nm_rad",
    "shafts.input_damping_N_m_s": "shafts.input_damping_Nms_rad",
    "shafts.output_stiffness_N_m_rad": "shafts.output_stiffness_Nm_rad",
    "shafts.output_damping_N_m_s": "shafts.output_damping_Nms_rad",
    "clutch.damping_driving_N_m_s": "clutch.damping_driving_Nms_rad",
    "clutch.damping_driven_N_m_s": "clutch.damping_driven_Nms_rad",
    "fan.damping_N_m_s": "fan.damping_Nms_rad",
    "fan.load_scale_N_m": "fan.load_scale_Nm",
    "fan.load_offset_N_m": "fan.load_offset_Nm",
}

ENGINE_MODELS = ("governed", "ideal")

# Where a default comes from; each field's ``source`` starts with one of these words.
PAPER = "paper"
ESTIMATE = "engineering estimate"
CALIBRATION = "calibration (optimize/calibrate.py)"
PUBLISHED = "published value"  # a cited source other than the paper


class ParameterError(ValueError):
    """A parameter, file or option is not valid. The message names the field, the value
    and the valid range; the CLI prints it as one line and exits with status 2."""


class RecompileWarning(UserWarning):
    """A profile whose every new instance compiles the simulation again: a plain callable
    ``t -> P`` is a static part of the compiled program (seconds per new callable for a
    run, tens of seconds for a gradient; ``docs/PROFILES.md`` has the measured numbers).
    Write the profile as a pytree with its numbers as leaves instead
    (:func:`~clutchjax.model.pressure.profile_pytree`), or a :class:`~clutchjax.model.pressure.Tabulated`
    curve, and it compiles once for any values."""


def rpm_to_rad_s(rpm):
    """Convert a rotation speed from r/min to rad/s (works on arrays and tracers)."""
    return rpm * (2.0 * math.pi / 60.0)


def _field(default, unit, lo, hi, doc, source, *, why, lo_open=None, hi_open=False, whole=False):
    """A parameter field: ``default`` with its unit, the range in which the model is meant
    to work (and ``why``: physics, stability or the paper), a description and provenance.
    ``whole=True``: a count, which must be a whole number (8.0 is, 8.5 is not)."""
    return dataclasses.field(
        default=default,
        # a zero lower bound is excluded unless said otherwise (a zero inertia or radius has no meaning)
        metadata=dict(
            unit=unit, lo=lo, hi=hi, lo_open=(lo == 0.0) if lo_open is None else lo_open, hi_open=hi_open, doc=doc, source=source, why=why, whole=whole
        ),
    )


def _static(default, choices, doc, source):
    return dataclasses.field(default=default, metadata=dict(static=True, choices=choices, doc=doc, source=source, unit=""))


def _table(default, unit, lo, hi, doc, source, *, why, increasing=False):
    """A short table of values (a tuple of floats, differentiable leaves)."""
    return dataclasses.field(
        default=default,
        metadata=dict(unit=unit, lo=lo, hi=hi, lo_open=True, hi_open=False, doc=doc, source=source, why=why, table=True, increasing=increasing),
    )


# -- The library boundary: what counts as a number, and the one check of a value against a range.


def is_real_number(x) -> bool:
    """True when ``x`` is one real number: a Python ``int`` or ``float`` (any
    :class:`numbers.Real`, which includes the NumPy integer and floating scalars such as
    ``np.float32`` and ``np.int64``) or a 0-d NumPy array of an integer or floating dtype.

    False for bools (``True``, ``np.True_``: a flag is not a quantity, and ``True`` would
    silently count as 1), strings (also numeric ones such as ``"6000"``), complex numbers,
    ``None``, arrays of one or more dimensions and JAX values (tracers and ``jax.Array``;
    :func:`validate` checks concrete arrays element by element and skips tracers). The one
    test of "is this a number" of the library boundary (parameters, profiles, config)."""
    if isinstance(x, (bool, np.bool_)):
        return False
    if isinstance(x, numbers.Real):
        return True
    return isinstance(x, np.ndarray) and x.ndim == 0 and x.dtype.kind in "iuf"


def _plain(x):
    """A NumPy scalar or 0-d NumPy array (or any other :class:`numbers.Real`) as the Python
    ``int`` or ``float`` it holds; anything else unchanged. ``np.float32(6000.0)`` → ``6000.0``:
    a NumPy scalar leaf would otherwise set the precision of the whole simulation (JAX's
    type promotion makes one float32 leaf among Python floats a float32 run)."""
    if type(x) in (int, float) or not is_real_number(x):
        return x
    if isinstance(x, numbers.Integral) or (isinstance(x, np.ndarray) and x.dtype.kind in "iu"):
        return int(x)
    return float(x)


def _plain_numbers(self):
    """``__post_init__`` of the parameter dataclasses: a NumPy scalar or 0-d NumPy array
    given for a number (or inside a table) becomes the Python number it holds, so that it
    gives the same results as that Python number. Arrays (batches), JAX values and anything
    else are kept as given: :func:`validate` checks them. Nothing is validated here, and
    pytrees rebuilt by JAX transformations do not come here (see ``_pytree``)."""
    for f in dataclasses.fields(self):
        if f.metadata.get("static"):
            continue
        value = getattr(self, f.name)
        if f.metadata.get("table") and isinstance(value, tuple):
            plain = tuple(_plain(v) for v in value)
            changed = any(a is not b for a, b in zip(plain, value))
        else:
            plain = _plain(value)
            changed = plain is not value
        if changed:
            object.__setattr__(self, f.name, plain)


def _is_abstract(x) -> bool:
    """A value not known yet: a tracer (inside jit/vmap/grad) or an abstract shape."""
    return isinstance(x, (jax.core.Tracer, jax.ShapeDtypeStruct))


def short_repr(value, limit=80) -> str:
    """``repr(value)`` on one line, cut to ``limit`` characters (error messages)."""
    text = " ".join(repr(_plain(value)).split())
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _numbers(x, sequence=False):
    """The numbers in ``x`` as a float64 NumPy array (0-d for one number), or None when ``x``
    is traced or abstract (nothing to check before the transformation runs). A concrete
    array (NumPy or JAX) of an integer or floating dtype is accepted whole: its elements are
    the batch. With ``sequence=True`` a list or tuple of numbers is accepted too (tables).

    Raises:
        TypeError: ``x`` holds something that is not a number (a string, a bool, None...).
    """
    if _is_abstract(x):
        return None
    if is_real_number(x):
        try:
            return np.asarray(x, dtype=float)
        except OverflowError:  # a Python int beyond the float range (copysign would overflow too)
            return np.asarray(math.inf if x > 0 else -math.inf)
    if isinstance(x, (np.ndarray, jax.Array)):
        if not (jax.numpy.issubdtype(x.dtype, np.integer) or jax.numpy.issubdtype(x.dtype, np.floating)):
            raise TypeError(f"dtype {x.dtype}")
        return np.asarray(x, dtype=float)
    if sequence and isinstance(x, (list, tuple)):
        items = [_numbers(v) for v in x]
        if any(v is None for v in items):
            return None
        return np.stack(np.broadcast_arrays(*items), axis=-1) if items else np.zeros(0)
    raise TypeError(type(x).__name__)


def _unbounded(rng) -> bool:
    return rng["lo"] == -math.inf and rng["hi"] == math.inf


def _valid_text(rng, why="") -> str:
    """ "; valid range [lo, hi] unit (why)", or just the reason for a range without bounds."""
    if _unbounded(rng):
        return why
    return f"; valid range {range_text(rng)}{_unit_suffix(rng['unit'])}{why}"


def _not_a_number(label, value, rng, what="a number", why="") -> str:
    flag = isinstance(value, (bool, np.bool_)) or (isinstance(value, (np.ndarray, jax.Array)) and value.dtype == bool)
    return f"{label} = {short_repr(value)} must be {what}{', not a bool' if flag else ''}{_valid_text(rng, why)}"


def _check_elements(label, arr, rng, *, whole=False, why=""):
    """Every element of ``arr`` finite, inside ``rng`` and (``whole``) a whole number; the
    message names ``label``, the first offending element and the valid range."""
    flat = np.atleast_1d(arr).ravel()
    finite = np.isfinite(flat)
    lo, hi = rng["lo"], rng["hi"]
    with np.errstate(invalid="ignore"):
        inside = (flat > lo if rng["lo_open"] else flat >= lo) & (flat < hi if rng["hi_open"] else flat <= hi)
        ok = finite & inside & ((flat == np.round(flat)) if whole else True)
    if np.all(ok):
        return
    v = flat[int(np.argmin(ok))]
    where = f"valid range {range_text(rng)}{_unit_suffix(rng['unit'])}{why}"
    if not np.isfinite(v) and _unbounded(rng):
        raise ParameterError(f"{label} = {v} must be a finite number{why}")
    if not np.isfinite(v):
        raise ParameterError(f"{label} = {v} is not finite; {where}")
    if not _in_range(float(v), rng):
        raise ParameterError(f"{label} = {v:g} is outside the {where}")
    raise ParameterError(f"{label} = {v:g} must be a whole number (a count); {where}")


def check_number(label, value, lo, hi, unit, *, lo_open=False, hi_open=False, whole=False, scalar=False, why="", what="a number"):
    """Check one value at the library boundary and return it with NumPy scalars made plain.

    ``value`` must be a real number (:func:`is_real_number`) or, unless ``scalar``, a
    concrete array of them (every element is checked) or a tracer (returned unchanged:
    nothing to check yet). It must be finite and within ``lo``..``hi`` [``unit``], the ends
    open or closed as said, and a whole number when ``whole``. Returns ``value``, with a
    NumPy scalar or 0-d array replaced by the Python number it holds (an ``int`` when
    ``whole``). ``why``, if given, is a short reason for the range, shown in the message;
    ``what`` names what the value must be when it is not a number at all.

    Raises:
        ParameterError: naming ``label``, the value and the valid range, on one line.
    """
    rng = dict(lo=lo, hi=hi, lo_open=lo_open, hi_open=hi_open, unit=unit)
    why = f" ({why})" if why else ""
    if isinstance(value, int) and not isinstance(value, bool) and abs(value) > sys.float_info.max:
        raise ParameterError(f"{label} = {short_repr(value)} is too large to be a float{_valid_text(rng, why)}")
    try:
        if scalar and not is_real_number(value):
            raise TypeError(type(value).__name__)
        arr = _numbers(value)
    except TypeError:
        raise ParameterError(_not_a_number(label, value, rng, what=what, why=why)) from None
    if arr is None:
        return value
    _check_elements(label, arr, rng, whole=whole, why=why)
    value = _plain(value)
    return int(value) if whole and is_real_number(value) else value


def check_scalar(label, value, lo=-math.inf, hi=math.inf, unit="", **kw) -> float:
    """One real number read from a file or given by a caller, checked by :func:`check_number`
    (``scalar=True``; ``kw`` as there), as a Python float. With no bounds given it must be
    finite: what a file reader needs before its own rules."""
    return float(check_number(label, value, lo, hi, unit, scalar=True, **kw))


@pytree_dataclass
class Engine:
    """Engine (input side) of the driveline, paper Eq. 1 (DOF ``e``).

    ``model="governed"``: a speed governor (PI on the engine speed) whose torque is limited
    by the rated power, ``T_e <= P_rated / max(omega_e, omega_rated)``. ``model="ideal"``: an
    ideal speed source, ``omega_e`` held exactly at the set speed (the engine inertia and
    governor gains are then unused).
    """

    __post_init__ = _plain_numbers

    model: str = _static(
        "governed",
        ENGINE_MODELS,
        "engine model: PI-governed with a power limit, or ideal speed source",
        f"{ESTIMATE}: a real engine has finite power; the paper rates it at 600 kW",
    )
    speed_rpm: Any = _field(
        6000.0,
        "r/min",
        0.0,
        12000.0,
        "governor set speed = clutch input speed",
        f"{PAPER} (Sec. 3.2)",
        why="idle to 2 × the paper's 6000 r/min; the fan load (Eq. 6) is an exponential fit near the paper's speeds, not to be trusted far beyond",
    )
    rated_speed_rpm: Any = _field(
        6000.0,
        "r/min",
        0.0,
        12000.0,
        "speed at which the rated power is reached",
        f"{PAPER} (Sec. 3.2: 600 kW at 6000 r/min)",
        why="as the set speed",
    )
    power_limit_W: Any = _field(
        600e3,
        "W",
        100000,
        1e7,
        "rated (maximum) shaft power",
        f"{PAPER} (Sec. 3.2)",
        why="0.1–10 MW, the class of shaft drive the model is built for (paper: 600 kW; the fan takes 330 kW at 6000 r/min)",
    )
    inertia_kg_m2: Any = _field(
        1.5,
        "kg·m²",
        0.1,
        50.0,
        "I_e, engine low-pressure spool and drive train reflected to the clutch input",
        f"{ESTIMATE} (LP spool of a 600 kW-class turboshaft drive)",
        why="a light turboshaft spool to a heavy drive train; with positive gains the PI governor is stable for any inertia, and dt·k_p/I_e stays < 0.1",
    )
    damping_Nms_rad: Any = _field(
        0.005,
        "N·m·s/rad",
        0.0,
        0.1,
        "c_e, engine absolute (bearing/windage) damping",
        f"{ESTIMATE}",
        why="bearing and windage losses up to 40 kW at 6000 r/min (7 % of the rated power)",
        lo_open=False,
    )
    governor_kp_Nms_rad: Any = _field(
        75.0,
        "N·m·s/rad",
        0.0,
        1000.0,
        "proportional gain of the speed governor",
        f"{ESTIMATE}: 2·ζ·ω_b·I_e with ζ = 1, ω_b = 25 rad/s",
        why="0 to 13 × the default; the explicit update needs dt·k_p/I_e < 1 (checked with the step)",
        lo_open=False,
    )
    governor_ki_Nm_rad: Any = _field(
        940.0,
        "N·m/rad",
        0.0,
        100000,
        "integral gain of the speed governor (per rad of speed error integral)",
        f"{ESTIMATE}: ω_b²·I_e with ω_b = 25 rad/s",
        why="0 to 100 × the default",
        lo_open=False,
    )


@pytree_dataclass
class Shafts:
    """Torsional shafts, paper Eq. 1: input ``ec`` (engine to driving discs) and output
    ``cv`` (driven discs to lift fan)."""

    __post_init__ = _plain_numbers

    input_stiffness_Nm_rad: Any = _field(
        3.5e4,
        "N·m/rad",
        1000.0,
        1e9,
        "k_ec, input shaft torsional stiffness",
        f"{ESTIMATE}: G·J/L of a hollow steel shaft 60/50 mm, 1.5 m",
        why="a flexible quill shaft (1e3) to a rigid coupling (1e9, the rigid limit); above about 2e5 N·m/rad the default 1e-4 s step no longer resolves the shaft mode, and check_step asks for a smaller dt_s",
    )
    input_damping_Nms_rad: Any = _field(
        1.7,
        "N·m·s/rad",
        0.0,
        10000.0,
        "c_ec, input shaft equivalent damping",
        f"{ESTIMATE}: ≈ 2 % of critical for the shaft mode",
        why="0 to the critical damping 2·√(k·I) of the stiffest shaft on the lightest discs; the explicit step needs dt·c/I < 1 (check_step)",
        lo_open=False,
    )
    output_stiffness_Nm_rad: Any = _field(
        10710.0,
        "N·m/rad",
        1000.0,
        1e9,
        "k_cv, output shaft torsional stiffness",
        f"{CALIBRATION}, bounds 1e4–2e5 (G·J/L of a hollow steel shaft 60/50 mm, 4.4 m)",
        why="as the input shaft (the calibration's bounds are 1e4–2e5)",
    )
    output_damping_Nms_rad: Any = _field(
        1.7,
        "N·m·s/rad",
        0.0,
        10000.0,
        "c_cv, output shaft equivalent damping",
        f"{ESTIMATE}: ≈ 2 % of critical for the shaft mode",
        why="as the input shaft",
        lo_open=False,
    )


@pytree_dataclass
class Clutch:
    """Clutch discs and friction law, paper Eq. 1, 3, 4, 5."""

    __post_init__ = _plain_numbers

    inertia_driving_kg_m2: Any = _field(
        0.05,
        "kg·m²",
        0.02,
        1.0,
        "I_c1, clutch driving discs",
        f"{ESTIMATE}: steel plates and hub, r2 = 0.1 m",
        why="steel plates and hub of 0.05–0.3 m radius; lighter discs would push the shaft modes past the default step",
    )
    inertia_driven_kg_m2: Any = _field(
        0.02161,
        "kg·m²",
        0.02,
        1.0,
        "I_c2, clutch driven discs",
        f"{CALIBRATION}, bounds 0.02–0.3 (friction disc and hub, r2 = 0.1 m)",
        why="as the driving discs (the calibration's bounds are 0.02–0.3)",
    )
    damping_driving_Nms_rad: Any = _field(
        0.002,
        "N·m·s/rad",
        0.0,
        0.1,
        "c_c1, driving discs absolute damping",
        ESTIMATE,
        why="as the engine damping",
        lo_open=False,
    )
    damping_driven_Nms_rad: Any = _field(
        0.002,
        "N·m·s/rad",
        0.0,
        0.1,
        "c_c2, driven discs absolute damping",
        ESTIMATE,
        why="as the engine damping",
        lo_open=False,
    )
    n_pairs: Any = _field(
        2.0,
        "-",
        1.0,
        16.0,
        "N, number of friction pairs (surfaces in contact)",
        f"{ESTIMATE}: one friction disc, two faces",
        why="one to eight friction discs; the thermal model needs an even number (both faces of each disc heated)",
        lo_open=False,
        whole=True,
    )
    radius_inner_m: Any = _field(
        0.05663,
        "m",
        0.01,
        0.5,
        "r1, inner friction radius",
        f"{CALIBRATION}, bounds 0.03–0.085 m",
        why="small to the largest aircraft clutches; r1 > 0 because the radial conduction term of Eq. 9 has 1/r",
    )
    radius_outer_m: Any = _field(
        0.10,
        "m",
        0.02,
        0.6,
        "r2, outer friction radius (must exceed r1)",
        f"{ESTIMATE}: fixed; the calibration fits r1 and the friction coefficients against it",
        why="as r1; r2 > r1 is checked separately",
    )
    mu_static: Any = _field(
        0.308,
        "-",
        0.05,
        1.0,
        "u_s, static friction coefficient (zero slip)",
        f"{CALIBRATION}, bounds 0.15–0.6 (copper-based sintered on steel, dry: 0.2–0.5)",
        why="dry friction pairs: 0.05 (contaminated) to 1.0 (sintered metal at its highest)",
    )
    mu_coulomb: Any = _field(
        0.2449,
        "-",
        0.05,
        1.0,
        "u_c, Coulomb (high-slip) friction coefficient",
        f"{CALIBRATION}, bounds 0.15–0.6 (copper-based sintered on steel, dry: 0.2–0.5)",
        why="as u_s",
    )
    stribeck_speed_rad_s: Any = _field(
        24.9,
        "rad/s",
        0.1,
        1000.0,
        "γ1, Stribeck velocity of Eq. 4",
        f"{CALIBRATION}, bounds 5–600 rad/s",
        why="the calibration's bounds are 5–600 rad/s; below 0.1 rad/s the Stribeck drop is sharper than the lock tolerance",
    )
    stribeck_exponent: Any = _field(
        1.0,
        "-",
        1.0,
        4.0,
        "γ2, Stribeck exponent of Eq. 4 (≥ 1: finite slope at zero slip)",
        f"{CALIBRATION}, bounds 1–3 (fit at the lower bound, 1.0004)",
        why="≥ 1 keeps the slope of Eq. 4 finite at zero slip; 1–2 in the literature",
        lo_open=False,
    )
    pressure_max_Pa: Any = _field(
        1.0e6,
        "Pa",
        10000.0,
        1e7,
        "P_max, maximum engagement pressure (profiles are clipped to [0, P_max])",
        f"{PAPER} (Eq. 20)",
        why="0.01–10 MPa: dry friction materials take a few MPa at most (paper: 1 MPa)",
    )
    lock_tolerance_rad_s: Any = _field(
        0.01,
        "rad/s",
        1e-06,
        1.0,
        "Δω, slip below which the clutch counts as locked (Eq. 5)",
        ESTIMATE,
        why="from the 1e-5 rad/s of the step-convergence studies (still far above float64 round-off of a 600 rad/s speed) to 1 rad/s, below any slip the friction law resolves",
    )
    specific_wear_m3_J: Any = _field(
        2.0e-14,
        "m³/J",
        0.0,
        1e-11,
        "k_w, worn volume of the friction material per joule of friction work (energy wear law)",
        f"{PUBLISHED}: Industrial Friction Materials Ltd, Bronze Transmission Discs data sheet "
        "(industrialfriction.com): dry wear rate < 2.0e-8 cm³/J for high-copper sintered bronze on steel (wet ≤ 1.0e-8); "
        "an upper bound, so real dry wear is likely 0.5–2e-14 m³/J",
        why="0 (no wear) to 500 × the sintered-bronze value, covering organic and worn-in materials",
        lo_open=False,
    )
    wear_limit_m: Any = _field(
        3.75e-4,
        "m",
        1e-6,
        0.01,
        "allowed wear depth of each friction face before the disc is replaced",
        f"{PUBLISHED}: AP Racing, metallic race clutch maintenance: 0.75 mm of wear-in for a single sintered "
        "driven plate (2.63 to 1.88 mm), shared by its two faces",
        why="1 µm to 10 mm: linings are a few mm thick",
    )


@pytree_dataclass
class Fan:
    """Lift fan (DOF ``v``) and its load curve, paper Eq. 6."""

    __post_init__ = _plain_numbers

    inertia_kg_m2: Any = _field(
        0.61,
        "kg·m²",
        0.05,
        10.0,
        "I_v, lift fan rotor inertia",
        f"{PAPER} (Sec. 2.3)",
        why="small to large lift-fan rotors (paper: 0.61 kg·m²)",
    )
    damping_Nms_rad: Any = _field(
        0.0003729,
        "N·m·s/rad",
        0.0,
        0.1,
        "c_v, fan absolute damping (aerodynamic load is in the load curve)",
        f"{CALIBRATION}, bounds 1e-4–0.05",
        why="as the engine damping (the aerodynamic load is in Eq. 6)",
        lo_open=False,
    )
    reference_speed_rpm: Any = _field(
        8500.0,
        "r/min",
        2000.0,
        30000.0,
        "ω_0, fan reference speed of Eq. 6",
        f"{CALIBRATION}: Eq. 6 gives the paper's 526.45 N·m load at 6000 r/min (docs/MODEL.md §9)",
        why="keeps the exponent of Eq. 6, ω/(b·ω_0), below 30 over the whole speed range",
    )
    load_scale_Nm: Any = _field(
        92.14025,
        "N·m",
        0.0,
        10000.0,
        "a in T_v = a·exp(ω/(b·ω_0)) − c",
        f"{PAPER} (Eq. 6)",
        why="Eq. 6 fit constant: up to 100 × the paper's",
        lo_open=False,
    )
    load_rate: Any = _field(
        0.36064,
        "-",
        0.2,
        5.0,
        "b in T_v = a·exp(ω/(b·ω_0)) − c",
        f"{PAPER} (Eq. 6)",
        why="Eq. 6 fit constant: keeps the exponent below 30 (with ω_0 ≥ 2000 r/min)",
    )
    load_offset_Nm: Any = _field(
        125.92074,
        "N·m",
        0.0,
        10000.0,
        "c in T_v = a·exp(ω/(b·ω_0)) − c",
        f"{PAPER} (Eq. 6)",
        why="Eq. 6 fit constant: up to 100 × the paper's",
        lo_open=False,
    )
    cut_in_ratio: Any = _field(
        0.1126,
        "-",
        0.0,
        1.0,
        "ω_v/ω_0 below which the fan load is zero",
        f"{PAPER} (Eq. 6)",
        why="a fraction of the reference speed",
        lo_open=False,
    )


@pytree_dataclass
class Thermal:
    """The friction disc's transient temperature field, paper Eq. 9–15.

    The modelled body is one friction disc, r1 ≤ r ≤ r2 (the clutch radii), 0 ≤ z ≤ H_f,
    heated on both faces; a fraction ``heat_partition`` of each interface's frictional heat
    enters the disc (the rest goes to the mating plate). The paper puts all of it into the
    disc (``heat_partition = 1``); docs/MODEL.md §9 explains why about one half is physical.
    """

    __post_init__ = _plain_numbers

    thickness_m: Any = _field(
        0.017,
        "m",
        0.001,
        0.05,
        "H_f, friction disc thickness",
        f"{CALIBRATION}, bounds 3–40 mm",
        why="1–50 mm friction discs (the calibration's bounds are 3–40 mm)",
    )
    density_kg_m3: Any = _field(
        7455.0,
        "kg/m³",
        1000.0,
        9000.0,
        "ρ, disc density",
        f"{CALIBRATION}, bounds 5000–7500 (copper-based sintered friction material, porous to dense)",
        why="organic to copper-based sintered friction materials",
    )
    specific_heat_J_kg_K: Any = _field(
        548.0,
        "J/(kg·K)",
        300.0,
        2000.0,
        "c, disc specific heat",
        f"{CALIBRATION}, bounds 380–550 (copper-based sintered friction material)",
        why="metals (≈ 400) to organic materials (≈ 1500)",
    )
    conductivity_W_m_K: Any = _field(
        59.19,
        "W/(m·K)",
        1.0,
        400.0,
        "λ, disc thermal conductivity",
        f"{CALIBRATION}, bounds 15–60 (copper-based sintered friction material)",
        why="organic friction material (≈ 1) to copper (≈ 400); the stable thermal step (Eq. 18) shrinks as λ grows",
    )
    heat_partition: Any = _field(
        0.304,
        "-",
        0.0,
        1.0,
        "η, fraction of each interface's heat that enters the disc",
        f"{CALIBRATION}, bounds 0.3–1 (equal effusivities would give 0.5; the paper uses 1)",
        why="a fraction of the interface heat",
    )
    initial_temperature_C: Any = _field(
        30.0,
        "°C",
        0.0,
        500.0,
        "T_0, initial disc temperature (> 0 °C: U_T of Eq. 19 divides by the mean in °C)",
        f"{PAPER} (Sec. 3.2: about 30 °C)",
        why="above 0 °C because U_T (Eq. 19) divides by the mean in °C; 500 °C is past any dry friction material's limit",
    )
    ambient_temperature_C: Any = _field(
        30.0,
        "°C",
        0.0,
        500.0,
        "air temperature for convection at r1 and r2",
        f"{PAPER} (Sec. 2.5.3: environment = initial temperature)",
        why="as the initial temperature",
    )
    air_conductivity_W_m_K: Any = _field(
        0.0263,
        "W/(m·K)",
        0.0,
        0.1,
        "λ_air in Eq. 13 (0 switches convection off)",
        f"{ESTIMATE}: air at 300 K",
        why="air from −50 to 700 °C; 0 switches convection off",
        lo_open=False,
    )
    air_viscosity_m2_s: Any = _field(
        1.59e-5,
        "m²/s",
        1e-06,
        0.001,
        "η_air, kinematic viscosity of air in Eq. 14",
        f"{ESTIMATE}: air at 300 K",
        why="air from sea level to 20 km, cold to hot",
    )
    fade_temperatures_C: Any = _table(
        (0.0, 250.0, 300.0, 400.0),
        "°C",
        -100.0,
        2000.0,
        "temperatures of the μ(T) fade table (two-way coupling only)",
        f"{ESTIMATE}: fade above the 250–300 °C threshold the paper cites",
        why="table of temperatures, strictly increasing",
        increasing=True,
    )
    fade_factors: Any = _table(
        (1.0, 1.0, 0.85, 0.6),
        "-",
        0.0,
        2.0,
        "friction multipliers at fade_temperatures_C (two-way coupling only)",
        ESTIMATE,
        why="friction multipliers: full fade (0) to doubling",
    )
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


def param_path(params, path):
    """``(subsystem, field)`` named by ``path`` = ``'subsystem.field'``; the message of a
    wrong one lists what exists."""
    if not isinstance(params, Params):
        raise ParameterError(f"params must be a clutchjax.Params, got {type(params).__name__}")
    parts = path.split(".") if isinstance(path, str) else None
    if not parts or len(parts) != 2:
        raise ParameterError(f"parameter path {short_repr(path)} must be 'subsystem.field', with subsystem one of {', '.join(SUBSYSTEMS)}")
    name, field = parts
    if name not in SUBSYSTEMS:
        raise ParameterError(f"parameter path {path!r} names no subsystem {name!r}; subsystems: {', '.join(SUBSYSTEMS)}")
    fields = [f.name for f in dataclasses.fields(SUBSYSTEMS[name])]
    if field not in fields:
        raise ParameterError(f"parameter path {path!r} names no field of {name}; its fields: {', '.join(fields)}")
    return name, field


def get_param(params: Params, path: str):
    """The value of the parameter at ``path`` = ``'subsystem.field'`` (``"clutch.mu_static"``).

    Raises:
        ParameterError: ``params`` not a :class:`Params`, or ``path`` naming no parameter
            (the message lists the subsystems, or the subsystem's fields).
    """
    name, field = param_path(params, path)
    return getattr(getattr(params, name), field)


def set_param(params: Params, path: str, value) -> Params:
    """A copy of ``params`` with the parameter at ``path`` = ``'subsystem.field'`` replaced
    by ``value`` (in the field's SI unit), everything else shared::

        p = set_param(params, "clutch.mu_static", 0.3)
        dW = jax.grad(lambda mu: sim("sigmoid", set_param(params, "clutch.mu_static", mu)).metrics.friction_work_J)(0.3)

    Only the path is checked, never the value: ``value`` may be a tracer (under ``jax.jit``,
    ``vmap``, ``grad``) or an array (a batch), so its range is not known here. Check a
    concrete result with :func:`validate` (``Simulation``, ``simulate`` and the file readers
    do); a traced one is the caller's to keep in range. A static field (``engine.model``)
    can be set too, with a concrete choice.

    Raises:
        ParameterError: ``params`` not a :class:`Params`, or ``path`` naming no parameter
            (the message lists the subsystems, or the subsystem's fields).
    """
    name, field = param_path(params, path)
    sub = dataclasses.replace(getattr(params, name), **{field: value})
    return dataclasses.replace(params, **{name: sub})


def default_params() -> Params:
    """The built-in default parameter set (the paper's case, reconstructed)."""
    return Params()


# validate's cross-field rule on the disc's shape (and clutchjax.model.validity's traced copy of it)
MAX_THICKNESS_PER_WIDTH = 10


def _unit_suffix(unit: str) -> str:
    """ " [unit]" after a range in a message; nothing for a dimensionless field ("-" there
    read like a truncated sentence)."""
    return "" if unit in ("", "-") else f" {unit}"


def range_text(meta) -> str:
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

    Every numeric field must hold a real number (:func:`is_real_number`: Python or NumPy
    ints and floats, 0-d NumPy arrays; not strings, not bools) or a concrete array of them
    (a batch: every element is checked); a table holds a tuple (or array) of numbers. Every
    value must be finite and inside its range, and a count (``clutch.n_pairs``) a whole
    number. Tracers are skipped (validate before transforming). Returns ``params``
    unchanged.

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
            label = f"{name}.{f.name}"
            if meta.get("static"):
                if not isinstance(value, str) or value not in meta["choices"]:
                    raise ParameterError(f"{label} = {short_repr(value)} is not valid; choose one of {', '.join(meta['choices'])}")
                continue
            table = bool(meta.get("table"))
            try:
                arr = _numbers(value, sequence=table)
            except TypeError:
                raise ParameterError(_not_a_number(label, value, meta, what="a tuple of numbers" if table else "a number")) from None
            if arr is None:
                continue
            if table and (arr.ndim < 1 or arr.shape[-1] < 2):
                raise ParameterError(f"{label} must list at least 2 values, got {short_repr(value)}")
            _check_elements(label, arr, meta, whole=meta.get("whole", False))
            if table and meta["increasing"] and np.any(np.diff(arr, axis=-1) <= 0):
                shown = [float(v) for v in np.ravel(arr)]
                raise ParameterError(f"{label} = {shown} must be strictly increasing; valid range {range_text(meta)}{_unit_suffix(meta['unit'])} each")
    r1 = _concrete(params.clutch.radius_inner_m)
    r2 = _concrete(params.clutch.radius_outer_m)
    if r1 is not None and r2 is not None and np.any(r2 <= r1):
        # of a batch, the first member that breaks the rule (the largest of each would be a pair that may not)
        a, b = np.broadcast_arrays(np.asarray(r1, float), np.asarray(r2, float))
        i = int(np.argmax(np.ravel(b <= a)))
        where = f" (batch member {i})" if a.ndim else ""
        raise ParameterError(
            f"clutch.radius_outer_m = {np.ravel(b)[i]:g} must be greater than clutch.radius_inner_m = {np.ravel(a)[i]:g}{where} (valid: r2 > r1)"
        )
    th = params.thermal
    temps, factors = _concrete(th.fade_temperatures_C), _concrete(th.fade_factors)
    if temps is not None and factors is not None and temps.shape[-1] != factors.shape[-1]:
        raise ParameterError(f"thermal.fade_factors has {factors.shape[-1]} values but thermal.fade_temperatures_C has {temps.shape[-1]}; they must match")
    h = _concrete(th.thickness_m)
    if h is not None and r1 is not None and r2 is not None and np.any(h > (r2 - r1) * MAX_THICKNESS_PER_WIDTH):
        raise ParameterError(f"thermal.thickness_m = {np.max(h):g} is more than {MAX_THICKNESS_PER_WIDTH} × the friction ring width r2 − r1; not a disc")
    return params


def parameter_ranges() -> dict:
    """The documented range of every parameter, ``{"subsystem.field": {...}}`` with ``kind``
    ("scalar", "table" or "choice"), ``lo``, ``hi``, ``lo_open``, ``hi_open``, ``unit``,
    ``why``, ``whole`` (True for a count, which must be a whole number) (for choices:
    ``choices``). The same ranges :func:`validate` enforces."""
    out = {}
    for name, cls in SUBSYSTEMS.items():
        for f in dataclasses.fields(cls):
            m = f.metadata
            if m.get("static"):
                out[f"{name}.{f.name}"] = {"kind": "choice", "choices": tuple(m["choices"]), "why": m["doc"]}
                continue
            keys = ("lo", "hi", "lo_open", "hi_open", "unit", "why")
            out[f"{name}.{f.name}"] = {"kind": "table" if m.get("table") else "scalar", **{k: m[k] for k in keys}, "whole": bool(m.get("whole"))}
    return out


def parameter_table(params: Params | None = None) -> str:
    """A Markdown table of every parameter: value, unit, valid range, meaning, source."""
    params = params or default_params()
    rows = ["| parameter | value | unit | valid range | why this range | meaning | source |", "|---|---|---|---|---|---|---|"]
    for name in SUBSYSTEMS:
        sub = getattr(params, name)
        for f in dataclasses.fields(sub):
            meta = f.metadata
            value = getattr(sub, f.name)
            rng = " / ".join(meta["choices"]) if meta.get("static") else range_text(meta)
            if meta.get("static"):
                shown = value
            elif meta.get("table"):
                shown = ", ".join(f"{float(v):g}" for v in value)
            else:
                shown = f"{float(value):g}"
            rows.append(f"| `{name}.{f.name}` | {shown} | {meta['unit']} | {rng} | {meta.get('why', '')} | {meta['doc']} | {meta['source']} |")
    return "\n".join(rows)
