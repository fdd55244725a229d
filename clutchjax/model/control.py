"""Engagement control: the actuator between the commanded and the plate pressure, and the
controllers that command it.

A *controller* is a pytree that ``simulate``/``Simulation`` accept in place of a pressure
profile. Each driveline step it computes a pressure *command* u [Pa] from the time and the
measured slip; the :class:`Actuator` turns the command into the pressure the plates see; the
driveline step (paper Eq. 1–5) runs with that pressure. Its state (:class:`ControlState`:
the plate pressure, the slip sensor's two lags, the PI integral) is ``State.control``.

- :class:`OpenLoop`: u(t) = a pressure profile (today's families), through the actuator.
- :class:`SlipPI`: u = feedforward profile + k_p·e + ∫k_i·e dt with e = s_meas − s_ref(t),
  the measured slip less a slip reference that falls from the input speed to zero at the
  target lock-up time (a Bernstein curve in normalised time); the integral is clamped so
  that u stays in [0, P_max]; while u saturates the integral may only move back towards
  that range (anti-windup by conditional integration).

The measured slip is the slip ω_c1 − ω_c2 through the speed sensor the jerk is read with,
H(s) = 1/(τs + 1)² with τ = ``config.jerk_filter_s``.

Actuator (per step of dt): a first-order lag of time constant τ_a, advanced exactly for a
command held over the step, p_lag = u + (p − u)·exp(−dt/τ_a); then a smooth rate limit
R: the change p_lag − p becomes R·dt·tanh((p_lag − p)/(R·dt)). The plates see the result
over the step. With τ_a = 0 and R = ∞ the plates see the command itself, bit for bit: an
``OpenLoop(profile, Actuator(0, inf))`` run is the plain ``profile`` run.

Every value here is a differentiable leaf (gains, reference coefficients, lock-up time,
actuator constants); nothing branches on them inside a run.
"""

from __future__ import annotations

import math
from typing import Any

import jax.numpy as jnp
import numpy as np

from .pytree import pytree_dataclass
from .params import ParameterError, check_number, rpm_to_rad_s
from .pressure import bernstein_basis, as_profile, pressure_Pa

__all__ = [
    "Actuator",
    "ControlState",
    "OpenLoop",
    "SlipPI",
    "CONTROLLERS",
    "ACTUATOR_TIME_CONSTANT_S",
    "ACTUATOR_RATE_LIMIT_PA_S",
    "CONTROLLER_FORMAT",
    "is_controller",
    "initial_control",
    "command",
    "sense",
    "slip_reference_rad_s",
    "check_controller",
]

# Engineering estimates for a hydraulic clutch piston fed by a proportional valve: the
# pressure at the plates follows a step of the command with a time constant of a few tens of
# ms (the piston's fill volume through the valve's orifice; wet-clutch actuators of vehicle
# transmissions are quoted at 20-50 ms), and the valve's flow caps the pressure rate so
# that P_max = 1 MPa takes no less than 0.1 s from zero.
ACTUATOR_TIME_CONSTANT_S = 0.03
ACTUATOR_RATE_LIMIT_PA_S = 1.0e7
CONTROLLER_FORMAT = "clutchjax-controller/1"

# Valid ranges, checked at the boundary (check_controller): (lo, hi, lo_open).
TIME_CONSTANT_RANGE_S = (0.0, 1.0)
RATE_LIMIT_RANGE_PA_S = (1e3, math.inf)
GAIN_RANGE_PA_S_RAD = (0.0, 1e6)
INTEGRAL_GAIN_RANGE_PA_RAD = (0.0, 1e8)
LOCKUP_TIME_RANGE_S = (0.01, 3600.0)


@pytree_dataclass
class Actuator:
    """The pressure actuator: first-order lag and smooth rate limit (module docstring).

    Attributes:
        time_constant_s: τ_a [s], in [0, 1] (0: no lag). Default
            :data:`ACTUATOR_TIME_CONSTANT_S` (engineering estimate).
        rate_limit_Pa_s: R [Pa/s], in [1e3, ∞] (∞: none). Default
            :data:`ACTUATOR_RATE_LIMIT_PA_S` (engineering estimate).
    """

    time_constant_s: Any = ACTUATOR_TIME_CONSTANT_S
    rate_limit_Pa_s: Any = ACTUATOR_RATE_LIMIT_PA_S

    @classmethod
    def ideal(cls) -> Actuator:
        """No lag and no rate limit: the plates see the command."""
        return cls(0.0, math.inf)

    def advance(self, pressure_Pa, command_Pa, dt_s):
        """The plate pressure [Pa] after one step of ``dt_s`` [s] from ``pressure_Pa`` with
        the command ``command_Pa`` held over the step."""
        tau = jnp.asarray(self.time_constant_s)
        lagged = tau > 0
        # double where: exp(-dt/0) is fine forward but its derivative is 0·inf
        decay = jnp.where(lagged, jnp.exp(-dt_s / jnp.where(lagged, tau, 1.0)), 0.0)
        p_lag = command_Pa + (pressure_Pa - command_Pa) * decay
        rate = jnp.asarray(self.rate_limit_Pa_s)
        limited = jnp.isfinite(rate)
        band = jnp.where(limited, rate, 1.0) * dt_s
        p_rate = pressure_Pa + band * jnp.tanh((p_lag - pressure_Pa) / band)
        return jnp.where(limited, p_rate, p_lag)


@pytree_dataclass
class ControlState:
    """The controller's and the actuator's state between two steps.

    Attributes:
        pressure_Pa: the plate pressure, the actuator's output [Pa].
        slip_lag_1_rad_s, slip_lag_2_rad_s: the slip sensor's two lags (the second is the
            measured slip) [rad/s].
        integral_Pa: the PI integral ∫k_i·e dt [Pa] (0 for open loop).
    """

    pressure_Pa: Any
    slip_lag_1_rad_s: Any
    slip_lag_2_rad_s: Any
    integral_Pa: Any


@pytree_dataclass
class OpenLoop:
    """Open-loop control: the command is ``profile`` (any pressure profile pytree of
    :mod:`clutchjax.model.pressure`), through ``actuator``."""

    profile: Any
    actuator: Any = Actuator()

    name = "open-loop"

    def feedforward_Pa(self, t_s, p_max):
        return pressure_Pa(self.profile, t_s, p_max)

    def max_rate_Pa_s(self, p_max, xp=jnp):
        """The profile's bound on dP/dt [Pa/s] where it has one (else 0)."""
        return self.profile.max_rate_Pa_s(p_max, xp) if hasattr(self.profile, "max_rate_Pa_s") else 0.0 * p_max


@pytree_dataclass
class SlipPI:
    """Slip-feedback PI control with feedforward (module docstring).

    Attributes:
        feedforward: pressure profile pytree, the command without feedback.
        gain_Pa_s_rad: k_p [Pa per rad/s of slip error], in [0, 1e6].
        integral_gain_Pa_rad: k_i [Pa per rad of integrated slip error], in [0, 1e8].
        reference: interior control values r_1 … r_{m−1} of the slip reference, fractions
            of the input speed in [0, 1] (clipped): s_ref(t) = ω_in·Σ_k r_k·b_k,m(σ) with
            r_0 = 1 and r_m = 0, σ = (t/t_lock − f)/(1 − f) clipped to [0, 1]: the reference
            holds the input speed until f·t_lock, falls to 0 at t_lock and stays there.
        lockup_time_s: t_lock, the reference's lock-up time [s], in [0.01, 3600].
        actuator: :class:`Actuator`.
        reference_start: f, the fraction of t_lock the reference holds the input speed, in
            [0, 0.95] (default 0: it falls from t = 0). A late start lets the fan stay slow
            while the clutch fills and then accelerate it quickly, which costs less friction
            work than a slow, even acceleration.
    """

    feedforward: Any
    gain_Pa_s_rad: Any
    integral_gain_Pa_rad: Any
    reference: Any
    lockup_time_s: Any
    actuator: Any = Actuator()
    reference_start: Any = 0.0

    name = "slip-pi"

    def feedforward_Pa(self, t_s, p_max):
        return pressure_Pa(self.feedforward, t_s, p_max)


CONTROLLERS = {"open-loop": OpenLoop, "slip-pi": SlipPI}


def is_controller(obj) -> bool:
    """Whether ``obj`` is a controller (rather than a bare pressure profile)."""
    return isinstance(obj, (OpenLoop, SlipPI))


def slip_reference_rad_s(controller: SlipPI, params, t_s):
    """The slip reference s_ref(t) [rad/s] of a :class:`SlipPI` (0 after t_lock)."""
    r = jnp.clip(jnp.asarray(controller.reference), 0.0, 1.0)
    dtype = jnp.result_type(r, jnp.asarray(t_s))
    controls = jnp.concatenate([jnp.ones((1,), dtype), r.astype(dtype), jnp.zeros((1,), dtype)])
    f = jnp.clip(controller.reference_start, 0.0, 0.95)
    s = jnp.clip((jnp.asarray(t_s) / controller.lockup_time_s - f) / (1.0 - f), 0.0, 1.0)[..., None]
    return rpm_to_rad_s(params.engine.speed_rpm) * jnp.sum(bernstein_basis(s, controls.shape[-1] - 1, jnp) * controls, axis=-1)


def _command(controller, cs: ControlState, params, t_s, dt_s):
    """The command u [Pa] over the step from ``t_s`` and the next integral [Pa]."""
    p_max = params.clutch.pressure_max_Pa
    ff = controller.feedforward_Pa(t_s + 0.5 * dt_s, p_max)
    if isinstance(controller, OpenLoop):
        return ff, cs.integral_Pa
    error = cs.slip_lag_2_rad_s - slip_reference_rad_s(controller, params, t_s)
    proportional = ff + controller.gain_Pa_s_rad * error
    u = jnp.clip(proportional + cs.integral_Pa, 0.0, p_max)
    # clamping anti-windup (conditional integration): the integral may move towards the range
    # in which u is unsaturated, [-proportional, p_max - proportional], never away from it;
    # it is never pushed (a saturating P term leaves it where it was)
    i = cs.integral_Pa
    integral = jnp.clip(i + dt_s * controller.integral_gain_Pa_rad * error, jnp.minimum(i, -proportional), jnp.maximum(i, p_max - proportional))
    return u, integral


def initial_control(controller, params, driveline, dtype) -> ControlState:
    """The control state at the start of a run: the slip sensor settled on the initial
    slip, no integral, and the plates at the command of t = 0 (the actuator at rest at its
    steady state, like every other state of the steady pre-engagement start)."""
    slip = jnp.asarray(driveline.speed_driving_rad_s - driveline.speed_driven_rad_s).astype(dtype)
    zero = jnp.zeros((), dtype)
    cs = ControlState(zero, slip, slip, zero)
    u, _ = _command(controller, cs, params, zero, zero)
    return ControlState(jnp.asarray(u).astype(dtype), slip, slip, zero)


def command(controller, cs: ControlState, params, t_s, dt_s):
    """One step's plate pressure [Pa] (the actuator driven by the controller's command over
    the step from ``t_s`` [s]) and the control state with its new pressure and integral."""
    u, integral = _command(controller, cs, params, t_s, dt_s)
    p = controller.actuator.advance(cs.pressure_Pa, u, dt_s)
    return p, ControlState(p, cs.slip_lag_1_rad_s, cs.slip_lag_2_rad_s, integral)


def sense(cs: ControlState, driveline, dt_s, tau_s) -> ControlState:
    """The slip sensor advanced over one step with the end-of-step slip held (zero-order
    hold, exact for H(s) = 1/(τs + 1)²)."""
    slip = driveline.speed_driving_rad_s - driveline.speed_driven_rad_s
    decay = jnp.exp(-dt_s / tau_s)
    s1, s2 = cs.slip_lag_1_rad_s, cs.slip_lag_2_rad_s
    s1_new = slip + (s1 - slip) * decay
    s2_new = slip + ((s2 - slip) + (s1 - slip) * (dt_s / tau_s)) * decay
    return ControlState(cs.pressure_Pa, s1_new, s2_new, cs.integral_Pa)


def _concrete(x):
    try:
        return np.asarray(x, dtype=float)
    except Exception:  # noqa: BLE001 - traced
        return None


def _check(label, value, lo, hi, unit, *, shape=()):
    v = _concrete(value)
    if v is None:
        return
    if v.shape != shape:
        raise ParameterError(f"{label} must have shape {shape}, got {v.shape}")
    for x in np.ravel(v):
        if math.isinf(hi) and x == math.inf:
            continue  # "none" (the valid range ends at infinity, closed)
        check_number(label, float(x), lo, hi, unit, scalar=True)


def check_controller(controller, name: str = "controller") -> None:
    """Raise :class:`ParameterError` (naming the field, its value and the valid range)
    unless ``controller`` is a valid :class:`OpenLoop` or :class:`SlipPI` (traced values
    are not checked)."""

    if not is_controller(controller):
        raise ParameterError(f"{name} must be a clutchjax OpenLoop or SlipPI, got {type(controller).__name__}")
    act = controller.actuator
    if not isinstance(act, Actuator):
        raise ParameterError(f"{name}.actuator must be a clutchjax Actuator, got {type(act).__name__}")
    _check(f"{name}.actuator.time_constant_s", act.time_constant_s, *TIME_CONSTANT_RANGE_S, "s")
    _check(f"{name}.actuator.rate_limit_Pa_s", act.rate_limit_Pa_s, *RATE_LIMIT_RANGE_PA_S, "Pa/s")
    as_profile(controller.profile if isinstance(controller, OpenLoop) else controller.feedforward)
    if isinstance(controller, SlipPI):
        _check(f"{name}.gain_Pa_s_rad", controller.gain_Pa_s_rad, *GAIN_RANGE_PA_S_RAD, "Pa·s/rad")
        _check(f"{name}.integral_gain_Pa_rad", controller.integral_gain_Pa_rad, *INTEGRAL_GAIN_RANGE_PA_RAD, "Pa/rad")
        _check(f"{name}.lockup_time_s", controller.lockup_time_s, *LOCKUP_TIME_RANGE_S, "s")
        _check(f"{name}.reference_start", controller.reference_start, 0.0, 0.95, "")
        r = _concrete(controller.reference)
        if r is not None:
            if r.ndim != 1 or not 1 <= r.shape[0] <= 64:
                raise ParameterError(f"{name}.reference must be 1 to 64 control values, got shape {r.shape}")
            _check(f"{name}.reference", r, 0.0, 1.0, "", shape=r.shape)
