"""Hard-switching reference: the paper's slip/lock rule (Eq. 1–6) applied literally.

An independent check of :func:`clutchjax.sim.simulate`. Everything physical is written here
again, from docs/MODEL.md §1–§4, in plain Python floats and :mod:`math`: the Stribeck
friction law and the sliding torque (Eq. 3, 4), the static capacity N·u_s·F_n·R (Eq. 5),
the fan load (Eq. 6, floored at 0, zero below the cut-in, odd in the speed), the engine's
power-limited torque P_rated / max(ω, ω_rated) and the PI governor with its anti-windup, the
shaft torques, the speed sensor of the jerk and every metric of :class:`clutchjax.Metrics`
of the driveline. None of :mod:`clutchjax.model.friction`, :mod:`~clutchjax.model.fan`,
:mod:`~clutchjax.model.engine`, :mod:`~clutchjax.model.driveline`, :mod:`~clutchjax.sim.simulate`,
:mod:`~clutchjax.model.metrics` or :mod:`~clutchjax.model.thermal` is imported (``tests/test_reference.py``
checks this), so a wrong law in one of them shows up as a difference from this module.

What it shares with the library: the parameter containers (:class:`~clutchjax.model.params.Params`,
:func:`~clutchjax.model.params.validate`, :func:`~clutchjax.model.params.rpm_to_rad_s`, and
:class:`~clutchjax.model.config.SimConfig` for dt, t_end, the saved-history interval, the sensor's
time constant and the response fraction) and the pressure profile, an input rather than the
physics under test: P(t) is ``profile.unclipped_Pa(t, P_max, numpy)`` (via
:func:`~clutchjax.model.pressure.as_profile`) clipped here to [0, P_max], evaluated at each RK4
stage's own time. An initial state is read by attribute name (duck-typed, no import of
:mod:`clutchjax.model.state`).

Method: classical RK4 with the step ``config.dt_s`` on the 4-DOF equations (Eq. 1) while the
clutch slips and on the 3-DOF equations (Eq. 2) while it is locked. The switching instants
are located by bisection to 1e-12 s inside the step and the step is split there, so the
integration never straddles a switch: lock-up where the slip reaches zero (the two clutch
speeds then merge with their angular momentum kept; they are equal at the crossing), and
unlocking where the constraint torque of Eq. 2 first exceeds the static capacity T_cmax
(Eq. 5). Our reading of Eq. 5: the torque "needed to stay locked" is the constraint torque
(the paper writes T_v, its quasi-static value). The slip then starts from zero in the
direction of that torque. The sensor's two lags, the friction, engine, damping and load works
are integrated as further states of the same ODE, so all of them are 4th-order accurate
between switches. The other non-smooth points (the fan's cut-in, the engine's torque clip,
the governor's anti-windup bound, a pressure profile's kinks) are not located; each costs
RK4 its order locally, a global error of O(dt²) at most.

The two-way thermal coupling (μ(T) fade) is not modelled: compare runs with the field off
or one-way. Slow (a Python loop, about 25 µs per step: 0.3 s per simulated second at
dt = 1e-4 s), for tests and convergence studies.
"""

from __future__ import annotations

import math

import numpy as np

from ..model.config import SimConfig
from ..model.params import Params, rpm_to_rad_s, validate
from ..model.pressure import as_profile

__all__ = ["simulate_hard_switch"]

# State vector z: the two twists, the four speeds, the governor's integral, the sensor's two
# lags, then the four works (friction, engine, dampers, fan load).
PHI_EC, PHI_CV, W_E, W_1, W_2, W_V, X_I, J_1, J_2, WORK_F, WORK_E, WORK_D, WORK_L = range(13)
_BISECTION_S = 1e-12  # switching instants are located to this [s]


class ReferenceModel:
    """The driveline's equations (docs/MODEL.md §1–§3) with parameters as Python floats."""

    def __init__(self, params: Params, profile, config: SimConfig):
        e, s, c, f = params.engine, params.shafts, params.clutch, params.fan
        fl = float
        self.profile = profile
        self.tau = fl(config.jerk_filter_s)
        # shafts
        self.k_ec, self.c_ec = fl(s.input_stiffness_Nm_rad), fl(s.input_damping_Nms_rad)
        self.k_cv, self.c_cv = fl(s.output_stiffness_Nm_rad), fl(s.output_damping_Nms_rad)
        # inertias and absolute dampers
        self.i_e, self.i_1, self.i_2, self.i_v = fl(e.inertia_kg_m2), fl(c.inertia_driving_kg_m2), fl(c.inertia_driven_kg_m2), fl(f.inertia_kg_m2)
        self.c_e, self.c_1, self.c_2, self.c_v = fl(e.damping_Nms_rad), fl(c.damping_driving_Nms_rad), fl(c.damping_driven_Nms_rad), fl(f.damping_Nms_rad)
        # engine and governor
        self.ideal = e.model == "ideal"
        self.w_set = fl(rpm_to_rad_s(e.speed_rpm))
        self.w_rated = fl(rpm_to_rad_s(e.rated_speed_rpm))
        self.p_rated = fl(e.power_limit_W)
        self.k_p, self.k_i = fl(e.governor_kp_Nms_rad), fl(e.governor_ki_Nm_rad)
        # clutch: Eq. 3-5
        self.n_pairs, self.r_1, self.r_2 = fl(c.n_pairs), fl(c.radius_inner_m), fl(c.radius_outer_m)
        self.u_s, self.u_c = fl(c.mu_static), fl(c.mu_coulomb)
        self.gamma_1, self.gamma_2 = fl(c.stribeck_speed_rad_s), fl(c.stribeck_exponent)
        self.p_max = fl(c.pressure_max_Pa)
        # fan: Eq. 6
        self.omega_0 = fl(rpm_to_rad_s(f.reference_speed_rpm))
        self.fan_a, self.fan_b, self.fan_c = fl(f.load_scale_Nm), fl(f.load_rate), fl(f.load_offset_Nm)
        self.cut_in = fl(f.cut_in_ratio)

    # -- the laws of §1-§3, each from its equation

    def pressure(self, t):
        """P(t) clipped to [0, P_max] [Pa] (the profile is the input under no test)."""
        return min(max(float(self.profile.unclipped_Pa(t, self.p_max, np)), 0.0), self.p_max)

    def friction_coefficient(self, slip):
        """Eq. 4: f_c = u_c + (u_s − u_c)·exp(−(|ω_rel|/γ1)^γ2)."""
        return self.u_c + (self.u_s - self.u_c) * math.exp(-((abs(slip) / self.gamma_1) ** self.gamma_2))

    def sliding_torque(self, pressure, slip):
        """Eq. 3: T_c = f_c(ω_rel)·P·(2π/3)·N·(r2³ − r1³), a magnitude [N·m]."""
        return self.friction_coefficient(slip) * pressure * (2.0 * math.pi / 3.0) * self.n_pairs * (self.r_2**3 - self.r_1**3)

    def capacity(self, pressure):
        """Eq. 5: T_cmax = N·u_s·F_n·R, F_n = P·π(r2² − r1²), R = 2(r2³ − r1³)/(3(r2² − r1²))."""
        normal_force = pressure * math.pi * (self.r_2**2 - self.r_1**2)
        radius = 2.0 * (self.r_2**3 - self.r_1**3) / (3.0 * (self.r_2**2 - self.r_1**2))
        return self.n_pairs * self.u_s * normal_force * radius

    def fan_load(self, w_v):
        """Eq. 6, opposing rotation: max(a·exp(ω/(b·ω_0)) − c, 0) from the cut-in on, 0 below."""
        ratio = abs(w_v) / self.omega_0
        if ratio < self.cut_in:
            return 0.0
        magnitude = max(self.fan_a * math.exp(min(ratio, 10.0) / self.fan_b) - self.fan_c, 0.0)
        return magnitude if w_v >= 0.0 else -magnitude

    def torque_limit(self, w_e):
        """The engine's largest torque P_rated / max(ω_e, ω_rated) [N·m]."""
        return self.p_rated / max(w_e, self.w_rated)

    def engine_torque(self, w_e, x_i):
        """The PI governor clip(K_p·(ω_set − ω_e) + x_i, 0, T_lim(ω_e)) [N·m]."""
        demand = self.k_p * (self.w_set - w_e) + x_i
        return min(max(demand, 0.0), self.torque_limit(w_e))

    # -- the equations of motion

    def rhs(self, t, z, locked, direction):
        """dz/dt and (T_f on the driven discs, T_e, ω̇_c2). ``direction`` is the sign of the
        sliding friction torque while slipping (the slip's sign, fixed over a slip phase)."""
        w_e, w_1, w_2, w_v = z[W_E], z[W_1], z[W_2], z[W_V]
        t_ec = self.k_ec * z[PHI_EC] + self.c_ec * (w_e - w_1)
        t_cv = self.k_cv * z[PHI_CV] + self.c_cv * (w_2 - w_v)
        t_v = self.fan_load(w_v)
        if self.ideal:  # a speed source: ω_e held, T_e whatever that takes
            t_e = t_ec + self.c_e * w_e
            a_e = dx = 0.0
        else:
            t_e = self.engine_torque(w_e, z[X_I])
            a_e = (t_e - t_ec - self.c_e * w_e) / self.i_e
            error = self.w_set - w_e
            # anti-windup: the integral does not leave [0, T_lim(ω_e)]
            dx = self.k_i * error
            if (z[X_I] >= self.torque_limit(w_e) and dx > 0.0) or (z[X_I] <= 0.0 and dx < 0.0):
                dx = 0.0
        if locked:  # Eq. 2: one body I_c1 + I_c2; T_f is the constraint torque
            a_1 = a_2 = (t_ec - t_cv - (self.c_1 + self.c_2) * w_1) / (self.i_1 + self.i_2)
            t_f = self.i_2 * a_2 + t_cv + self.c_2 * w_2
        else:  # Eq. 1 with the sliding torque of Eq. 3, 4
            t_f = direction * self.sliding_torque(self.pressure(t), w_1 - w_2)
            a_1 = (t_ec - self.c_1 * w_1 - t_f) / self.i_1
            a_2 = (t_f - t_cv - self.c_2 * w_2) / self.i_2
        a_v = (t_cv - self.c_v * w_v - t_v) / self.i_v
        damping = (
            self.c_e * w_e * w_e
            + self.c_1 * w_1 * w_1
            + self.c_2 * w_2 * w_2
            + self.c_v * w_v * w_v
            + self.c_ec * (w_e - w_1) ** 2
            + self.c_cv * (w_2 - w_v) ** 2
        )
        dz = [
            w_e - w_1,
            w_2 - w_v,
            a_e,
            a_1,
            a_2,
            a_v,
            dx,
            (a_2 - z[J_1]) / self.tau,  # sensor H(s) = 1/(τs + 1)² fed with ω̇_c2
            (z[J_1] - z[J_2]) / self.tau,
            0.0 if locked else t_f * (w_1 - w_2),
            t_e * w_e,
            damping,
            t_v * w_v,
        ]
        return dz, (t_f, t_e, a_2, t_ec, t_cv, t_v, damping)

    def rk4(self, t, z, h, locked, direction):
        """One classical RK4 step of length ``h``, then the governor's integral clipped to its range."""
        k1, _ = self.rhs(t, z, locked, direction)
        k2, _ = self.rhs(t + 0.5 * h, [a + 0.5 * h * b for a, b in zip(z, k1)], locked, direction)
        k3, _ = self.rhs(t + 0.5 * h, [a + 0.5 * h * b for a, b in zip(z, k2)], locked, direction)
        k4, _ = self.rhs(t + h, [a + h * b for a, b in zip(z, k3)], locked, direction)
        out = [a + h / 6.0 * (b1 + 2.0 * b2 + 2.0 * b3 + b4) for a, b1, b2, b3, b4 in zip(z, k1, k2, k3, k4)]
        if not self.ideal:
            out[X_I] = min(max(out[X_I], 0.0), self.torque_limit(out[W_E]))
        return out

    def stick_excess(self, t, z):
        """|constraint torque| − T_cmax while locked: the clutch unlocks where this turns positive."""
        _, (t_f, *_) = self.rhs(t, z, True, 0.0)
        return abs(t_f) - self.capacity(self.pressure(t))

    def kinetic_energy(self, z):
        i_e = 0.0 if self.ideal else self.i_e
        return 0.5 * (i_e * z[W_E] ** 2 + self.i_1 * z[W_1] ** 2 + self.i_2 * z[W_2] ** 2 + self.i_v * z[W_V] ** 2)

    def spring_energy(self, z):
        return 0.5 * (self.k_ec * z[PHI_EC] ** 2 + self.k_cv * z[PHI_CV] ** 2)


def _bisect(inside, h):
    """The smallest sub-step σ in (0, h] with ``inside(σ)`` false, to _BISECTION_S (inside(0) holds, inside(h) not)."""
    lo, hi = 0.0, h
    while hi - lo > _BISECTION_S:
        mid = 0.5 * (lo + hi)
        if inside(mid):
            lo = mid
        else:
            hi = mid
    return hi


class _Integrator:
    """Steps the model over [0, t_end], splitting steps at the switches, and keeps what the metrics need."""

    def __init__(self, m: ReferenceModel, config: SimConfig, z0, slip_direction):
        self.m = m
        self.z = z0
        self.locked = False
        self.direction = slip_direction
        self.w_resp = float(config.response_speed_fraction) * m.w_set
        self.t_resp = math.nan
        self.events = []  # (kind, t, T_f before, T_f after, ω̇_c2 before, ω̇_c2 after, ds/dt before)

    def start(self, t):
        """At t = 0: a zero slip starts locked (unless the clutch cannot hold)."""
        z = self.z
        if z[W_1] == z[W_2]:
            self.locked = True
            if self.m.stick_excess(t, z) > 0.0:
                self._unlock(t, z)

    def _unlock(self, t, z):
        _, (t_stick, _, a_before, *_) = self.m.rhs(t, z, True, 0.0)
        self.locked, self.direction = False, math.copysign(1.0, t_stick)
        _, (t_f, _, a_after, *_) = self.m.rhs(t, z, False, self.direction)
        self.events.append(("unlock", t, t_stick, t_f, a_before, a_after, 0.0))

    def _lock(self, t, z):
        dz, (t_f, _, a_before, *_) = self.m.rhs(t, z, False, self.direction)
        slip_rate = dz[W_1] - dz[W_2]
        w = (self.m.i_1 * z[W_1] + self.m.i_2 * z[W_2]) / (self.m.i_1 + self.m.i_2)
        z[W_1] = z[W_2] = w
        self.locked = True
        _, (t_stick, _, a_after, *_) = self.m.rhs(t, z, True, 0.0)
        self.events.append(("lock", t, t_f, t_stick, a_before, a_after, slip_rate))
        return z

    def step(self, t, h):
        """Advance from t by h, handling every switch inside the step."""
        m, z, left = self.m, self.z, h
        for _ in range(100):  # switches per step: in practice one at most
            if left <= 0.0:
                break
            z1 = m.rk4(t, z, left, self.locked, self.direction)
            if self.locked and m.stick_excess(t + left, z1) > 0.0:
                sigma = _bisect(self._holds(t, z), left)
                z1 = m.rk4(t, z, sigma, True, 0.0)
                self._watch_response(t, z, z1, sigma)
                self._unlock(t + sigma, z1)
            elif not self.locked and (z1[W_1] - z1[W_2]) * self.direction <= 0.0:
                sigma = _bisect(self._slips(t, z), left)
                z1 = m.rk4(t, z, sigma, False, self.direction)
                self._watch_response(t, z, z1, sigma)
                z1 = self._lock(t + sigma, z1)
                if m.stick_excess(t + sigma, z1) > 0.0:
                    self._unlock(t + sigma, z1)
            else:
                sigma = left
                self._watch_response(t, z, z1, sigma)
            z, t, left = z1, t + sigma, left - sigma
        self.z = z

    def _holds(self, t, z):
        """σ ↦ whether the locked clutch still holds at t + σ (from z at t)."""
        return lambda sigma: self.m.stick_excess(t + sigma, self.m.rk4(t, z, sigma, True, 0.0)) <= 0.0

    def _slips(self, t, z):
        """σ ↦ whether the slip still has its sign at t + σ (from z at t)."""
        d = self.direction

        def slipping(sigma):
            y = self.m.rk4(t, z, sigma, False, d)
            return (y[W_1] - y[W_2]) * d > 0.0

        return slipping

    def _watch_response(self, t, z0, z1, h):
        """The response time: ω_c2 first reaches the response speed (located inside a smooth segment)."""
        if not math.isnan(self.t_resp) or not (z0[W_2] < self.w_resp <= z1[W_2]):
            return
        locked, d = self.locked, self.direction
        self.t_resp = t + _bisect(lambda s: self.m.rk4(t, z0, s, locked, d)[W_2] < self.w_resp, h)


def _initial_state(m: ReferenceModel, initial_state):
    """z at t = 0 and the driven speed one step before (the raw jerk's first second difference).

    Default (docs/MODEL.md §1): engine and driving discs at the set speed, the input shaft
    twisted to carry the driving discs' drag c_c1·ω, the integral state holding the drag of
    engine and driving discs (c_e + c_c1)·ω, driven discs and fan at rest, the sensor at rest.
    Otherwise the fields of ``initial_state`` (a clutchjax.State or DrivelineState, by name)."""
    if initial_state is None:
        w = m.w_set
        z = [m.c_1 * w / m.k_ec, 0.0, w, w, 0.0, 0.0, (m.c_e + m.c_1) * w, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
        return z, 0.0
    y = getattr(initial_state, "driveline", initial_state)
    names = (
        "input_twist_rad",
        "output_twist_rad",
        "speed_engine_rad_s",
        "speed_driving_rad_s",
        "speed_driven_rad_s",
        "speed_fan_rad_s",
        "governor_integral_Nm",
    )
    names += ("sensor_lag_1_rad_s2", "sensor_lag_2_rad_s2")
    z = [float(getattr(y, n)) for n in names] + [0.0, 0.0, 0.0, 0.0]
    return z, float(y.speed_driven_previous_rad_s)


def simulate_hard_switch(params: Params | None = None, profile="sigmoid", config: SimConfig | None = None, initial_state=None) -> dict:
    """Hard-switching RK4 reference of :func:`clutchjax.sim.simulate` (driveline only).

    Args:
        params, profile, config: as for :func:`clutchjax.sim.simulate` (the thermal settings of
            ``config`` are ignored; the μ(T) fade of the two-way coupling is not modelled).
        initial_state: a :class:`clutchjax.State` (or its ``driveline``) to start from;
            default the steady pre-engagement state.

    Returns:
        A dict with every driveline metric of :class:`clutchjax.Metrics` under the same name
        (all but ``peak_jerk_smooth_rad_s3`` and ``finite``), each from its definition in
        docs/MODEL.md §4 on the exact (located) switching times: ``engagement_time_s`` (the
        last lock-up instant), ``response_time_s``, ``initial_torque_Nm``,
        ``peak_torque_Nm``/``peak_torque_time_s`` (over the continuous |T_f(t)|, both sides
        of each switch), ``friction_work_J``, ``peak_jerk_rad_s3``/``peak_jerk_time_s``
        (the same sensor H(s) = 1/(τs + 1)², here fed the continuous ω̇_c2),
        ``peak_raw_jerk_rad_s3`` (the second difference of ω_c2 at the step ends),
        ``locked``, ``final_slip_rad_s``, ``final_fan_speed_rad_s``,
        ``final_engine_speed_rad_s``, ``min_engine_speed_rad_s`` (over the saved points
        t = k·save_every·dt, as the library's saved history), ``engine_work_J``,
        ``damping_loss_J``, ``load_work_J``, ``kinetic_energy_change_J``,
        ``spring_energy_change_J`` and ``energy_residual_J``. Besides: ``final_governor_integral_Nm``;
        ``lock_times_s``/``unlock_times_s`` (every switch); at the last lock-up
        ``lockup_driven_accel_before_rad_s2``, ``lockup_driven_accel_after_rad_s2`` (ω̇_c2 on
        either side), ``lockup_slip_rate_rad_s2`` (ds/dt just before) and
        ``lockup_pressure_Pa``; and the arrays at the step ends t = n·dt: ``time_s``,
        ``speed_engine_rad_s``, ``speed_driving_rad_s``, ``speed_driven_rad_s``,
        ``speed_fan_rad_s``, ``slip_rad_s``, ``friction_torque_Nm``, ``engine_torque_Nm``,
        ``governor_integral_Nm``, ``jerk_rad_s3``, ``pressure_Pa``,
        ``input_shaft_torque_Nm``, ``output_shaft_torque_Nm``, ``fan_load_Nm``,
        ``damping_power_W`` (all dampers), ``kinetic_energy_J`` and ``spring_energy_J``. At a
        step end the clutch is in the state it is in after any switch at that instant.
    """
    params = Params() if params is None else params
    config = SimConfig() if config is None else config
    validate(params)
    m = ReferenceModel(params, as_profile(profile), config)
    z0, w_2_before = _initial_state(m, initial_state)
    slip0 = z0[W_1] - z0[W_2]
    run = _Integrator(m, config, list(z0), math.copysign(1.0, slip0) if slip0 != 0.0 else 1.0)
    run.start(0.0)
    dt, n = float(config.dt_s), config.n_steps
    rows = [_row(m, 0.0, run)]
    for i in range(n):
        run.step(i * dt, dt)
        rows.append(_row(m, (i + 1) * dt, run))
    hist = {k: np.array([r[j] for r in rows]) for j, k in enumerate(_ROW_KEYS)}
    hist["time_s"] = np.arange(n + 1) * dt
    return _metrics(m, config, params, z0, w_2_before, run, hist)


_ROW_KEYS = (
    "speed_engine_rad_s",
    "speed_driving_rad_s",
    "speed_driven_rad_s",
    "speed_fan_rad_s",
    "slip_rad_s",
    "friction_torque_Nm",
    "engine_torque_Nm",
    "governor_integral_Nm",
    "jerk_rad_s3",
    "pressure_Pa",
    "input_shaft_torque_Nm",
    "output_shaft_torque_Nm",
    "fan_load_Nm",
    "damping_power_W",
    "kinetic_energy_J",
    "spring_energy_J",
)


def _row(m: ReferenceModel, t, run: _Integrator):
    z = run.z
    _, (t_f, t_e, _, t_ec, t_cv, t_v, damping) = m.rhs(t, z, run.locked, run.direction)
    jerk = (z[J_1] - z[J_2]) / m.tau
    return (
        z[W_E],
        z[W_1],
        z[W_2],
        z[W_V],
        z[W_1] - z[W_2],
        t_f,
        t_e,
        z[X_I],
        jerk,
        m.pressure(t),
        t_ec,
        t_cv,
        t_v,
        damping,
        m.kinetic_energy(z),
        m.spring_energy(z),
    )


def _peak(t, values, events):
    """The largest of ``values`` (samples at the step ends t, refined by a parabola through
    three samples when none of them is next to a switch) and of the event samples; with its time."""
    i = int(np.argmax(values))
    best, when = float(values[i]), float(t[i])
    h = t[1] - t[0] if len(t) > 1 else 0.0
    near_switch = any(abs(te - t[i]) <= 1.5 * h for te, _ in events)
    if 0 < i < len(values) - 1 and not near_switch:
        y0, y1, y2 = values[i - 1], values[i], values[i + 1]
        curvature = y0 - 2.0 * y1 + y2
        if curvature < 0.0:
            delta = 0.5 * (y0 - y2) / curvature
            if abs(delta) <= 1.0:
                best, when = float(y1 - 0.25 * (y0 - y2) * delta), float(t[i] + delta * h)
    for te, v in events:
        if v > best:
            best, when = v, te
    return best, when


def _metrics(m: ReferenceModel, config: SimConfig, params: Params, z0, w_2_before, run: _Integrator, hist) -> dict:
    """The metrics of docs/MODEL.md §4 from one integration."""
    z, t = run.z, hist["time_s"]
    dt = float(config.dt_s)
    tol = float(params.clutch.lock_tolerance_rad_s)
    locks = [e for e in run.events if e[0] == "lock"]
    unlocks = [e for e in run.events if e[0] == "unlock"]
    # |T_f| at the switches: the value on either side of each
    torque_events = [(e[1], abs(e[2])) for e in run.events] + [(e[1], abs(e[3])) for e in run.events]
    peak_torque, peak_torque_time = _peak(t, np.abs(hist["friction_torque_Nm"]), torque_events)
    # the sensor jerk is continuous (the lags are states), so its switches add no samples
    peak_jerk, peak_jerk_time = _peak(t, np.abs(hist["jerk_rad_s3"]), [(e[1], -1.0) for e in run.events])
    w_2 = np.concatenate([[w_2_before], hist["speed_driven_rad_s"]])
    raw_jerk = (w_2[2:] - 2.0 * w_2[1:-1] + w_2[:-2]) / dt**2
    saved = hist["speed_engine_rad_s"][:: config.save_every][: config.n_steps // config.save_every + 1]
    d_ke = m.kinetic_energy(z) - m.kinetic_energy(z0)
    d_pe = m.spring_energy(z) - m.spring_energy(z0)
    losses = d_ke + d_pe + z[WORK_D] + z[WORK_L] + z[WORK_F]
    slip = z[W_1] - z[W_2]
    last = locks[-1] if locks else None
    out = {
        "engagement_time_s": last[1] if last else math.nan,
        "response_time_s": run.t_resp,
        "initial_torque_Nm": m.sliding_torque(m.pressure(0.0), z0[W_1] - z0[W_2]),
        "peak_torque_Nm": peak_torque,
        "peak_torque_time_s": peak_torque_time,
        "friction_work_J": z[WORK_F],
        "peak_jerk_rad_s3": peak_jerk,
        "peak_jerk_time_s": peak_jerk_time,
        "peak_raw_jerk_rad_s3": float(np.max(np.abs(raw_jerk))),
        "locked": bool(abs(slip) < tol),
        "final_slip_rad_s": slip,
        "final_fan_speed_rad_s": z[W_V],
        "final_engine_speed_rad_s": z[W_E],
        "min_engine_speed_rad_s": float(np.min(saved)),
        "engine_work_J": z[WORK_E],
        "damping_loss_J": z[WORK_D],
        "load_work_J": z[WORK_L],
        "kinetic_energy_change_J": d_ke,
        "spring_energy_change_J": d_pe,
        "energy_residual_J": z[WORK_E] - losses,
        "final_governor_integral_Nm": z[X_I],
        "lock_times_s": [e[1] for e in locks],
        "unlock_times_s": [e[1] for e in unlocks],
        "lockup_driven_accel_before_rad_s2": last[4] if last else math.nan,
        "lockup_driven_accel_after_rad_s2": last[5] if last else math.nan,
        "lockup_slip_rate_rad_s2": last[6] if last else math.nan,
        "lockup_pressure_Pa": m.pressure(last[1]) if last else math.nan,
    }
    return out | hist
