"""Driveline physics: closed form, energy balance, convergence to the hard switch, lock-up."""

import dataclasses
import math
import warnings

import numpy as np
import pytest

import clutchjax as cj
from clutchjax.model.driveline import check_step


def _replace(params, sub, **kw):
    return dataclasses.replace(params, **{sub: dataclasses.replace(getattr(params, sub), **kw)})


def _rigid_case(params):
    """Ideal source, near-rigid shafts, constant friction (flat Stribeck, constant P), no
    load, no absolute damping: the classic two-inertia engagement."""
    p = _replace(params, "engine", model="ideal", damping_Nms_rad=0.0)
    p = _replace(p, "shafts", input_stiffness_Nm_rad=1e8, input_damping_Nms_rad=1300.0, output_stiffness_Nm_rad=1e8, output_damping_Nms_rad=1200.0)
    p = _replace(p, "clutch", mu_static=0.3, mu_coulomb=0.3, damping_driving_Nms_rad=0.0, damping_driven_Nms_rad=0.0, inertia_driven_kg_m2=0.04)
    return _replace(p, "fan", load_scale_Nm=0.0, load_offset_Nm=0.0, damping_Nms_rad=0.0)


def test_closed_form_two_rigid_inertias(params):
    p = _rigid_case(params)
    pressure = 5e5
    profile = cj.FunctionProfile(lambda t: pressure + 0.0 * t)
    r = cj.simulate(p, profile, cj.SimConfig(thermal=False, dt_s=4e-6, t_end_s=1.0, save_dt_s=1e-3))
    torque = float(cj.sliding_torque_Nm(p.clutch, pressure, 0.0))
    inertia = float(p.clutch.inertia_driven_kg_m2 + p.fan.inertia_kg_m2)
    w_in = cj.rpm_to_rad_s(6000.0)
    t_lock = inertia * w_in / torque  # ω_c2 = T t / J reaches ω_in
    w_f = 0.5 * inertia * w_in**2  # T·ω_in·t* − ½Jω_in²
    m = r.metrics
    assert bool(m.locked)
    assert float(m.engagement_time_s) == pytest.approx(t_lock, rel=2e-5)
    assert float(m.friction_work_J) == pytest.approx(w_f, rel=2e-5)
    assert float(m.peak_torque_Nm) == pytest.approx(torque, rel=1e-3)
    # rigid acceleration while slipping
    h = r.history
    i = np.searchsorted(np.asarray(h.time_s), 0.5)
    assert float(h.speed_fan_rad_s[i]) == pytest.approx(torque * float(h.time_s[i]) / inertia, rel=1e-3)


@pytest.fixture(scope="module")
def sigmoid_run(params):
    return cj.simulate(params, "sigmoid", cj.SimConfig(thermal=False, save_dt_s=1e-4))


@pytest.mark.parametrize("model", ["governed", "ideal"])
@pytest.mark.parametrize("name", ["sigmoid", "linear"])
def test_energy_balance(params, model, name):
    """engine work = ΔKE + ΔPE + damping losses + fan load work + W_f, every term from
    its own accumulator; the kinetic and spring energies from the end states."""
    p = _replace(params, "engine", model=model)
    m = cj.simulate(p, name, cj.SimConfig(thermal=False, t_end_s=2.0)).metrics
    terms = [m.kinetic_energy_change_J, m.spring_energy_change_J, m.damping_loss_J, m.load_work_J, m.friction_work_J]
    assert all(float(x) > 0 for x in terms[2:])
    balance = float(m.engine_work_J) - sum(float(x) for x in terms)
    # the scheme conserves the discrete energy up to O(dt) boundary terms of the springs
    assert abs(balance) < 1e-7 * float(m.engine_work_J)
    # the fan's kinetic energy at 6000 r/min is part of the balance
    assert float(m.kinetic_energy_change_J) > 0.5 * 0.61 * cj.rpm_to_rad_s(6000.0) ** 2


def test_lockup_with_fan_at_input_speed(params, sigmoid_run):
    m = sigmoid_run.metrics
    w_in = cj.rpm_to_rad_s(6000.0)
    assert bool(m.locked) and bool(m.finite)
    assert float(m.final_fan_speed_rad_s) == pytest.approx(w_in, rel=1e-4)
    assert float(m.min_engine_speed_rad_s) > 0.99 * w_in  # the governor holds the input speed
    # momentum: the driven side and the fan cannot reach ω_in sooner than the largest torque
    # the clutch carries (μ_s·P_max·(2π/3)·N·(r2³ − r1³), Eq. 3) alone would bring them there;
    # the engagement time itself is checked against the reference in tests/test_reference.py
    c = params.clutch
    t_max = c.mu_static * c.pressure_max_Pa * (2 * np.pi / 3) * c.n_pairs * (c.radius_outer_m**3 - c.radius_inner_m**3)
    assert float(m.engagement_time_s) > (c.inertia_driven_kg_m2 + params.fan.inertia_kg_m2) * w_in / t_max


def test_no_chattering_after_lockup(sigmoid_run):
    h = sigmoid_run.history
    t = np.asarray(h.time_s)
    t_lock = float(sigmoid_run.metrics.engagement_time_s)
    after = t > t_lock + 0.01
    slip = np.asarray(h.speed_driving_rad_s - h.speed_driven_rad_s)[after]
    assert np.max(np.abs(slip)) < 1e-5  # stays stuck
    tf = np.asarray(h.friction_torque_Nm)[after]
    d = np.diff(tf)
    sign_changes = np.mean(np.sign(d[1:]) != np.sign(d[:-1]))
    # a chattering law flips every step; the physical shaft ringing here is slower than 1/20 steps
    assert sign_changes < 0.05
    # while locked the transmitted torque settles to the fan load at the final speed
    assert tf[-1] == pytest.approx(526.45, rel=0.01)


@pytest.fixture(scope="module")
def hard_reference(params):
    p = _replace(params, "clutch", lock_tolerance_rad_s=1e-4)
    return p, cj.simulate_hard_switch(p, "sigmoid", cj.SimConfig(thermal=False, dt_s=5e-5, t_end_s=1.3))


# The convergence of every metric to the hard switch (first order, with bounds derived from
# the scheme) is in tests/test_reference.py; here: the corner width and the locked torque.


def test_wide_smoothing_lets_the_clutch_creep(hard_reference):
    """With a wide corner (ε = 1e-2) the friction torque stays just below the capacity
    when the torque needed to stay locked is close to it (right after lock-up the shaft
    torques still carry the sliding torque): the slip creeps above Δω and lock-up is late.
    The error falls by orders of magnitude with ε (default 1e-4)."""
    p, ref = hard_reference
    err = {}
    for eps in (1e-2, 1e-4):
        m = cj.simulate(p, "sigmoid", cj.SimConfig(thermal=False, dt_s=1e-4, t_end_s=1.3, lockup_smoothing=eps)).metrics
        err[eps] = abs(float(m.engagement_time_s) - ref["engagement_time_s"]) / ref["engagement_time_s"]
        assert abs(float(m.friction_work_J) - ref["friction_work_J"]) < 1e-4 * ref["friction_work_J"]
    assert err[1e-2] > 1e-2 and err[1e-4] < 1e-4


def test_hard_reference_locks_and_matches_constraint_torque(hard_reference, params):
    p, ref = hard_reference
    assert ref["locked"]
    r = cj.simulate(p, "sigmoid", cj.SimConfig(thermal=False, dt_s=5e-5, t_end_s=1.3, save_dt_s=5e-5))
    t_lock = ref["engagement_time_s"]
    sel = ref["time_s"] > t_lock + 0.02
    ours = np.interp(ref["time_s"][sel], np.asarray(r.history.time_s), np.asarray(r.history.friction_torque_Nm))
    assert np.max(np.abs(ours - ref["friction_torque_Nm"][sel])) < 0.01 * np.max(np.abs(ref["friction_torque_Nm"][sel]))


def test_natural_periods_two_inertias(params):
    p = _replace(params, "engine", model="ideal")
    per = cj.natural_periods_s(p)
    # locked, ideal source: c1+c2 between a fixed engine (k_ec) and the fan (k_cv)
    k1, k2 = float(p.shafts.input_stiffness_Nm_rad), float(p.shafts.output_stiffness_Nm_rad)
    i_c = float(p.clutch.inertia_driving_kg_m2 + p.clutch.inertia_driven_kg_m2)
    i_2, i_v = float(p.clutch.inertia_driven_kg_m2), float(p.fan.inertia_kg_m2)
    kmat = np.array([[k1 + k2, -k2], [-k2, k2]])
    lam = np.linalg.eigvals(np.diag([1 / i_c, 1 / i_v]) @ kmat)
    assert sorted(per["locked"]) == pytest.approx(sorted(2 * math.pi / np.sqrt(lam)), rel=1e-12)
    gov = cj.natural_periods_s(params)
    # governed, slipping: the driven side is a free-free pair, mode sqrt(k(1/I_c2 + 1/I_v))
    assert 2 * math.pi / math.sqrt(k2 * (1 / i_2 + 1 / i_v)) in [pytest.approx(x, rel=1e-9) for x in gov["slipping"]]


def test_time_step_check(params):
    shortest = min(sum(cj.natural_periods_s(params).values(), []))
    with pytest.raises(cj.ParameterError, match="does not resolve the shortest shaft period"):
        cj.simulate(params, "sigmoid", cj.SimConfig(thermal=False, dt_s=shortest / 5, t_end_s=0.01, save_dt_s=0.01, jerk_filter_s=0.01))
    with pytest.warns(cj.StepWarning, match="steps per shortest shaft period"):
        cj.check_step(params, shortest / 20)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert cj.check_step(params, cj.SimConfig(thermal=False)) > 30  # the default step resolves the modes


def test_decimated_history_shape(params):
    r = cj.simulate(params, "linear", cj.SimConfig(thermal=False, t_end_s=0.2055, save_dt_s=1e-2))
    n = len(np.asarray(r.history.time_s))
    assert n == 21  # t = 0 plus 20 saved blocks; the 5.5 ms tail is stepped but not saved
    assert float(r.history.time_s[-1]) == pytest.approx(0.2)
    assert float(r.history.pressure_Pa[0]) == 0.0


@pytest.mark.parametrize(
    "sub,field,value,dt",
    [("shafts", "input_damping_Nms_rad", 1e4, 1e-4), ("shafts", "output_damping_Nms_rad", 1e4, 1e-4), ("engine", "governor_kp_Nms_rad", 1e3, 2e-3)],
)
def test_damping_that_the_explicit_step_cannot_carry_is_an_error(params, sub, field, value, dt):
    p = cj.validate(_replace(params, sub, **{field: value}))  # inside the valid range: only the step is wrong
    with pytest.raises(cj.ParameterError, match=f"{sub}.{field} = {value:g} is too large for dt_s = {dt:g}"):
        cj.simulate(p, "sigmoid", cj.SimConfig(thermal=False, t_end_s=0.01, dt_s=dt, save_dt_s=dt, jerk_filter_s=2 * dt))


def test_the_explicit_damping_limit_is_exact(params):
    """The step check's damping rule dt·c/I < 1 at its bound: c with dt·c/I == 1.0 exactly
    (750 N·m·s/rad for the governor at dt = 2 ms on the 1.5 kg·m² engine) is refused, the next
    float below it is not refused by that rule (the shaft-period rule may still refuse dt)."""
    dt, kp = 2e-3, 750.0
    assert dt * kp * (1 / float(params.engine.inertia_kg_m2)) == 1.0
    with pytest.raises(cj.ParameterError, match="engine.governor_kp_Nms_rad = 750 is too large"):
        check_step(_replace(params, "engine", governor_kp_Nms_rad=kp), dt)
    below = _replace(params, "engine", governor_kp_Nms_rad=float(np.nextafter(kp, 0.0)))
    with pytest.raises(cj.ParameterError) as err:
        check_step(below, dt)
    assert "governor_kp" not in str(err.value) and "shortest shaft period" in str(err.value)


def test_the_steps_per_period_limits_are_exact(params):
    """check_step at its documented bounds: 10 steps per shortest period is accepted (with the
    accuracy warning), a step one float longer is refused; 30 steps is accepted without a
    warning, one float longer warns. The steps are chosen so that period/dt is exactly 10.0
    and 30.0 in floating point."""
    periods = cj.natural_periods_s(params)
    shortest = min(periods["slipping"] + periods["locked"])

    def exact(n):
        dt = shortest / n
        while shortest / dt != n:
            dt = float(np.nextafter(dt, math.inf if shortest / dt > n else 0.0))
        return dt

    at10, at30 = exact(10.0), exact(30.0)
    with pytest.warns(cj.StepWarning):
        assert check_step(params, at10) == 10.0
    with pytest.raises(cj.ParameterError, match="does not resolve the shortest shaft period"):
        check_step(params, float(np.nextafter(at10, math.inf)))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert check_step(params, at30) == 30.0
    with pytest.warns(cj.StepWarning):
        check_step(params, float(np.nextafter(at30, math.inf)))
