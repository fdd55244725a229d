"""The 4-DOF driveline (paper Eq. 1, 2) as one pure time step with a smoothed lock-up.

The state is a :class:`~clutchjax.model.state.DrivelineState` (shaft twists, the four speeds,
the governor's integral, the speed sensor); :func:`step` advances it by one step and returns
what happened during the step (:class:`StepOutputs`: torques, powers, jerk, slips), from
which :mod:`clutchjax.model.metrics` keeps its running tallies. :func:`natural_periods_s` and
:func:`check_step` say whether a time step resolves the shafts.

Scheme: semi-implicit (symplectic) Euler, with the clutch friction treated as a
velocity-level stick constraint (Moreau-type time stepping). Each step computes the
friction torque ``T_stick`` that would make the slip exactly zero at the end of the step
and clips it smoothly to the sliding torque ±T_c (:func:`~clutchjax.model.friction.smooth_clip`).
While slipping, ``|T_stick| ≫ T_c`` and the friction is the sliding torque of Eq. 3–5
with the sign of the slip; at lock-up the step that would overshoot zero slip applies
exactly the torque that stops it, and while locked ``T_f`` is the constraint torque of the
3-DOF model (Eq. 2). There is no chattering (no sign switching of a stiff regularised
law), the step size is not limited by the friction, and everything is differentiable.
As the corner width ε → 0 the step is the hard switch of Eq. 5.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from typing import Any

import jax.numpy as jnp
import numpy as np

from .pytree import pytree_dataclass
from .config import SimConfig
from .engine import governor_torque_Nm, torque_limit_Nm
from .fan import fan_load_Nm
from .friction import sliding_torque_Nm, smooth_clip
from .params import ParameterError, Params, short_repr, check_number, is_real_number, rpm_to_rad_s
from .state import DrivelineState

__all__ = [
    "StepOutputs",
    "step",
    "shaft_torques_Nm",
    "kinetic_energy_J",
    "spring_energy_J",
    "natural_periods_s",
    "check_step",
    "StepWarning",
    "CoastOutputs",
    "open_clutch",
    "coast_step",
]

# Absolute part of the smooth-clip corner width [N·m]: keeps sqrt differentiable when the
# sliding torque is exactly zero (P = 0).
_WIDTH_FLOOR_NM = 1e-6


class StepWarning(UserWarning):
    """The time step resolves the shortest shaft mode only coarsely."""


@pytree_dataclass
class StepOutputs:
    """What happened during one driveline step (the inputs of the running metrics).

    Attributes:
        pressure_Pa: engagement pressure over the step [Pa].
        friction_torque_Nm: T_f on the driven discs [N·m]; engine_torque_Nm: T_e [N·m].
        jerk_rad_s3: d²ω_c2/dt² through the speed sensor at the end of the step [rad/s³];
            raw_jerk_rad_s3: the step-wise second difference of ω_c2 [rad/s³].
        friction_power_W, engine_power_W, damping_power_W, load_power_W: mean powers over
            the step (midpoint speeds) [W].
        slip_rad_s, slip_end_rad_s: ω_c1 − ω_c2 at the start and the end of the step;
            slip_sliding_rad_s: the end slip had the clutch kept sliding at full torque.
        speed_driven_rad_s, speed_driven_end_rad_s: ω_c2 at the start and the end [rad/s].
    """

    pressure_Pa: Any
    friction_torque_Nm: Any
    engine_torque_Nm: Any
    jerk_rad_s3: Any
    raw_jerk_rad_s3: Any
    friction_power_W: Any
    engine_power_W: Any
    damping_power_W: Any
    load_power_W: Any
    slip_rad_s: Any
    slip_end_rad_s: Any
    slip_sliding_rad_s: Any
    speed_driven_rad_s: Any
    speed_driven_end_rad_s: Any


def shaft_torques_Nm(params, y: DrivelineState):
    """Torques in the input and the output shaft, T_ec and T_cv [N·m] (spring + damper)."""
    s = params.shafts
    t_ec = s.input_stiffness_Nm_rad * y.input_twist_rad + s.input_damping_Nms_rad * (y.speed_engine_rad_s - y.speed_driving_rad_s)
    t_cv = s.output_stiffness_Nm_rad * y.output_twist_rad + s.output_damping_Nms_rad * (y.speed_driven_rad_s - y.speed_fan_rad_s)
    return t_ec, t_cv


def _engine(params, y, t_ec, dt):
    """Engine torque [N·m], acceleration [rad/s²] and the governor's next integral state."""
    e = params.engine
    w_e = y.speed_engine_rad_s
    d_e = e.damping_Nms_rad * w_e
    if e.model == "ideal":
        # Ideal speed source: the engine supplies whatever holds ω_e constant.
        return t_ec + d_e, 0.0 * w_e, y.governor_integral_Nm
    t_e = governor_torque_Nm(e, w_e, y.governor_integral_Nm)
    # Anti-windup: the integral state never leaves the engine's torque range.
    x_gov = jnp.clip(y.governor_integral_Nm + dt * e.governor_ki_Nm_rad * (rpm_to_rad_s(e.speed_rpm) - w_e), 0.0, torque_limit_Nm(e, w_e))
    return t_e, (t_e - t_ec - d_e) / e.inertia_kg_m2, x_gov


def _sensor(y, w_2_new, dt, tau):
    """Jerk through the speed sensor H(s) = 1/(τs + 1)²: J = d²(Hω_c2)/dt² = d(H a)/dt.
    Returns the two lag states and the jerk [rad/s³]."""
    # The scheme's acceleration a is constant over the step, so the two lags fed with a are
    # advanced exactly (zero-order hold): no O(dt/τ) filter error.
    decay = jnp.exp(-dt / tau)
    accel = (w_2_new - y.speed_driven_rad_s) / dt
    j1, j2 = y.sensor_lag_1_rad_s2, y.sensor_lag_2_rad_s2
    j1_new = accel + (j1 - accel) * decay
    j2_new = accel + ((j2 - accel) + (j1 - accel) * (dt / tau)) * decay
    return j1_new, j2_new, (j1_new - j2_new) / tau


def step(params, config, y: DrivelineState, pressure_Pa, mu_scale=1.0):
    """Advance the driveline by ``config.dt_s`` (paper Eq. 1–5, lock-up as a stick
    constraint; see the module docstring).

    Args:
        params: :class:`~clutchjax.model.params.Params`.
        config: static :class:`~clutchjax.model.config.SimConfig`.
        y: the :class:`~clutchjax.model.state.DrivelineState` at the start of the step.
        pressure_Pa: engagement pressure over this step [Pa] (already clipped).
        mu_scale: factor on the friction coefficient (the μ(T) fade of the two-way
            thermal coupling; 1 otherwise).

    Returns:
        ``(y_new, outputs)``: the state at the end of the step and its :class:`StepOutputs`.
    """
    s, c, f = params.shafts, params.clutch, params.fan
    dt = config.dt_s
    w_e, w_1, w_2, w_v = y.speed_engine_rad_s, y.speed_driving_rad_s, y.speed_driven_rad_s, y.speed_fan_rad_s
    t_ec, t_cv = shaft_torques_Nm(params, y)
    t_v = fan_load_Nm(f, w_v)
    d_e, d_1, d_2, d_v = params.engine.damping_Nms_rad * w_e, c.damping_driving_Nms_rad * w_1, c.damping_driven_Nms_rad * w_2, f.damping_Nms_rad * w_v
    t_e, a_e, x_gov = _engine(params, y, t_ec, dt)

    # Accelerations without friction, then the friction torque as a stick constraint.
    a_1 = (t_ec - d_1) / c.inertia_driving_kg_m2
    a_2 = (-t_cv - d_2) / c.inertia_driven_kg_m2
    a_v = (t_cv - d_v - t_v) / f.inertia_kg_m2
    inv_sum = 1.0 / c.inertia_driving_kg_m2 + 1.0 / c.inertia_driven_kg_m2
    slip = w_1 - w_2
    slip_free = slip + dt * (a_1 - a_2)
    t_stick = slip_free / (dt * inv_sum)
    t_cap = mu_scale * sliding_torque_Nm(c, pressure_Pa, slip)
    t_f = smooth_clip(t_stick, t_cap, config.lockup_smoothing * t_cap + _WIDTH_FLOOR_NM)

    w_e_n = w_e + dt * a_e
    w_1_n = w_1 + dt * (a_1 - t_f / c.inertia_driving_kg_m2)
    w_2_n = w_2 + dt * (a_2 + t_f / c.inertia_driven_kg_m2)
    w_v_n = w_v + dt * a_v
    j1, j2, jerk = _sensor(y, w_2_n, dt, config.jerk_filter_s)
    y_new = DrivelineState(
        input_twist_rad=y.input_twist_rad + dt * (w_e_n - w_1_n),
        output_twist_rad=y.output_twist_rad + dt * (w_2_n - w_v_n),
        speed_engine_rad_s=w_e_n,
        speed_driving_rad_s=w_1_n,
        speed_driven_rad_s=w_2_n,
        speed_fan_rad_s=w_v_n,
        governor_integral_Nm=x_gov,
        sensor_lag_1_rad_s2=j1,
        sensor_lag_2_rad_s2=j2,
        speed_driven_previous_rad_s=w_2,
    )

    # Work terms with midpoint speeds: with this scheme ΔKE = Σ torque·ω_mid·dt exactly.
    m_e, m_1, m_2, m_v = 0.5 * (w_e + w_e_n), 0.5 * (w_1 + w_1_n), 0.5 * (w_2 + w_2_n), 0.5 * (w_v + w_v_n)
    damping_power = (
        d_e * m_e
        + d_1 * m_1
        + d_2 * m_2
        + d_v * m_v
        + s.input_damping_Nms_rad * (w_e - w_1) * (m_e - m_1)
        + s.output_damping_Nms_rad * (w_2 - w_v) * (m_2 - m_v)
    )
    outputs = StepOutputs(
        pressure_Pa=pressure_Pa,
        friction_torque_Nm=t_f,
        engine_torque_Nm=t_e,
        jerk_rad_s3=jerk,
        raw_jerk_rad_s3=(w_2_n - 2.0 * w_2 + y.speed_driven_previous_rad_s) / dt**2,
        friction_power_W=t_f * (m_1 - m_2),
        engine_power_W=t_e * m_e,
        damping_power_W=damping_power,
        load_power_W=t_v * m_v,
        slip_rad_s=slip,
        slip_end_rad_s=w_1_n - w_2_n,
        slip_sliding_rad_s=slip_free - dt * inv_sum * t_cap * jnp.sign(slip),
        speed_driven_rad_s=w_2,
        speed_driven_end_rad_s=w_2_n,
    )
    return y_new, outputs


def kinetic_energy_J(params, y: DrivelineState):
    """Kinetic energy of the four inertias [J] (the ideal engine's counts as zero)."""
    e, c, f = params.engine, params.clutch, params.fan
    ie = e.inertia_kg_m2 if e.model == "governed" else 0.0 * e.inertia_kg_m2
    inertia = jnp.stack([ie, c.inertia_driving_kg_m2, c.inertia_driven_kg_m2, f.inertia_kg_m2])
    w = jnp.stack([y.speed_engine_rad_s, y.speed_driving_rad_s, y.speed_driven_rad_s, y.speed_fan_rad_s], axis=-1)
    return 0.5 * jnp.sum(inertia * w**2, axis=-1)


def spring_energy_J(params, y: DrivelineState):
    """Elastic energy in the two shafts [J]."""
    s = params.shafts
    return 0.5 * (s.input_stiffness_Nm_rad * y.input_twist_rad**2 + s.output_stiffness_Nm_rad * y.output_twist_rad**2)


def natural_periods_s(params: Params) -> dict:
    """Undamped natural periods [s] of the slipping (4-DOF, Eq. 1) and locked (3-DOF,
    Eq. 2) driveline, from the eigenvalues of M⁻¹K (rigid-body modes excluded). With the
    ideal speed source the engine is fixed. Returns ``{"slipping": [...], "locked": [...]}``,
    shortest first."""
    e, s, c, f = params.engine, params.shafts, params.clutch, params.fan
    kec, kcv = float(s.input_stiffness_Nm_rad), float(s.output_stiffness_Nm_rad)
    ie, i1, i2, iv = (float(x) for x in (e.inertia_kg_m2, c.inertia_driving_kg_m2, c.inertia_driven_kg_m2, f.inertia_kg_m2))
    ideal = e.model == "ideal"

    def periods(inertias, springs):
        n = len(inertias)
        k = np.zeros((n, n))
        for a, b, kk in springs:
            for i, j, sgn in ((a, a, 1), (b, b, 1), (a, b, -1), (b, a, -1)):
                if i is not None and j is not None:
                    k[i, j] += sgn * kk
        lam = np.linalg.eigvals(np.diag(1.0 / np.asarray(inertias)) @ k).real
        lam = np.sort(lam[lam > 1e-9 * max(lam.max(), 1e-30)])[::-1]
        return [2 * math.pi / math.sqrt(x) for x in lam]

    if ideal:  # engine held: its node is ground (None)
        slipping = periods([i1, i2, iv], [(None, 0, kec), (1, 2, kcv)])
        locked = periods([i1 + i2, iv], [(None, 0, kec), (0, 1, kcv)])
    else:
        slipping = periods([ie, i1, i2, iv], [(0, 1, kec), (2, 3, kcv)])
        locked = periods([ie, i1 + i2, iv], [(0, 1, kec), (1, 2, kcv)])
    return {"slipping": slipping, "locked": locked}


def _check_damping(params, dt):
    """The explicit dampers (and the governor's proportional gain) are stable while
    dt·c/I < 2 and free of step-to-step oscillation below 1; we require < 1."""
    e, s, c, f = params.engine, params.shafts, params.clutch, params.fan
    ie, i1, i2, iv = (float(x) for x in (e.inertia_kg_m2, c.inertia_driving_kg_m2, c.inertia_driven_kg_m2, f.inertia_kg_m2))
    terms = [
        ("clutch.damping_driving_Nms_rad", float(c.damping_driving_Nms_rad), 1 / i1),
        ("clutch.damping_driven_Nms_rad", float(c.damping_driven_Nms_rad), 1 / i2),
        ("fan.damping_Nms_rad", float(f.damping_Nms_rad), 1 / iv),
        ("shafts.output_damping_Nms_rad", float(s.output_damping_Nms_rad), 1 / i2 + 1 / iv),
    ]
    if e.model == "governed":
        terms += [
            ("engine.damping_Nms_rad", float(e.damping_Nms_rad), 1 / ie),
            ("engine.governor_kp_Nms_rad", float(e.governor_kp_Nms_rad), 1 / ie),
            ("shafts.input_damping_Nms_rad", float(s.input_damping_Nms_rad), 1 / ie + 1 / i1),
        ]
    else:
        terms.append(("shafts.input_damping_Nms_rad", float(s.input_damping_Nms_rad), 1 / i1))
    for name, value, inv_inertia in terms:
        if dt * value * inv_inertia >= 1.0:
            raise ParameterError(
                f"{name} = {value:g} is too large for dt_s = {dt:g} s: the explicit damping needs dt·c/I < 1 "
                f"(here {dt * value * inv_inertia:.3g}); valid: {name} < {1 / (dt * inv_inertia):.4g}"
            )


def check_step(params: Params, config: SimConfig | float) -> float:
    """Check that the time step (``config.dt_s``, or a step in s) resolves the shortest natural period. Returns the number
    of steps per shortest period. Raises :class:`ParameterError` below 10 steps per period
    (the explicit scheme is inaccurate and, below π, unstable), warns below 30.

    ``config`` is a :class:`SimConfig` or a step [s]: a real number in (0, 0.1] s, as
    ``SimConfig.dt_s`` (not a string, a bool, NaN or inf), checked first. With traced or
    batched parameters the periods cannot be computed here and NaN is returned (the caller
    checks each sample, as :func:`clutchjax.run_batch` does)."""
    if isinstance(config, SimConfig):
        dt = config.dt_s
    elif is_real_number(config) or isinstance(config, (bool, np.bool_, str)):
        dt = check_number("dt_s", config, 0.0, 0.1, "s", lo_open=True, scalar=True, what="a finite number")
    else:
        raise ParameterError(f"config = {short_repr(config)} must be a clutchjax.SimConfig or a time step dt_s in (0, 0.1] s, got {type(config).__name__}")
    try:
        p = natural_periods_s(params)
    except (TypeError, ValueError):
        return float("nan")  # traced or batched parameters: checked by the caller
    _check_damping(params, dt)
    shortest = min(p["slipping"] + p["locked"])
    ratio = shortest / dt
    if ratio < 10:
        raise ParameterError(
            f"dt_s = {dt:g} s does not resolve the shortest shaft period {shortest:.3g} s ({ratio:.1f} steps per period); valid: dt_s <= {shortest / 10:.3g} s"
        )
    if ratio < 30:
        warnings.warn(
            f"dt_s = {dt:g} s gives only {ratio:.1f} steps per shortest shaft period ({shortest:.3g} s); use dt_s <= {shortest / 30:.3g} s for accuracy",
            StepWarning,
            stacklevel=3,
        )
    return ratio


# -- The open clutch at large steps (a coast between engagements).


@pytree_dataclass
class CoastOutputs:
    """Mean powers over one coast step [W] (midpoint speeds, as :class:`StepOutputs`):
    ``engine_power_W``, ``damping_power_W`` (the absolute dampers) and ``load_power_W``."""

    engine_power_W: Any
    damping_power_W: Any
    load_power_W: Any


def _quasi_static_twists(params, w_side, a_side, w_fan, a_fan):
    """The shaft twists that carry the open clutch's two rigid motions: the input shaft
    drives the driving discs against their drag, the output shaft drives the fan through the
    driven discs' deceleration (a twist of order 1e-3 rad: the springs hold millijoules)."""
    s, c = params.shafts, params.clutch
    t_ec = c.inertia_driving_kg_m2 * a_side + c.damping_driving_Nms_rad * w_side
    t_cv = -c.inertia_driven_kg_m2 * a_fan - c.damping_driven_Nms_rad * w_fan
    return t_ec / s.input_stiffness_Nm_rad, t_cv / s.output_stiffness_Nm_rad


def _open_accelerations(params, w_side, x_gov, w_fan, dt):
    """The two rigid bodies of the open clutch: engine with driving discs under the
    governor, driven discs with the fan under its load (Eq. 6) and bearing drag."""
    e, c, f = params.engine, params.clutch, params.fan
    drag_side = (e.damping_Nms_rad + c.damping_driving_Nms_rad) * w_side
    if e.model == "ideal":
        t_e, a_side, x_new = drag_side, 0.0 * w_side, x_gov
    else:
        t_e = governor_torque_Nm(e, w_side, x_gov)
        x_new = jnp.clip(x_gov + dt * e.governor_ki_Nm_rad * (rpm_to_rad_s(e.speed_rpm) - w_side), 0.0, torque_limit_Nm(e, w_side))
        a_side = (t_e - drag_side) / (e.inertia_kg_m2 + c.inertia_driving_kg_m2)
    t_v = fan_load_Nm(f, w_fan)
    drag_fan = (c.damping_driven_Nms_rad + f.damping_Nms_rad) * w_fan
    a_fan = -(t_v + drag_fan) / (c.inertia_driven_kg_m2 + f.inertia_kg_m2)
    return t_e, drag_side, a_side, x_new, t_v, drag_fan, a_fan


def open_clutch(params, y: DrivelineState, dt):
    """``y`` with the clutch open and the shaft modes settled: each side moves as one rigid
    body (momentum kept: ω = ΣIω/ΣI), the shafts at their quasi-static twists, the speed
    sensor at the driven side's acceleration. Returns ``(state, energy released [J])``:
    the kinetic and spring energy of the relative motion that the shaft dampers would
    dissipate (the coast books it as damping)."""
    e, c, f = params.engine, params.clutch, params.fan
    i_e = e.inertia_kg_m2 if e.model == "governed" else 0.0 * e.inertia_kg_m2
    if e.model == "ideal":
        w_side = y.speed_engine_rad_s  # the ideal source holds its speed; the driving discs follow it
    else:
        w_side = (i_e * y.speed_engine_rad_s + c.inertia_driving_kg_m2 * y.speed_driving_rad_s) / (i_e + c.inertia_driving_kg_m2)
    w_fan = (c.inertia_driven_kg_m2 * y.speed_driven_rad_s + f.inertia_kg_m2 * y.speed_fan_rad_s) / (c.inertia_driven_kg_m2 + f.inertia_kg_m2)
    new = _settled(params, w_side, y.governor_integral_Nm, w_fan, dt)
    before = kinetic_energy_J(params, y) + spring_energy_J(params, y)
    after = kinetic_energy_J(params, new) + spring_energy_J(params, new)
    return new, before - after


def _settled(params, w_side, x_gov, w_fan, dt):
    _, _, a_side, _, _, _, a_fan = _open_accelerations(params, w_side, x_gov, w_fan, dt)
    twist_in, twist_out = _quasi_static_twists(params, w_side, a_side, w_fan, a_fan)
    return DrivelineState(
        input_twist_rad=twist_in,
        output_twist_rad=twist_out,
        speed_engine_rad_s=w_side,
        speed_driving_rad_s=w_side,
        speed_driven_rad_s=w_fan,
        speed_fan_rad_s=w_fan,
        governor_integral_Nm=x_gov,
        sensor_lag_1_rad_s2=a_fan,
        sensor_lag_2_rad_s2=a_fan,
        speed_driven_previous_rad_s=w_fan - a_fan * dt,
    )


def coast_step(params, y: DrivelineState, dt):
    """Advance the open clutch by ``dt`` [s] (a state from :func:`open_clutch`): the two
    rigid bodies by Heun's method (explicit trapezoid: the torques at the start and at the
    predicted end, averaged); twists and sensor stay as they are (:func:`open_clutch` at the
    end of the coast sets them to the final motion and books their energy change). The work
    terms use the averaged torques and the midpoint speeds, so ΔKE = Σ torque·ω_mid·dt
    holds exactly, as in :func:`step`. Second order; accurate for steps well below the
    governor's and the fan's time scales (both above 0.02 s for the built-in set)."""
    e, c, f = params.engine, params.clutch, params.fan
    w_side, w_fan, x_gov = y.speed_driving_rad_s, y.speed_fan_rad_s, y.governor_integral_Nm
    t_e0, drag_s0, a_s0, x_1, t_v0, drag_f0, a_f0 = _open_accelerations(params, w_side, x_gov, w_fan, dt)
    t_e1, drag_s1, _, _, t_v1, drag_f1, _ = _open_accelerations(params, w_side + dt * a_s0, x_1, w_fan + dt * a_f0, dt)
    t_e, drag_side, t_v, drag_fan = 0.5 * (t_e0 + t_e1), 0.5 * (drag_s0 + drag_s1), 0.5 * (t_v0 + t_v1), 0.5 * (drag_f0 + drag_f1)
    if e.model == "ideal":
        w_side_n, x_new = w_side, x_gov
    else:
        w_side_n = w_side + dt * (t_e - drag_side) / (e.inertia_kg_m2 + c.inertia_driving_kg_m2)
        error = 2.0 * rpm_to_rad_s(e.speed_rpm) - w_side - (w_side + dt * a_s0)
        x_new = jnp.clip(x_gov + 0.5 * dt * e.governor_ki_Nm_rad * error, 0.0, torque_limit_Nm(e, w_side_n))
    w_fan_n = w_fan - dt * (t_v + drag_fan) / (c.inertia_driven_kg_m2 + f.inertia_kg_m2)
    new = dataclasses.replace(
        y,
        speed_engine_rad_s=w_side_n,
        speed_driving_rad_s=w_side_n,
        speed_driven_rad_s=w_fan_n,
        speed_fan_rad_s=w_fan_n,
        governor_integral_Nm=x_new,
    )
    m_side, m_fan = 0.5 * (w_side + w_side_n), 0.5 * (w_fan + w_fan_n)
    return new, CoastOutputs(t_e * m_side, drag_side * m_side + drag_fan * m_fan, t_v * m_fan)
