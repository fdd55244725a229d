"""Hard-switching reference: the paper's slip/lock rule (Eq. 1, 2, 5) applied literally.

An independent check of :mod:`clutchjax.driveline`: plain NumPy, classical RK4 on the
4-DOF equations (Eq. 1) while slipping and on the 3-DOF equations (Eq. 2) while locked,
with the lock-up instant located by bisection to 1e-12 s. At lock-up the two clutch
speeds merge with their angular momentum conserved (they are equal at the located
crossing). While locked, the friction torque is the constraint torque of Eq. 2; the
clutch unlocks when it exceeds the static capacity T_cmax (Eq. 5). Our reading of Eq. 5:
the torque "needed to stay locked" is the constraint torque (the paper writes T_v, its
quasi-static value). Slow (a Python loop), for tests and convergence studies only.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from .config import SimConfig
from .engine import governor_torque_Nm, torque_limit_Nm
from .fan import fan_load_Nm
from .friction import capacity_Nm, sliding_torque_Nm
from .params import Params, rpm_to_rad_s, validate
from .pressure import as_profile

__all__ = ["simulate_hard_switch"]


def _pressure(profile, t, p_max):
    return min(max(float(profile.unclipped_Pa(t, p_max, np)), 0.0), p_max)


class _Model:
    def __init__(self, params: Params, profile):
        self.p = params
        self.profile = profile
        e, s, c, f = params.engine, params.shafts, params.clutch, params.fan
        fl = float
        self.kec, self.cec = fl(s.input_stiffness_Nm_rad), fl(s.input_damping_Nms_rad)
        self.kcv, self.ccv = fl(s.output_stiffness_Nm_rad), fl(s.output_damping_Nms_rad)
        self.ie, self.i1, self.i2, self.iv = fl(e.inertia_kg_m2), fl(c.inertia_driving_kg_m2), fl(c.inertia_driven_kg_m2), fl(f.inertia_kg_m2)
        self.ce, self.c1, self.c2, self.cv = fl(e.damping_Nms_rad), fl(c.damping_driving_Nms_rad), fl(c.damping_driven_Nms_rad), fl(f.damping_Nms_rad)
        self.ki = fl(e.governor_ki_Nm_rad)
        self.w_set = fl(rpm_to_rad_s(e.speed_rpm))
        self.p_max = fl(c.pressure_max_Pa)
        self.ideal = e.model == "ideal"

    def rhs(self, t, z, locked, direction):
        """Time derivative of z = [φ_ec, φ_cv, ω_e, ω_c1, ω_c2, ω_v, x_i, W_f]; and T_f."""
        p = self.p
        phi_ec, phi_cv, w_e, w_1, w_2, w_v, x_i, _ = z
        pressure = _pressure(self.profile, t, self.p_max)
        t_ec = self.kec * phi_ec + self.cec * (w_e - w_1)
        t_cv = self.kcv * phi_cv + self.ccv * (w_2 - w_v)
        t_v = float(fan_load_Nm(p.fan, w_v, np))
        if self.ideal:
            a_e, dx = 0.0, 0.0
        else:
            t_e = float(governor_torque_Nm(p.engine, w_e, x_i, np))
            a_e = (t_e - t_ec - self.ce * w_e) / self.ie
            dx = self.ki * (self.w_set - w_e)
        if locked:
            a = (t_ec - self.c1 * w_1 - self.c2 * w_2 - t_cv) / (self.i1 + self.i2)
            t_f = self.i2 * a + t_cv + self.c2 * w_2
            a_1 = a_2 = a
            power = 0.0
        else:
            slip = w_1 - w_2
            t_f = direction * float(sliding_torque_Nm(p.clutch, pressure, slip, np))
            a_1 = (t_ec - self.c1 * w_1 - t_f) / self.i1
            a_2 = (t_f - t_cv - self.c2 * w_2) / self.i2
            power = t_f * slip
        a_v = (t_cv - self.cv * w_v - t_v) / self.iv
        dz = np.array([w_e - w_1, w_2 - w_v, a_e, a_1, a_2, a_v, dx, power])
        return dz, t_f, pressure

    def rk4(self, t, z, h, locked, direction):
        k1, tf, _ = self.rhs(t, z, locked, direction)
        k2, _, _ = self.rhs(t + h / 2, z + h / 2 * k1, locked, direction)
        k3, _, _ = self.rhs(t + h / 2, z + h / 2 * k2, locked, direction)
        k4, _, _ = self.rhs(t + h, z + h * k3, locked, direction)
        z = z + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        if not self.ideal:  # anti-windup, as in the JAX model
            z[6] = min(max(z[6], 0.0), float(torque_limit_Nm(self.p.engine, z[2], np)))
        return z, tf


def simulate_hard_switch(params: Params | None = None, profile="sigmoid", config: SimConfig | None = None) -> dict:
    """Hard-switching RK4 reference. Returns a dict with ``engagement_time_s``,
    ``friction_work_J``, ``peak_torque_Nm``, ``peak_jerk_rad_s3`` (through the same speed
    sensor filter as :func:`clutchjax.simulate`), ``peak_raw_jerk_rad_s3``, ``locked``,
    ``response_time_s`` and the per-step arrays ``time_s``, ``speed_driven_rad_s``,
    ``friction_torque_Nm``, ``slip_rad_s``."""
    params = Params() if params is None else params
    config = SimConfig() if config is None else config
    validate(params)
    profile = as_profile(profile)
    m = _Model(params, profile)
    tol = float(params.clutch.lock_tolerance_rad_s)
    return _result(_integrate(m, config, tol), config, tol)


def _initial_state(m: _Model) -> np.ndarray:
    """The state at t = 0: engine and driving side at the set speed in steady state, driven side and fan at rest."""
    w_in = m.w_set
    return np.array([m.c1 * w_in / m.kec, 0.0, w_in, w_in, 0.0, 0.0, (m.ce + m.c1) * w_in, 0.0])


def _lock_up(m: _Model, t, z, dt, direction):
    """Lock-up within the step from (t, z): returns the state at the step's end, the lock time and |T_f| just before it."""
    # Locate the zero of the slip by bisection on the sub-step length.
    lo, hi = 0.0, dt
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        zm, _ = m.rk4(t, z, mid, False, direction)
        if (zm[3] - zm[4]) * direction > 0.0:
            lo = mid
        else:
            hi = mid
        if hi - lo < 1e-12:
            break
    zc, _ = m.rk4(t, z, hi, False, direction)
    torque = abs(m.rhs(t + hi, zc, False, direction)[1])
    wl = (m.i1 * zc[3] + m.i2 * zc[4]) / (m.i1 + m.i2)
    zc[3] = zc[4] = wl
    z_new = zc if hi >= dt else m.rk4(t + hi, zc, dt - hi, True, direction)[0]
    return z_new, t + hi, torque


def _step(m: _Model, t, z, dt, locked, direction, tol):
    """One step from (t, z): unlock (Eq. 5), RK4, lock-up; returns (z, locked, direction, (t_lock, |T_f|) or None)."""
    if locked:
        _, t_stick, pressure = m.rhs(t, z, True, direction)
        if abs(t_stick) > float(capacity_Nm(m.p.clutch, pressure)):
            locked, direction = False, math.copysign(1.0, t_stick)
    if not locked:
        direction = math.copysign(1.0, z[3] - z[4]) if z[3] != z[4] else direction
    z_new, _ = m.rk4(t, z, dt, locked, direction)
    if not locked:
        s1 = z_new[3] - z_new[4]
        if s1 * direction <= 0.0 or abs(s1) < tol:
            z_new, t_lock, torque = _lock_up(m, t, z, dt, direction)
            return z_new, True, direction, (t_lock, torque)
    return z_new, locked, direction, None


@dataclasses.dataclass
class _Run:
    """One integration: the final state and lock status, the lock-up and response times, the peak |T_f|, the per-step records."""

    z: np.ndarray
    locked: bool
    t_lock: float
    t_resp: float
    peak: float
    w2: np.ndarray
    tf: np.ndarray
    slip: np.ndarray


def _integrate(m: _Model, config: SimConfig, tol: float) -> _Run:
    """Step from the initial state to t_end, recording the driven speed, friction torque and slip at every step."""
    dt, n = config.dt_s, config.n_steps
    z = _initial_state(m)
    locked, direction = False, 1.0
    t_lock, t_resp = math.nan, math.nan
    w_resp = config.response_speed_fraction * m.w_set
    w2 = np.empty(n + 1)
    tf_hist = np.empty(n + 1)
    slip_hist = np.empty(n + 1)
    w2[0], slip_hist[0] = z[4], z[3] - z[4]
    tf_hist[0] = m.rhs(0.0, z, locked, direction)[1]
    peak = abs(tf_hist[0])
    for i in range(n):
        t = i * dt
        z, locked, direction, lock = _step(m, t, z, dt, locked, direction, tol)
        if lock is not None:
            t_lock = lock[0]
            peak = max(peak, lock[1])
        if math.isnan(t_resp) and w2[i] < w_resp <= z[4]:
            t_resp = t + dt * (w_resp - w2[i]) / (z[4] - w2[i])
        w2[i + 1] = z[4]
        slip_hist[i + 1] = z[3] - z[4]
        tf_hist[i + 1] = m.rhs(t + dt, z, locked, direction)[1]
        peak = max(peak, abs(tf_hist[i + 1]))
    return _Run(z, locked, t_lock, t_resp, peak, w2, tf_hist, slip_hist)


def _filtered_jerk(w2, dt, tau):
    """The jerk per step through the same speed-sensor filter as the JAX model, fed with the per-step mean acceleration."""
    decay = math.exp(-dt / tau)
    j1 = j2 = 0.0
    jerk = np.empty(len(w2) - 1)
    for i, a in enumerate(np.diff(w2) / dt):
        j1, j2 = a + (j1 - a) * decay, a + ((j2 - a) + (j1 - a) * (dt / tau)) * decay
        jerk[i] = (j1 - j2) / tau
    return jerk


def _result(run: _Run, config: SimConfig, tol: float) -> dict:
    """The result dict of :func:`simulate_hard_switch` from one integration."""
    dt, w2, z = config.dt_s, run.w2, run.z
    jerk = _filtered_jerk(w2, dt, config.jerk_filter_s)
    raw = np.diff(np.concatenate([[w2[0]], w2]), 2) / dt**2
    return {
        "engagement_time_s": run.t_lock,
        "response_time_s": run.t_resp,
        "friction_work_J": float(z[7]),
        "peak_torque_Nm": run.peak,
        "peak_jerk_rad_s3": float(np.max(np.abs(jerk))),
        "peak_raw_jerk_rad_s3": float(np.max(np.abs(raw))),
        "locked": bool(run.locked and abs(z[3] - z[4]) < tol),
        "time_s": np.arange(config.n_steps + 1) * dt,
        "speed_driven_rad_s": w2,
        "friction_torque_Nm": run.tf,
        "slip_rad_s": run.slip,
    }
