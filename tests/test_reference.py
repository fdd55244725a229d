"""Every driveline metric of :func:`clutchjax.sim.simulate` against the independent hard-switch
reference (:mod:`clutchjax.sim.reference`: RK4, exact lock-up and unlock instants, its own friction,
fan, engine and metric code), and closed forms for the metrics that have one.

How the tolerances are derived. The library's step is first order in dt = h with a smoothed
lock-up (docs/MODEL.md §1): its error in a metric q is e(h) = C·h + O(h²). The reference is RK4
with the switches located to 1e-12 s; its own error at its step 1e-4 s is checked below to be
under 5 % of every bound (3.5 % at most, for the peak jerk's time), so the difference library − reference is the library's error. Each
metric is run at h = 2e-4 s and h/2 = 1e-4 s and checked twice:

* a bound |e(h)| ≤ C·h with C from the physics of the scheme, never from a measured error
  (:func:`bounds`): the scheme's trajectory lags the exact one by less than one step (the
  friction torque uses the slip at the start of the step, a switch is resolved within one step,
  the semi-implicit update of a twist uses the speed at the end of the step), so a quantity q is
  off by at most one step of its largest rate, C = max|dq/dt| over the run (read off the
  reference's step-end histories): a time by h, a speed ω by h·max|ω̇|, a work by h·max|power|,
  an energy by h·max|its rate|. The metrics sampled at the lock-up instant have bounds of their
  own, derived next to them;
* the order: where the error is not at round-off level (above 1e-3 of its bound), it must halve
  with the step, e(h/2)/e(h) in [0.3, 0.7] (first order, with room for an O(h²) part of up to
  about a fifth of the first-order one).

A wrong law (friction, fan, engine) shows in both: the error stops halving (a bias does not shrink
with h) and, unless it is smaller than one step's worth of change, exceeds the bound.
"""

import ast
import dataclasses
import math
from pathlib import Path

import jax
import numpy as np
import pytest

import clutchjax as cj

H = 2e-4  # the coarse library step [s]; every library run is repeated at H/2
H_REF = 1e-4  # the reference's step [s]
T_END = {"sigmoid": 1.2, "exponential": 0.9}  # past lock-up (1.11 s and 0.78 s)
STRATEGIES = tuple(T_END)
MODELS = ("governed", "ideal")

# The metrics with a one-step bound C·h (see bounds()) whose error must also halve with h.
FIRST_ORDER = (
    "engagement_time_s",
    "response_time_s",
    "friction_work_J",
    "final_slip_rad_s",
    "final_fan_speed_rad_s",
    "final_engine_speed_rad_s",
    "min_engine_speed_rad_s",
    "engine_work_J",
    "damping_loss_J",
    "load_work_J",
    "kinetic_energy_change_J",
    "spring_energy_change_J",
    "energy_residual_J",
)


def _replace(params, sub, **kw):
    return dataclasses.replace(params, **{sub: dataclasses.replace(getattr(params, sub), **kw)})


def _config(h, t_end):
    return cj.SimConfig(thermal=False, dt_s=h, t_end_s=t_end)


def _library(params, profile, h, t_end, initial_state=None):
    """One library run. The initial state is always passed explicitly, so that every run of a
    profile type and step shares one compiled program (the default state is a separate one)."""
    config = _config(h, t_end)
    start = cj.initial_state(params, config) if initial_state is None else initial_state
    return cj.simulate(params, profile, config, initial_state=start)


def _reference(params, profile, t_end, initial_state=None, h=H_REF):
    return cj.simulate_hard_switch(params, profile, _config(h, t_end), initial_state=initial_state)


# -- closed forms written here from docs/MODEL.md (independent of both implementations)


def _mu(clutch, slip):
    """Eq. 4."""
    return clutch.mu_coulomb + (clutch.mu_static - clutch.mu_coulomb) * math.exp(-((abs(slip) / clutch.stribeck_speed_rad_s) ** clutch.stribeck_exponent))


def _factor(clutch):
    """(2π/3)·N·(r2³ − r1³) of Eq. 3 [m³]."""
    return 2.0 * math.pi / 3.0 * clutch.n_pairs * (clutch.radius_outer_m**3 - clutch.radius_inner_m**3)


def _rate(x, h=H_REF):
    """The largest |dx/dt| of a step-end history (finite differences) [unit of x per s]."""
    return float(np.max(np.abs(np.diff(np.asarray(x, dtype=float))))) / h


def bounds(ref, params, h):
    """The tolerance of each metric for a library run at step ``h``, from the reference ``ref``."""
    c = params.clutch
    power_f = np.abs(ref["friction_torque_Nm"] * ref["slip_rad_s"])
    power_e = np.abs(ref["engine_torque_Nm"] * ref["speed_engine_rad_s"])
    power_l = np.abs(ref["fan_load_Nm"] * ref["speed_fan_rad_s"])
    b = {
        # a switch or a crossing is resolved within one step of the library
        "engagement_time_s": h,
        "response_time_s": h,
        # the peak sits at the lock-up: the library reports the end of the step that holds it,
        # one step either side of its own lock-up instant, itself within h of the reference's
        "peak_torque_time_s": 2 * h,
        "friction_work_J": h * float(np.max(power_f)),
        "engine_work_J": h * float(np.max(power_e)),
        "damping_loss_J": h * float(np.max(ref["damping_power_W"])),
        "load_work_J": h * float(np.max(power_l)),
        "kinetic_energy_change_J": h * _rate(ref["kinetic_energy_J"]),
        # the semi-implicit twist update conserves a shadow of the spring energy that differs
        # from ½kφ² by h/2·(spring power) at each end of the run: so does the energy balance
        "spring_energy_change_J": h * _rate(ref["spring_energy_J"]),
        "energy_residual_J": h * _rate(ref["spring_energy_J"]),
        "final_slip_rad_s": h * _rate(ref["slip_rad_s"]),
        "final_fan_speed_rad_s": h * _rate(ref["speed_fan_rad_s"]),
        "final_engine_speed_rad_s": h * _rate(ref["speed_engine_rad_s"]),
        "min_engine_speed_rad_s": h * _rate(ref["speed_engine_rad_s"]),
        # no time stepping enters T_c(t = 0): both evaluate Eq. 3-4 at P(0) and the input slip
        "initial_torque_Nm": 1e-12 * max(ref["initial_torque_Nm"], 1.0),
    }
    if not math.isnan(ref["engagement_time_s"]):
        b["peak_torque_Nm"] = _peak_torque_bound(ref, c, h)
    return b


def _peak_torque_bound(ref, clutch, h):
    """The library's sliding torque at the start of its last sliding step is T_c(s, P) with the
    slip s still up to two steps of slip rate from zero (the lock step starts within one step's
    slip of zero, the step before within two), and at a pressure up to three steps off (two
    steps, plus the library's own lock-up error of at most one): the deficit against the
    reference's μ_s·P(t_lock)·factor."""
    t_lock, p_lock = ref["engagement_time_s"], ref["lockup_pressure_Pa"]
    slip = 2 * h * _rate(ref["slip_rad_s"])
    stribeck = (_mu(clutch, 0.0) - _mu(clutch, slip)) * p_lock * _factor(clutch)
    i = int(round(t_lock / H_REF))
    p_rate = abs(ref["pressure_Pa"][i + 1] - ref["pressure_Pa"][i - 1]) / (2 * H_REF)
    return stribeck + clutch.mu_static * _factor(clutch) * p_rate * 3 * h


# -- 1. independence


def test_reference_does_not_import_the_physics_it_checks():
    """The reference must not share the laws under test: parse its imports."""
    tree = ast.parse((Path(cj.__file__).parent / "sim" / "reference.py").read_text())
    layers = {"model", "sim", "io", "studies", "report", "cli"}  # a layer names no law: the module after it does
    forbidden = {"friction", "fan", "engine", "driveline", "simulate", "metrics", "thermal"}
    imported = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            module = (node.module or "").split(".")
            if node.level > 0 or module[0] == "clutchjax":
                parts = [p for p in (module[1:] if module[0] == "clutchjax" else module) if p not in layers]
                imported.update(parts[:1])
                if not parts or parts == [""]:  # "from . import x" or "from clutchjax import x"
                    imported.update(a.name for a in node.names)
        elif isinstance(node, ast.Import):
            for a in node.names:
                parts = a.name.split(".")
                if parts[0] == "clutchjax":
                    imported.update([p for p in parts[1:] if p not in layers][:1] or ["clutchjax"])
    assert imported, "no clutchjax import found: the parser missed them"
    assert not imported & forbidden, f"reference.py imports {sorted(imported & forbidden)}"
    assert not imported - {"config", "params", "pressure"}, f"reference.py imports {sorted(imported)}; allowed: config, params, pressure"


def test_the_laws_agree_pointwise(params):
    """Each law of the library (Eq. 3-6, the engine's limit and governor) equals the
    reference's own implementation at the points where laws go wrong: zero and negative slip,
    a Stribeck exponent of 2, both sides of the fan's cut-in and of the zero of its curve (the
    floor at 0: the curve gives −0.015 N·m at the cut-in), negative fan speeds, an engine
    below and above its rated speed, the governor on both clips. Round-off tolerance."""
    from clutchjax.model.engine import governor_torque_Nm, torque_limit_Nm
    from clutchjax.sim.reference import ReferenceModel

    f = params.fan
    omega_0 = cj.rpm_to_rad_s(f.reference_speed_rpm)
    cut_in = f.cut_in_ratio * omega_0
    zero = f.load_rate * omega_0 * math.log(f.load_offset_Nm / f.load_scale_Nm)  # where a·exp(ω/(bω_0)) = c
    assert cut_in < zero < cut_in + 0.1
    fan_speeds = [0.0, 50.0, cut_in - 1e-9, cut_in, 0.5 * (cut_in + zero), zero + 0.01, 300.0, 628.3, 950.0]
    fan_speeds += [-w for w in fan_speeds if w]
    for exponent in (1.0, 2.0):
        p = _replace(params, "clutch", stribeck_exponent=exponent)
        m = ReferenceModel(p, cj.strategy("sigmoid"), _config(H, 1.0))
        for w in fan_speeds:
            assert _value(cj.fan_load_Nm(p.fan, w)) == pytest.approx(m.fan_load(w), rel=1e-12, abs=1e-12), w
        for pressure in (0.0, 3e5, 1e6):
            assert _value(cj.capacity_Nm(p.clutch, pressure)) == pytest.approx(m.capacity(pressure), rel=1e-12, abs=1e-12)
            for slip in (-600.0, -24.9, -1e-3, 0.0, 1e-3, 10.0, 24.9, 100.0, 600.0):
                assert _value(cj.sliding_torque_Nm(p.clutch, pressure, slip)) == pytest.approx(m.sliding_torque(pressure, slip), rel=1e-12, abs=1e-12)
        w_set = m.w_set
        for w_e in (0.5 * w_set, w_set - 5.0, w_set, w_set + 5.0, 1.5 * w_set):
            assert _value(torque_limit_Nm(p.engine, w_e)) == pytest.approx(m.torque_limit(w_e), rel=1e-12)
            for x_i in (0.0, 100.0, 900.0, 2000.0):
                assert _value(governor_torque_Nm(p.engine, w_e, x_i)) == pytest.approx(m.engine_torque(w_e, x_i), rel=1e-12, abs=1e-12), (w_e, x_i)


# -- 2. every metric of two of the paper's strategies, both engine models, against the reference


@pytest.fixture(scope="module")
def case(params):
    """(params, reference, library at H, library at H/2) per (strategy, model), computed once."""
    cache = {}

    def get(strategy, model):
        if (strategy, model) not in cache:
            p = _replace(params, "engine", model=model)
            t_end = T_END[strategy]
            cache[strategy, model] = (p, _reference(p, strategy, t_end), _library(p, strategy, H, t_end), _library(p, strategy, H / 2, t_end))
        return cache[strategy, model]

    return get


CASES = [(s, m) for s in STRATEGIES for m in MODELS]


def _value(x):
    return float(np.asarray(x))


def _bound_failures(p, ref, results, keys, steps=(H, H / 2), unbounded=()):
    """Where |library − reference| exceeds its bound at either step, or the error does not
    halve (``unbounded``: keys checked for the halving only)."""
    failures = []
    for key in keys:
        errors = [_value(getattr(r.metrics, key)) - float(ref[key]) for r in results]
        tol = [bounds(ref, p, h)[key] for h in steps]
        for h, e, bound in zip(steps, errors, tol):
            if key not in unbounded and not abs(e) <= bound:
                failures.append(f"{key}: error {e:.3e} at dt {h:g} exceeds its bound {bound:.3e}")
        if key in FIRST_ORDER and abs(errors[0]) > 1e-3 * tol[0]:
            ratio = errors[1] / errors[0]
            if not 0.3 <= ratio <= 0.7:
                failures.append(f"{key}: error {errors[0]:.3e} at dt {steps[0]:g}, {errors[1]:.3e} at {steps[1]:g}: ratio {ratio:.3f}, not first order")
    return failures


@pytest.mark.parametrize("strategy,model", CASES)
def test_every_metric_within_one_step_and_first_order(case, strategy, model):
    """All metrics with a one-step bound (and the peak torque's), and the halving of the error."""
    p, ref, coarse, fine = case(strategy, model)
    assert ref["locked"] and bool(coarse.metrics.locked) and bool(fine.metrics.locked)
    assert len(ref["lock_times_s"]) == 1 and not ref["unlock_times_s"]  # one clean lock-up
    failures = _bound_failures(p, ref, (coarse, fine), list(bounds(ref, p, H)))
    assert not failures, "\n".join(failures)


def _jerk_bounds(ref, coarse, fine, tau):
    """Bounds of the peak sensor jerk at H and H/2. The jerk sits τ after the lock-up and its
    error has no simple rate; its first-order part is taken from the library's own step
    halving (Richardson: e(h/2) ≈ q(h) − q(h/2), e(h) ≈ 2(q(h) − q(h/2))), plus the part of
    second order that sampling adds: the peak of Δa·g(t), g(t) = t·e^(−t/τ)/τ² (the sensor's
    response to the jump Δa of the acceleration at lock-up), is read at the step ends, which
    lowers it by up to h²/(8τ²) of itself (g'' = −g/τ² at the peak, read up to h/2 away), and
    the library spreads the jump over one step, which lowers it by up to h²/(24τ²) (the mean
    of g over a window h): h²/(6τ²) together."""
    change = abs(_value(coarse.metrics.peak_jerk_rad_s3) - _value(fine.metrics.peak_jerk_rad_s3))
    sampling = [ref["peak_jerk_rad_s3"] * h**2 / (6 * tau**2) for h in (H, H / 2)]
    return 2 * change + sampling[0] + sampling[1], change + sampling[0] + sampling[1]


@pytest.mark.parametrize("strategy,model", CASES)
def test_peak_jerk_matches_the_reference(case, strategy, model):
    """The sensor jerk's magnitude (default suite) and its time, and the raw jerk's 1/dt spike."""
    p, ref, coarse, fine = case(strategy, model)
    tau = _config(H, 1.0).jerk_filter_s
    jerk_tol = _jerk_bounds(ref, coarse, fine, tau)
    delta_a = abs(ref["lockup_driven_accel_after_rad_s2"] - ref["lockup_driven_accel_before_rad_s2"])
    raw_ref = np.diff(np.concatenate([[0.0], ref["speed_driven_rad_s"]]), 2) / H_REF**2  # raw_ref[k] is centred on t_k
    t = ref["time_s"][:-1]
    smooth = np.max(np.abs(raw_ref[(np.abs(t - ref["engagement_time_s"]) > 2 * H_REF) & (t > 2 * H_REF)]))
    first = ref["speed_driven_rad_s"][1] / H_REF  # the mean acceleration of the first step: the spike at t = 0 is first/h
    for h, r, tol in zip((H, H / 2), (coarse, fine), jerk_tol):
        m = r.metrics
        assert abs(_value(m.peak_jerk_rad_s3) - ref["peak_jerk_rad_s3"]) <= tol, (h, _value(m.peak_jerk_rad_s3), ref["peak_jerk_rad_s3"], tol)
        # The time: the library feeds the sensor the step-mean acceleration (a delay of h/2)
        # and reports the end of the step (up to h more), after its own lock-up (within h of
        # the reference's). Stated robustly: near the library's peak time the reference's
        # jerk comes within the jerk tolerance of its peak (two maxima of nearly equal height
        # may trade places).
        near = np.abs(ref["time_s"] - _value(m.peak_jerk_time_s)) <= 2.5 * h
        assert np.max(np.abs(ref["jerk_rad_s3"][near])) >= ref["peak_jerk_rad_s3"] - tol, (h, _value(m.peak_jerk_time_s), ref["peak_jerk_time_s"])
        # The raw second difference: the lock-up falls at a fraction θ of a step, so the step
        # means of the acceleration jump by θ·Δa and (1 − θ)·Δa on two successive steps: a
        # spike of max(θ, 1 − θ)·|Δa|/h, in [|Δa|/(2h), |Δa|/h], give or take the smooth
        # third derivative elsewhere (at most ``smooth``); the run's first step adds first/h.
        lo, hi = max(delta_a / (2 * h), first / h) - smooth, max(delta_a / h, first / h) + smooth
        assert lo <= _value(m.peak_raw_jerk_rad_s3) <= hi, (h, _value(m.peak_raw_jerk_rad_s3), lo, hi)
        # The sign: the saved jerk history has the reference's sign wherever the reference's
        # jerk is above half its peak (the lock-up's jerk is a deceleration's onset: negative);
        # the metric is a magnitude and would not see a sensor whose output changed sign.
        t_saved, j_saved = np.asarray(r.history.time_s), np.asarray(r.history.jerk_rad_s3)
        j_ref = np.interp(t_saved, ref["time_s"], ref["jerk_rad_s3"])
        strong = np.abs(j_ref) > 0.5 * ref["peak_jerk_rad_s3"]
        assert strong.sum() >= 2 and np.all(np.sign(j_saved[strong]) == np.sign(j_ref[strong])), (j_saved[strong], j_ref[strong])
    assert max(delta_a / (2 * H_REF), first / H_REF) - smooth <= ref["peak_raw_jerk_rad_s3"] <= max(delta_a / H_REF, first / H_REF) + smooth


@pytest.mark.parametrize("strategy,model", CASES)
def test_the_reference_is_converged(case, strategy, model):
    """The reference's own error at its step is far below every bound: RK4 is at least second
    order even at the non-smooth points it does not locate, so its error at H_REF is at most
    a third of its change from 2·H_REF."""
    p, ref, coarse, fine = case(strategy, model)
    ref2 = _reference(p, strategy, T_END[strategy], h=2 * H_REF)
    tol = bounds(ref, p, H / 2)
    tol["peak_jerk_rad_s3"] = _jerk_bounds(ref, coarse, fine, _config(H, 1.0).jerk_filter_s)[1]
    tol["peak_jerk_time_s"] = H / 2
    for key, bound in tol.items():
        own = abs(float(ref2[key]) - float(ref[key])) / 3
        assert own <= 0.05 * bound or own <= 1e-9 * abs(float(ref[key])), (key, own, bound)


# -- 3. closed forms


def test_initial_torque_closed_form(params, case):
    """T_c at t = 0 is Eq. 3-4 at P(0) and the full input slip ω_in (docs/MODEL.md §4): the
    Coulomb μ there with the default Stribeck speed, a visible Stribeck term with a wide one
    and a square exponent (which tests γ1 and γ2)."""
    w_in = cj.rpm_to_rad_s(params.engine.speed_rpm)
    p_0 = 1e6 / (1 + math.exp(5.0))  # the sigmoid's P(0)
    for model in MODELS:
        p, ref, coarse, fine = case("sigmoid", model)
        expected = _mu(p.clutch, w_in) * p_0 * _factor(p.clutch)
        assert expected == pytest.approx(p.clutch.mu_coulomb * p_0 * _factor(p.clutch), rel=1e-9)  # exp(−25) is nothing
        for value in (ref["initial_torque_Nm"], _value(coarse.metrics.initial_torque_Nm), _value(fine.metrics.initial_torque_Nm)):
            assert value == pytest.approx(expected, rel=1e-12)
    p = _replace(params, "clutch", stribeck_speed_rad_s=600.0, stribeck_exponent=2.0)
    expected = (p.clutch.mu_coulomb + (p.clutch.mu_static - p.clutch.mu_coulomb) * math.exp(-((w_in / 600.0) ** 2))) * p_0 * _factor(p.clutch)
    assert expected > 1.05 * p.clutch.mu_coulomb * p_0 * _factor(p.clutch)
    assert _value(_library(p, "sigmoid", H / 2, T_END["sigmoid"]).metrics.initial_torque_Nm) == pytest.approx(expected, rel=1e-12)
    assert _reference(p, "sigmoid", 1e-3)["initial_torque_Nm"] == pytest.approx(expected, rel=1e-12)


def _response_closed_form(p, pressure_integral, pressure_rate):
    """When ω_c2 reaches the response speed, to first order in the small effects. Until then
    the slip exceeds 0.9·ω_in (μ is the Coulomb μ_c to exp(−23)) and the fan is below its
    cut-in (no load), so the driven discs and the fan, J = I_c2 + I_v, take the friction
    torque F = μ_c·factor·P(t) minus the bearing drag c·ω, c = c_c2 + c_v:
    ω_cm = (G − (c/J)∫G)/J with G = ∫F. The driven disc leads the common speed by
    (I_v/J)·φ̇_cv, and the output shaft follows the slowly varying F quasi-statically,
    φ_cv = (I_v/J)·F/k_cv: ω_c2 = ω_cm + (I_v/J)²·Ḟ/k_cv. Neglected: the shaft's ringing
    from the start, (I_v/J)²·Ḟ(0)/k_cv ≈ 0.44 rad/s for the exponential, damped by e^(−ζΩt)
    (ζΩ = 41 1/s: 3e-3 at its response at 0.14 s, e^(−18) at the sigmoid's 0.45 s), the drag's
    second order (c·t/J)² ≈ 3e-6 of the speed, and (c_cv/k_cv)·F̈/Ḟ ≈ 1e-3 of the shaft
    term. Returns t solving ω_c2(t) = 0.1·ω_in."""
    c, f = p.clutch, p.fan
    j = c.inertia_driven_kg_m2 + f.inertia_kg_m2
    drag = c.damping_driven_Nms_rad + f.damping_Nms_rad
    scale = c.mu_coulomb * _factor(c)
    target = 0.1 * cj.rpm_to_rad_s(p.engine.speed_rpm)

    def speed(t):
        grid = np.linspace(0.0, t, 20001)
        g = scale * pressure_integral(grid)
        integral = np.sum(0.5 * (g[1:] + g[:-1]) * np.diff(grid))
        return (g[-1] - drag / j * integral) / j + (f.inertia_kg_m2 / j) ** 2 * scale * pressure_rate(t) / p.shafts.output_stiffness_Nm_rad - target

    lo, hi = 0.0, 1.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if speed(mid) < 0 else (lo, mid)
    return 0.5 * (lo + hi)


def test_response_time_closed_form(params, case):
    """The response time of the sigmoid and the exponential strategy against the two-inertia
    closed form; tolerance 1e-5 s, five times the largest neglected term (the exponential's
    leftover ringing, 1.3e-3 rad/s at ω̇ = 770 rad/s²: 2e-6 s; the drag's second order gives
    7e-7 s at the sigmoid's 0.45 s)."""
    p_max = params.clutch.pressure_max_Pa
    sig = cj.Sigmoid()
    r, m0 = sig.rate_per_s, sig.midpoint_s
    rate = cj.Exponential().rate_per_s
    forms = {
        "sigmoid": (
            lambda t: p_max / r * (np.logaddexp(0.0, r * (t - m0)) - np.logaddexp(0.0, -r * m0)),
            lambda t: r * p_max / (1 + math.exp(-r * (t - m0))) * (1 - 1 / (1 + math.exp(-r * (t - m0)))),
        ),
        "exponential": (lambda t: p_max * (t - (1 - np.exp(-rate * t)) / rate), lambda t: p_max * rate * math.exp(-rate * t)),
    }
    for strategy, (integral, derivative) in forms.items():
        expected = _response_closed_form(params, integral, derivative)
        p, ref, coarse, fine = case(strategy, "governed")
        for value in (ref["response_time_s"], _value(coarse.metrics.response_time_s), _value(fine.metrics.response_time_s)):
            assert value == pytest.approx(expected, abs=1e-5), (strategy, value, expected)


@pytest.mark.parametrize("strategy,model", CASES)
def test_peak_torque_is_the_capacity_at_lockup(case, strategy, model):
    """Under the hard switch the largest |T_f| is the sliding torque as the slip reaches zero:
    the capacity μ_s·P(t_lock)·factor of Eq. 5, at t_lock. The library's |T_f| is clipped to
    T_c(s) ≤ μ_s·P·factor at every step, so it never exceeds the capacity at P_max."""
    p, ref, coarse, fine = case(strategy, model)
    t_lock = ref["engagement_time_s"]
    capacity = p.clutch.mu_static * ref["lockup_pressure_Pa"] * _factor(p.clutch)
    assert ref["peak_torque_Nm"] == pytest.approx(capacity, rel=1e-9)
    assert ref["peak_torque_time_s"] == t_lock
    for r in (coarse, fine):
        assert _value(r.metrics.peak_torque_Nm) <= p.clutch.mu_static * p.clutch.pressure_max_Pa * _factor(p.clutch) * (1 + 1e-12)



@pytest.mark.parametrize("strategy,model", CASES)
def test_continuous_peak_torque_is_the_capacity_at_the_lockup_instant(case, strategy, model):
    """The continuous form of the peak torque carries the sliding torque on to the library's
    own lock-up instant, so it approaches the reference's capacity μ_s·P(t_lock)·factor from
    the sampled peak's side: never below the sampled peak, and at each step at least as close
    to the capacity as the sampled peak; first order in the step, with the sampled peak's bound."""
    p, ref, coarse, fine = case(strategy, model)
    capacity = p.clutch.mu_static * ref["lockup_pressure_Pa"] * _factor(p.clutch)
    errors = []
    for r, h in ((coarse, H), (fine, H / 2)):
        sampled, continuous = _value(r.metrics.peak_torque_Nm), _value(r.metrics.peak_torque_continuous_Nm)
        assert continuous >= sampled
        assert abs(continuous - capacity) <= abs(sampled - capacity) + 1e-9 * capacity
        assert abs(continuous - capacity) <= _peak_torque_bound(ref, p.clutch, h)
        errors.append(abs(continuous - capacity))
    print(f"{strategy}/{model}: |continuous - capacity| {errors[0]:.4g} at H, {errors[1]:.4g} at H/2 N·m")
    assert errors[1] <= 0.6 * errors[0] + 1e-9 * capacity

def test_jerk_magnitude_closed_form(case):
    """The sensor's response to the jump Δa of ω̇_c2 at lock-up peaks at |Δa|/(e·τ)
    (docs/MODEL.md §4). The sensor jerk is J = g * (dω̇_c2/dt) with g(t) = t·e^(−t/τ)/τ² ≥ 0,
    ∫g = 1: the jump gives Δa·g(t − t_lock), and the smooth rest of dω̇_c2/dt (the shaft
    ringing) moves the peak by at most its largest value near the lock-up, which the
    reference's raw second difference away from the lock-up step measures."""
    for strategy in STRATEGIES:
        p, ref, coarse, fine = case(strategy, "governed")
        tau = _config(H, 1.0).jerk_filter_s
        delta_a = abs(ref["lockup_driven_accel_after_rad_s2"] - ref["lockup_driven_accel_before_rad_s2"])
        raw = np.diff(np.concatenate([[0.0], ref["speed_driven_rad_s"]]), 2) / H_REF**2
        t = ref["time_s"][:-1]
        away = np.abs(t - ref["engagement_time_s"])
        smooth = np.max(np.abs(raw[(away > 2 * H_REF) & (away < 10 * tau)]))
        closed = delta_a / (math.e * tau)
        assert smooth < 0.3 * closed  # the jump dominates: the closed form says something
        for value in (ref["peak_jerk_rad_s3"], _value(fine.metrics.peak_jerk_rad_s3)):
            assert abs(value - closed) <= smooth, (strategy, value, closed, smooth)


# -- 4. switching both ways, negative slip, the governor


def _history_error(result, ref, field):
    """max |library − reference| of a history field over the library's saved points (every
    saved time is a step end of the reference)."""
    t = np.asarray(result.history.time_s)
    idx = np.rint(t / H_REF).astype(int)
    return float(np.max(np.abs(np.asarray(getattr(result.history, field)) - ref[field][idx])))


def _check_scenario(p, profile, t_end, keys, initial_state=None):
    """The reference and the library at H and H/2 for one case, every metric of ``keys`` checked."""
    ref = _reference(p, profile, t_end, initial_state)
    results = tuple(_library(p, profile, h, t_end, initial_state) for h in (H, H / 2))
    failures = _bound_failures(p, ref, results, keys)
    assert not failures, "\n".join(failures)
    return ref, results


SCENARIO_KEYS = [k for k in FIRST_ORDER if k != "response_time_s"]
T_NEGATIVE = 0.19  # s: 10 ms after the first lock-up of the negative-slip case, 9 ms before it re-slips

# 0 → P_max in 0.2 s, held, then down to 0.1 MPa within 20 ms from 0.8 s (knots on step ends)
DROP = cj.Tabulated(np.array([0.0, 0.2, 0.8, 0.82, 2.0]), np.array([0.0, 1e6, 1e6, 1e5, 1e5]))


def test_unlocking_after_lockup(params):
    """After lock-up the pressure falls until the capacity μ_s·P·factor is below the torque
    needed to stay locked (480 N·m at 0.812 s: the fan's 535 N·m load at 632 rad/s less what
    its slowing down gives back): the clutch unlocks (Eq. 5) and slips on, the slip growing to
    98 rad/s by 1 s. The library and the reference both unlock, at the same time and into the
    same slip."""
    ref, (coarse, fine) = _check_scenario(params, DROP, 1.0, SCENARIO_KEYS + ["peak_torque_Nm"])
    assert len(ref["lock_times_s"]) == 1 and len(ref["unlock_times_s"]) == 1
    t_lock, t_unlock = ref["lock_times_s"][0], ref["unlock_times_s"][0]
    assert t_lock < 0.8 < t_unlock < 0.82 and ref["final_slip_rad_s"] > 50.0 and not ref["locked"]
    tol = params.clutch.lock_tolerance_rad_s
    for h, r in ((H, coarse), (H / 2, fine)):
        assert not bool(r.metrics.locked)
        t = np.asarray(r.history.time_s)
        slip = np.asarray(r.history.speed_driving_rad_s - r.history.speed_driven_rad_s)
        # held between lock-up and unlock, then slipping
        assert np.all(np.abs(slip[(t > t_lock + 0.01) & (t < t_unlock - h)]) < tol)
        unlock = t[np.argmax((t > t_lock + 0.01) & (np.abs(slip) > tol))]
        assert abs(unlock - t_unlock) <= 1e-3 + h  # the first saved point after the unlock
        # the slip along the way, within one step of its largest rate
        assert _history_error(r, ref, "speed_driven_rad_s") <= h * _rate(ref["speed_driven_rad_s"])


def _negative_slip_case(params):
    """The engine set to 4000 r/min, the driven discs and the fan spinning at 6000 r/min:
    slip −209 rad/s. The friction torque drives the engine side up (its governor, above the
    set speed, gives no torque and its integral falls to the floor 0) and brakes the fan."""
    p = _replace(params, "engine", speed_rpm=4000.0)
    start = cj.initial_state(p, _config(H, T_END["sigmoid"]))
    w = cj.rpm_to_rad_s(6000.0)
    fast = dataclasses.replace(start.driveline, speed_driven_rad_s=start.driveline.speed_driven_rad_s + w, speed_fan_rad_s=start.driveline.speed_fan_rad_s + w)
    return p, dataclasses.replace(start, driveline=fast)


def test_negative_slip(params):
    """Driven side faster than the driving side (an initial state): the friction torque
    changes sign with the slip, lock-up comes from below, and the governor's integral sits on
    its floor 0 while the engine is above its set speed (anti-windup, lower bound)."""
    p, start = _negative_slip_case(params)
    profile = cj.Sigmoid(rate_per_s=20.0, midpoint_s=0.15)  # 47 kPa at t = 0, 0.5 MPa at 0.15 s
    ref, (coarse, fine) = _check_scenario(p, profile, T_END["sigmoid"], SCENARIO_KEYS, start)
    assert ref["slip_rad_s"][0] < -200.0 and ref["friction_torque_Nm"][0] < 0.0 and ref["locked"]
    w_set = cj.rpm_to_rad_s(4000.0)
    assert np.max(ref["speed_engine_rad_s"]) > w_set + 20.0  # dragged above its set speed
    floor = ref["governor_integral_Nm"] == 0.0
    assert 0.2 < np.mean(floor) < 0.6  # on the floor for a while, then recovering
    for h, r in ((H, coarse), (H / 2, fine)):
        t = np.asarray(r.history.time_s)
        early = (t > 0) & (t < 0.1)
        assert np.all(np.asarray(r.history.friction_torque_Nm)[early] < 0.0)  # braking the driven side
        # the engine speed, through the overspeed and the governor's recovery from its floor
        assert _history_error(r, ref, "speed_engine_rad_s") <= h * _rate(ref["speed_engine_rad_s"])


def test_lockup_from_negative_slip(params):
    """The same engagement ended 10 ms after its first lock-up, which comes from negative slip
    (the re-slip after it comes 18 ms later): the engagement time is then that lock-up's,
    interpolated with the slip's sign. The governor, with the engine above its set speed all
    along, ends with its integral on the floor 0."""
    p, start = _negative_slip_case(params)
    profile = cj.Sigmoid(rate_per_s=20.0, midpoint_s=0.15)
    ref, results = _check_scenario(p, profile, T_NEGATIVE, ["engagement_time_s", "friction_work_J", "final_fan_speed_rad_s", "final_engine_speed_rad_s"], start)
    assert len(ref["lock_times_s"]) == 1 and not ref["unlock_times_s"] and ref["locked"]
    assert ref["slip_rad_s"][int(round(ref["engagement_time_s"] / H_REF)) - 1] < 0.0  # locked from below
    assert ref["final_governor_integral_Nm"] == 0.0
    for r in results:
        assert bool(r.metrics.locked) and _value(r.final_state.driveline.governor_integral_Nm) == 0.0


def test_mirrored_engagement_is_the_same_engagement(params, case):
    """Every law of the driveline is odd in the speeds (friction with the slip's sign, the fan
    load with the speed's, the dampers) and the ideal source holds whatever speed it starts
    with, so the sigmoid engagement with every speed and twist negated (slip −ω_in < 0, the
    driven side ahead of the driving side) is the same engagement mirrored: the same
    lock-up instant (found from negative slip), works, peaks and energies, to round-off, in
    both the library and the reference."""
    p, ref, _, fine = case("sigmoid", "ideal")
    config = _config(H / 2, T_END["sigmoid"])
    start = cj.initial_state(p, config)
    mirrored = dataclasses.replace(start, driveline=jax.tree_util.tree_map(lambda x: -x, start.driveline))
    lib = cj.simulate(p, "sigmoid", config, initial_state=mirrored).metrics
    ref_m = _reference(p, "sigmoid", T_END["sigmoid"], mirrored)
    assert ref_m["slip_rad_s"][0] == -ref["slip_rad_s"][0] < 0 and ref_m["friction_torque_Nm"][0] == -ref["friction_torque_Nm"][0] < 0
    same = ["engagement_time_s", "initial_torque_Nm", "peak_torque_Nm", "peak_torque_time_s", "friction_work_J", "peak_jerk_rad_s3", "peak_raw_jerk_rad_s3"]
    same += ["engine_work_J", "damping_loss_J", "load_work_J", "kinetic_energy_change_J", "spring_energy_change_J"]
    for key in same:
        assert _value(getattr(lib, key)) == pytest.approx(_value(getattr(fine.metrics, key)), rel=1e-9, abs=1e-9), key
        assert ref_m[key] == pytest.approx(ref[key], rel=1e-9, abs=1e-9), key
    for key in ("final_fan_speed_rad_s", "final_engine_speed_rad_s", "final_slip_rad_s"):
        assert _value(getattr(lib, key)) == pytest.approx(-_value(getattr(fine.metrics, key)), rel=1e-9, abs=1e-9), key
    assert bool(lib.locked) and ref_m["locked"]


@pytest.mark.parametrize("ki", [200.0, 3000.0])
def test_governor_integral_gain_sets_the_engine_speed_dip(params, case, ki):
    """The dip of the engine speed during the engagement depends on K_i (with the default
    940 N·m/rad: 2.1 rad/s; the reference predicts 5.8 rad/s at 200 and 1.4 at 3000): the
    library follows the reference within one step of the engine's acceleration, and the
    final integral state within one step of its rate K_i·|ω_set − ω_e|."""
    p = _replace(params, "engine", governor_ki_Nm_rad=ki)
    ref, (coarse, fine) = _check_scenario(p, "sigmoid", T_END["sigmoid"], ["min_engine_speed_rad_s", "final_engine_speed_rad_s", "engagement_time_s"])
    _, default, _, _ = case("sigmoid", "governed")
    w_set = cj.rpm_to_rad_s(params.engine.speed_rpm)
    dip, dip_default = w_set - ref["min_engine_speed_rad_s"], w_set - default["min_engine_speed_rad_s"]
    tol = H * _rate(ref["speed_engine_rad_s"])
    assert abs(dip - dip_default) > 0.5 and abs(dip - dip_default) > 10 * tol  # the gain matters, well above the tolerance
    assert (dip > dip_default) == (ki < params.engine.governor_ki_Nm_rad)
    for h, r in ((H, coarse), (H / 2, fine)):
        x = _value(r.final_state.driveline.governor_integral_Nm)
        assert abs(x - ref["final_governor_integral_Nm"]) <= h * _rate(ref["governor_integral_Nm"]), (h, x, ref["final_governor_integral_Nm"])


def test_governor_anti_windup_holds_the_integral_at_the_torque_limit(params):
    """With 350 kW the engine cannot hold 6000 r/min against the clutch and then the fan
    (526 N·m at 6000 r/min): the speed error stays positive and the integral state, which
    would otherwise grow by K_i·∫(ω_set − ω_e)dt (about 3e4 N·m here), is held at the limit
    T_lim = P_rated/ω_rated (the speed is below the rated one), exactly."""
    p = _replace(params, "engine", power_limit_W=350e3)
    ref, (coarse, fine) = _check_scenario(
        p, "sigmoid", T_END["sigmoid"], ["min_engine_speed_rad_s", "final_engine_speed_rad_s", "engagement_time_s", "friction_work_J"]
    )
    limit = 350e3 / cj.rpm_to_rad_s(p.engine.rated_speed_rpm)
    x = ref["governor_integral_Nm"]
    assert np.all(x <= limit * (1 + 1e-12)) and np.mean(x == limit) > 0.3 and ref["final_governor_integral_Nm"] == limit
    for r in (coarse, fine):
        assert _value(r.final_state.driveline.governor_integral_Nm) == pytest.approx(limit, rel=1e-12)
        assert _value(r.metrics.final_engine_speed_rad_s) < 0.95 * cj.rpm_to_rad_s(6000.0)


@pytest.mark.slow
@pytest.mark.parametrize("model", MODELS)
def test_linear_strategy(params, model):
    """The linear strategy locks at 1.275 s, 15 ms after its pressure reached P_max. With the
    ideal source the hard switch then re-slips: 1.35 ms after the lock-up the constraint torque
    exceeds the capacity (by a few N·m, for 3.2 ms) and the clutch locks again at 1.2817 s. The
    re-slip's length depends on that small excess, which the library carries with its first-order
    torque error, so its last lock-up converges at first order (checked: the error halves) but
    with a constant of about 4 s/s, not within the one-step bound (and at 2e-4 s the library
    misses the re-slip altogether: hence the steps 5e-5 and 2.5e-5 s here); the peak torque is
    the capacity, held while it re-slips. Every other metric keeps its one-step bound."""
    p = _replace(params, "engine", model=model)
    ref = _reference(p, "linear", 1.35)
    steps = (5e-5, 2.5e-5)
    results = tuple(_library(p, "linear", h, 1.35) for h in steps)
    keys = list(bounds(ref, p, steps[0]))
    resliding = model == "ideal"
    assert (len(ref["lock_times_s"]), len(ref["unlock_times_s"])) == ((2, 1) if resliding else (1, 0))
    # while re-slipping the torque sits on the capacity, a plateau: its peak may be anywhere on it
    failures = _bound_failures(p, ref, results, keys, steps, unbounded=("engagement_time_s", "peak_torque_time_s") if resliding else ())
    for h, r in zip(steps, results):
        if resliding:
            assert ref["unlock_times_s"][0] - h <= _value(r.metrics.peak_torque_time_s) <= ref["lock_times_s"][1] + h
        if resliding:  # the library re-slips too: slip above Δω between the two lock-ups
            t = np.asarray(r.history.time_s)
            slip = np.abs(np.asarray(r.history.speed_driving_rad_s - r.history.speed_driven_rad_s))
            between = (t > ref["lock_times_s"][0] + 5e-4) & (t < ref["lock_times_s"][1] - 5e-4)
            assert np.max(slip[between]) > p.clutch.lock_tolerance_rad_s, h
    assert not failures, "\n".join(failures)
