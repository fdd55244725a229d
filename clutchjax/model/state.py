"""The state of the clutch between two time steps: what a run starts from and hands on.

A :class:`State` holds everything the next step needs and nothing the metrics need: the
driveline (:class:`DrivelineState`: shaft twists, the four speeds, the governor's integral
and the speed sensor) and the friction disc's temperature field. ``simulate(...,
initial_state=s)`` starts from ``s`` (default: :func:`initial_state`, the steady
pre-engagement state of the paper's runs) and ``Result.final_state`` is the state at t_end,
so a second engagement on a warm disc, or a run continued where another stopped, is one more
call. A state is a pytree (``vmap`` batches it along leading axes).

:func:`clutchjax.io.state_files.save_state` and :func:`~clutchjax.io.state_files.load_state` write and read one as a record
(:mod:`clutchjax.io.store`: atomic, with a format version and a checksum); :func:`check_state`
validates one against a grid before a run, with errors that name the field.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax.numpy as jnp
import numpy as np

from .pytree import pytree_dataclass
from .params import ParameterError, parameter_ranges, rpm_to_rad_s
from .control import ControlState

__all__ = ["DrivelineState", "State", "initial_state", "check_state", "STATE_FORMAT"]

STATE_FORMAT = "clutchjax-state/1"
# Valid disc temperatures in a state [°C]: above 0 °C as the initial temperature (U_T of
# Eq. 19 divides by the mean in °C), and up to twice the initial temperature's bound (a
# disc past its material limit can still be continued, to see it cool).
TEMPERATURE_RANGE_C = (0.0, 1000.0)


@pytree_dataclass
class DrivelineState:
    """The driveline between two steps (paper Eq. 1–2).

    Twists rather than absolute angles are carried: the angles grow to thousands of rad
    while the twists stay small, which keeps their differences exact.

    Attributes:
        input_twist_rad: φ_ec = θ_e − θ_c1, twist of the input shaft [rad].
        output_twist_rad: φ_cv = θ_c2 − θ_v, twist of the output shaft [rad].
        speed_engine_rad_s, speed_driving_rad_s, speed_driven_rad_s, speed_fan_rad_s:
            ω_e, ω_c1, ω_c2, ω_v [rad/s].
        governor_integral_Nm: the governor's integral state x_i [N·m].
        sensor_lag_1_rad_s2, sensor_lag_2_rad_s2: the two lags of the speed sensor fed
            with dω_c2/dt (the jerk is read through them) [rad/s²].
        speed_driven_previous_rad_s: ω_c2 one step earlier, for the raw jerk [rad/s].
    """

    input_twist_rad: Any
    output_twist_rad: Any
    speed_engine_rad_s: Any
    speed_driving_rad_s: Any
    speed_driven_rad_s: Any
    speed_fan_rad_s: Any
    governor_integral_Nm: Any
    sensor_lag_1_rad_s2: Any
    sensor_lag_2_rad_s2: Any
    speed_driven_previous_rad_s: Any


@pytree_dataclass
class State:
    """The whole model between two steps.

    Attributes:
        driveline: :class:`DrivelineState`.
        field_C: (n_radial, n_axial) temperatures of the friction disc [°C] (node (j, k) at
            r_j, z_k of :func:`clutchjax.model.thermal.make_grid`), or None for a driveline-only run.
        wear_depth_m: (n_radial,) depth worn on each friction face at the radial nodes [m]
            (:mod:`clutchjax.model.wear`), or None when wear is not tracked. A run adds the wear of
            its friction work to it.
        control: the controller's and the actuator's state
            (:class:`~clutchjax.model.control.ControlState`: plate pressure, slip sensor, PI
            integral) of a run driven by a controller, else None.
    """

    driveline: DrivelineState
    field_C: Any = None
    wear_depth_m: Any = None
    control: Any = None


def initial_state(params, config=None, dtype=None, *, wear: bool = False) -> State:
    """The steady pre-engagement state of the paper's runs: engine and driving discs at the
    set speed, the input shaft pre-twisted to carry the driving discs' drag, the governor's
    integral holding the drag, driven discs and fan at rest, the disc at the uniform T0
    (``config.thermal``; no field without a config or with the field off). ``wear=True``
    also starts a wear profile of zeros on the ``config.n_radial`` radii (new faces)."""
    e, s, c = params.engine, params.shafts, params.clutch
    w_in = rpm_to_rad_s(e.speed_rpm)
    zero = 0.0 * w_in
    values = (
        c.damping_driving_Nms_rad * w_in / s.input_stiffness_Nm_rad,
        zero,
        w_in,
        w_in,
        zero,
        zero,
        (e.damping_Nms_rad + c.damping_driving_Nms_rad) * w_in,
        zero,
        zero,
        zero,
    )
    # One strong dtype (the parameters', float64 for Python floats under x64): a state made
    # here and one a run returns then share a compiled program (a weak-typed leaf is another
    # cache key: the first phase of a cycle compiled its engagement twice).
    dtype = jnp.result_type(*values) if dtype is None else dtype
    cast = lambda x: jnp.asarray(x).astype(dtype)  # noqa: E731
    driveline = DrivelineState(*(cast(v) for v in values))
    field = None
    if config is not None and config.thermal:
        t0 = cast(params.thermal.initial_temperature_C)
        field = jnp.full((config.n_radial, config.n_axial), t0, t0.dtype)
    worn = None
    if wear:
        if config is None:
            raise ParameterError("initial_state(..., wear=True) needs a config: the wear profile lives on its n_radial radii")
        worn = jnp.zeros((config.n_radial,), driveline.speed_engine_rad_s.dtype)
    return State(driveline, field, worn)


def check_state(state, config, name: str = "initial_state") -> None:
    """Raise :class:`ParameterError` unless ``state`` fits a run of ``config``: a
    :class:`State` of finite scalars (speeds, twists, sensor states), with a field of shape
    (n_radial, n_axial) of finite temperatures in (0, 1000] °C when ``config.thermal`` and no
    field without it. Traced values are not checked (validate before transforming)."""
    if not isinstance(state, State) or not isinstance(state.driveline, DrivelineState):
        raise ParameterError(f"{name} must be a clutchjax.State (from clutchjax.initial_state, Result.final_state or load_state), got {type(state).__name__}")
    for f in dataclasses.fields(DrivelineState):
        value = _concrete(getattr(state.driveline, f.name))
        if value is None:
            return
        if value.shape != ():
            raise ParameterError(f"{name}.driveline.{f.name} must be a scalar, got shape {value.shape}")
        if not np.isfinite(value):
            raise ParameterError(f"{name}.driveline.{f.name} = {float(value)!r} must be a finite number")
        limit, unit, why = _state_limit(f.name)
        if abs(float(value)) > limit:
            raise ParameterError(f"{name}.driveline.{f.name} = {float(value):.6g} {unit} is outside the valid range [-{limit:.6g}, {limit:.6g}] {unit} ({why})")
    _check_field(state.field_C, config, name)
    _check_wear(state.wear_depth_m, config, name)
    _check_control(state.control, name)


def _state_limit(field: str) -> tuple[float, str, str]:
    """The largest magnitude a driveline state field may start from, its unit and why: far
    beyond what an engagement reaches, so that only values no run could produce are refused
    (a start at 1e300 rad/s had run to non-finite values after compiling)."""
    if field.startswith("speed_"):
        return 2.0 * float(rpm_to_rad_s(parameter_ranges()["engine.speed_rpm"]["hi"])), "rad/s", "twice the largest engine.speed_rpm"
    if field.endswith("_twist_rad"):
        return 2.0 * np.pi, "rad", "a shaft wound a whole turn"
    if field == "governor_integral_Nm":
        return 1e7, "N·m", "far beyond any engine torque limit"
    return 1e9, "rad/s²", "a sensor state beyond any shaft's acceleration"


def _check_control(cs, name):
    if cs is None:
        return

    if not isinstance(cs, ControlState):
        raise ParameterError(f"{name}.control must be a clutchjax ControlState (from Result.final_state) or None, got {type(cs).__name__}")
    for f in dataclasses.fields(ControlState):
        value = _concrete(getattr(cs, f.name))
        if value is None:
            return
        if value.shape != () or not np.isfinite(value):
            raise ParameterError(f"{name}.control.{f.name} = {value!r} must be a finite scalar")


def _check_wear(wear, config, name):
    if wear is None:
        return
    value = _concrete(wear)
    if value is None:
        return
    if value.shape != (config.n_radial,):
        raise ParameterError(f"{name}.wear_depth_m has shape {value.shape}; valid: ({config.n_radial},), one depth per radial node (config.n_radial)")
    bad = ~np.isfinite(value) | (value < 0) | (value > 1.0)
    if bad.any():
        j = int(np.argmax(bad))
        raise ParameterError(f"{name}.wear_depth_m[{j}] = {float(value[j])!r} m is out of range; valid: [0, 1] m (finite)")


def _check_field(field, config, name):
    if not config.thermal:
        if field is not None:
            raise ParameterError(f"{name}.field_C is a temperature field but config.thermal is False; valid: field_C = None (or config.thermal = True)")
        return
    if field is None:
        raise ParameterError(f"{name}.field_C is None but config.thermal is True; valid: a ({config.n_radial}, {config.n_axial}) field in °C")
    value = _concrete(field)
    if value is None:
        return
    shape = (config.n_radial, config.n_axial)
    if value.shape != shape:
        raise ParameterError(f"{name}.field_C has shape {value.shape}; valid: {shape}, the grid of config.n_radial × config.n_axial")
    lo, hi = TEMPERATURE_RANGE_C
    bad = ~np.isfinite(value) | (value <= lo) | (value > hi)
    if bad.any():
        j, k = np.argwhere(bad)[0]
        raise ParameterError(f"{name}.field_C[{j}, {k}] = {float(value[j, k])!r} °C is out of range; valid: ({lo:g}, {hi:g}] °C (finite)")


def _concrete(x):
    """``x`` as a NumPy array, or None when it is traced (inside a transform)."""
    try:
        return np.asarray(x, dtype=float)
    except Exception:  # noqa: BLE001 - jax raises TracerArrayConversionError, a TypeError subclass, or ConcretizationTypeError
        return None
