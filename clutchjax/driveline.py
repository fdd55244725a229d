"""The 4-DOF driveline (paper Eq. 1, 2) as one pure time step with a smoothed lock-up.

State (one packed array, so the scan carry has few leaves):

======  =======================================================  =========
index   quantity                                                 unit
======  =======================================================  =========
0       φ_ec = θ_e − θ_c1, input shaft twist                     rad
1       φ_cv = θ_c2 − θ_v, output shaft twist                    rad
2–5     ω_e, ω_c1, ω_c2, ω_v                                     rad/s
6       governor integral state x_i                              N·m
7, 8    speed-sensor filter states (two lags of dω_c2/dt)      rad/s²
9       ω_c2 at the previous step (for the raw jerk)             rad/s
======  =======================================================  =========

Twists rather than absolute angles are integrated: the angles grow to thousands of rad
while the twists stay small, which keeps their differences exact.

Scheme: semi-implicit (symplectic) Euler, with the clutch friction treated as a
velocity-level stick constraint (Moreau-type time stepping). Each step computes the
friction torque ``T_stick`` that would make the slip exactly zero at the end of the step
and clips it smoothly to the sliding torque ±T_c (:func:`~clutchjax.friction.smooth_clip`).
While slipping, ``|T_stick| ≫ T_c`` and the friction is the sliding torque of Eq. 3–5
with the sign of the slip; at lock-up the step that would overshoot zero slip applies
exactly the torque that stops it, and while locked ``T_f`` is the constraint torque of the
3-DOF model (Eq. 2). There is no chattering (no sign switching of a stiff regularised
law), the step size is not limited by the friction, and everything is differentiable.
As the corner width ε → 0 the step is the hard switch of Eq. 5.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from .engine import governor_torque_Nm, torque_limit_Nm
from .fan import fan_load_Nm
from .friction import sliding_torque_Nm, smooth_clip
from .params import rpm_to_rad_s

__all__ = ["N_STATE", "N_ACC", "initial_state", "initial_accumulators", "step", "kinetic_energy_J", "spring_energy_J", "ACC"]

N_STATE = 10
PHI_EC, PHI_CV, W_E, W_C1, W_C2, W_V, X_GOV, J1, J2, W_C2_PREV = range(N_STATE)

# Accumulated scalar metrics, carried through the scan.
ACC = (
    "friction_work_J",
    "engine_work_J",
    "damping_loss_J",
    "load_work_J",
    "peak_torque_Nm",
    "peak_torque_time_s",
    "peak_jerk_rad_s3",
    "peak_jerk_time_s",
    "peak_raw_jerk_rad_s3",
    "engagement_time_s",
    "response_time_s",
    # streaming log-sum-exp of |jerk| (the smooth peak jerk): running max and scaled sum
    "jerk_smooth_shift",
    "jerk_smooth_sum",
    # the last step's values, for the decimated histories
    "pressure_Pa",
    "friction_torque_Nm",
    "engine_torque_Nm",
    "jerk_rad_s3",
)
N_ACC = len(ACC)
A = {name: i for i, name in enumerate(ACC)}

# Absolute part of the smooth-clip corner width [N·m]: keeps sqrt differentiable when the
# sliding torque is exactly zero (P = 0).
_WIDTH_FLOOR_NM = 1e-6


def initial_state(params, dtype=None):
    """Steady pre-engagement state: engine and driving discs at the set speed, the input
    shaft pre-twisted to carry the driving discs' drag, driven discs and fan at rest."""
    e, s, c = params.engine, params.shafts, params.clutch
    w_in = rpm_to_rad_s(e.speed_rpm)
    zero = 0.0 * w_in
    phi_ec = c.damping_driving_N_m_s * w_in / s.input_stiffness_N_m_rad
    x_gov = (e.damping_N_m_s + c.damping_driving_N_m_s) * w_in
    y = jnp.stack([phi_ec, zero, w_in, w_in, zero, zero, x_gov, zero, zero, zero])
    return y if dtype is None else y.astype(dtype)


def initial_accumulators(dtype):
    acc = jnp.zeros(N_ACC, dtype)
    nan = jnp.asarray(jnp.nan, dtype)
    return acc.at[A["engagement_time_s"]].set(nan).at[A["response_time_s"]].set(nan)


def kinetic_energy_J(params, y):
    e, c, f = params.engine, params.clutch, params.fan
    w = y[..., W_E : W_V + 1]
    ie = e.inertia_kg_m2 if e.model == "governed" else 0.0 * e.inertia_kg_m2
    inertia = jnp.stack([ie, c.inertia_driving_kg_m2, c.inertia_driven_kg_m2, f.inertia_kg_m2])
    return 0.5 * jnp.sum(inertia * w**2, axis=-1)


def spring_energy_J(params, y):
    s = params.shafts
    return 0.5 * (s.input_stiffness_N_m_rad * y[..., PHI_EC] ** 2 + s.output_stiffness_N_m_rad * y[..., PHI_CV] ** 2)


def step(params, config, y, acc, t, pressure, mu_scale=1.0):
    """Advance the driveline by ``config.dt_s`` from time ``t`` [s].

    Args:
        params: :class:`~clutchjax.params.Params`.
        config: static :class:`~clutchjax.config.SimConfig`.
        y: packed state (see module docstring).
        acc: accumulated metrics, indexed by :data:`ACC`.
        t: time at the start of the step [s].
        pressure: engagement pressure over this step [Pa] (already clipped).
        mu_scale: factor on the friction coefficient (the μ(T) fade of the two-way
            thermal coupling; 1 otherwise).

    Returns:
        ``(y_new, acc_new, info)``; ``info`` holds the step's friction torque [N·m], the
        mean slip over the step [rad/s] and the friction power [W], for the thermal model.
    """
    e, s, c, f = params.engine, params.shafts, params.clutch, params.fan
    dt = config.dt_s
    w_e, w_1, w_2, w_v = y[W_E], y[W_C1], y[W_C2], y[W_V]
    w_set = rpm_to_rad_s(e.speed_rpm)

    t_ec = s.input_stiffness_N_m_rad * y[PHI_EC] + s.input_damping_N_m_s * (w_e - w_1)
    t_cv = s.output_stiffness_N_m_rad * y[PHI_CV] + s.output_damping_N_m_s * (w_2 - w_v)
    t_v = fan_load_Nm(f, w_v)
    d_e, d_1, d_2, d_v = e.damping_N_m_s * w_e, c.damping_driving_N_m_s * w_1, c.damping_driven_N_m_s * w_2, f.damping_N_m_s * w_v

    if e.model == "ideal":
        # Ideal speed source: the engine supplies whatever holds ω_e constant.
        t_e = t_ec + d_e
        a_e = 0.0 * w_e
        x_gov = y[X_GOV]
    else:
        t_e = governor_torque_Nm(e, w_e, y[X_GOV])
        a_e = (t_e - t_ec - d_e) / e.inertia_kg_m2
        # Anti-windup: the integral state never leaves the engine's torque range.
        x_gov = jnp.clip(y[X_GOV] + dt * e.governor_ki_N_m * (w_set - w_e), 0.0, torque_limit_Nm(e, w_e))

    # Accelerations without friction, then the friction torque as a stick constraint.
    a_1 = (t_ec - d_1) / c.inertia_driving_kg_m2
    a_2 = (-t_cv - d_2) / c.inertia_driven_kg_m2
    a_v = (t_cv - d_v - t_v) / f.inertia_kg_m2
    inv_sum = 1.0 / c.inertia_driving_kg_m2 + 1.0 / c.inertia_driven_kg_m2
    slip = w_1 - w_2
    slip_free = slip + dt * (a_1 - a_2)
    t_stick = slip_free / (dt * inv_sum)
    t_cap = mu_scale * sliding_torque_Nm(c, pressure, slip)
    t_f = smooth_clip(t_stick, t_cap, config.lockup_smoothing * t_cap + _WIDTH_FLOOR_NM)

    w_e_n = w_e + dt * a_e
    w_1_n = w_1 + dt * (a_1 - t_f / c.inertia_driving_kg_m2)
    w_2_n = w_2 + dt * (a_2 + t_f / c.inertia_driven_kg_m2)
    w_v_n = w_v + dt * a_v
    phi_ec = y[PHI_EC] + dt * (w_e_n - w_1_n)
    phi_cv = y[PHI_CV] + dt * (w_2_n - w_v_n)

    # Jerk through the speed sensor H(s) = 1/(τs + 1)²: J = d²(Hω_c2)/dt² = d(H a)/dt.
    # The scheme's acceleration a is constant over the step, so the two lags fed with a
    # are advanced exactly (zero-order hold): no O(dt/τ) filter error.
    tau = config.jerk_filter_s
    decay = jnp.exp(-dt / tau)
    accel = (w_2_n - w_2) / dt
    j1 = accel + (y[J1] - accel) * decay
    j2 = accel + ((y[J2] - accel) + (y[J1] - accel) * (dt / tau)) * decay
    jerk = (j1 - j2) / tau
    raw_jerk = (w_2_n - 2.0 * w_2 + y[W_C2_PREV]) / dt**2

    y_new = jnp.stack([phi_ec, phi_cv, w_e_n, w_1_n, w_2_n, w_v_n, x_gov, j1, j2, w_2])

    # Work terms with midpoint speeds: with this scheme ΔKE = Σ torque·ω_mid·dt exactly.
    m_e, m_1, m_2, m_v = 0.5 * (w_e + w_e_n), 0.5 * (w_1 + w_1_n), 0.5 * (w_2 + w_2_n), 0.5 * (w_v + w_v_n)
    slip_mid = m_1 - m_2
    friction_power = t_f * slip_mid
    damping_power = (
        d_e * m_e + d_1 * m_1 + d_2 * m_2 + d_v * m_v + s.input_damping_N_m_s * (w_e - w_1) * (m_e - m_1) + s.output_damping_N_m_s * (w_2 - w_v) * (m_2 - m_v)
    )

    t_end = t + dt
    abs_tf, abs_jerk = jnp.abs(t_f), jnp.abs(jerk)
    new_peak_t = abs_tf > acc[A["peak_torque_Nm"]]
    new_peak_j = abs_jerk > acc[A["peak_jerk_rad_s3"]]

    # Lock-up time, on the step where the slip falls below Δω: where the slip would
    # cross zero if the clutch kept sliding at full torque, t + dt·s/(s − s_slide). Not
    # clipped to the step: when the smooth clip leaves a residual slip below Δω the
    # fraction is slightly above 1, which keeps t_lock continuous and differentiable as
    # the crossing moves from one step to the next.
    slip_slide = slip_free - dt * inv_sum * t_cap * jnp.sign(slip)
    locking = (jnp.abs(slip) >= c.lock_tolerance_rad_s) & (jnp.abs(w_1_n - w_2_n) < c.lock_tolerance_rad_s)
    frac = jnp.clip(slip / jnp.where(locking, slip - slip_slide, 1.0), 0.0, 2.0)
    t_lock = jnp.where(locking, t + dt * frac, acc[A["engagement_time_s"]])

    w_resp = config.response_speed_fraction * w_set
    rising = jnp.isnan(acc[A["response_time_s"]]) & (w_2 < w_resp) & (w_2_n >= w_resp)
    beta_j = config.jerk_sharpness_s3_per_rad
    # The shift only keeps exp in range; the log-sum-exp does not depend on it.
    j_shift = jax.lax.stop_gradient(jnp.maximum(acc[A["jerk_smooth_shift"]], abs_jerk))
    j_sum = acc[A["jerk_smooth_sum"]] * jnp.exp(beta_j * (acc[A["jerk_smooth_shift"]] - j_shift)) + jnp.exp(beta_j * (abs_jerk - j_shift))

    t_resp = jnp.where(rising, t + dt * (w_resp - w_2) / jnp.where(rising, w_2_n - w_2, 1.0), acc[A["response_time_s"]])

    acc_new = jnp.stack(
        [
            acc[A["friction_work_J"]] + dt * friction_power,
            acc[A["engine_work_J"]] + dt * t_e * m_e,
            acc[A["damping_loss_J"]] + dt * damping_power,
            acc[A["load_work_J"]] + dt * t_v * m_v,
            jnp.where(new_peak_t, abs_tf, acc[A["peak_torque_Nm"]]),
            jnp.where(new_peak_t, t_end, acc[A["peak_torque_time_s"]]),
            jnp.where(new_peak_j, abs_jerk, acc[A["peak_jerk_rad_s3"]]),
            jnp.where(new_peak_j, t_end, acc[A["peak_jerk_time_s"]]),
            jnp.maximum(jnp.abs(raw_jerk), acc[A["peak_raw_jerk_rad_s3"]]),
            t_lock,
            t_resp,
            j_shift,
            j_sum,
            pressure,
            t_f,
            t_e,
            jerk,
        ]
    )
    info = {"friction_torque_Nm": t_f, "slip_mid_rad_s": slip_mid, "friction_power_W": friction_power}
    return y_new, acc_new, info
