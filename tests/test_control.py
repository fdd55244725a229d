"""The actuator and the controllers (clutchjax.model.control), the robust objective and its
samples (clutchjax.studies.robust): exact reductions to the open-loop model, the actuator against
its closed form, gradients against central differences, vmap against a loop."""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from cli_helpers import assert_one_line_error, run

import clutchjax as cj
from clutchjax.io import controller_files
from clutchjax.model import control as ctl
from clutchjax.studies import robust
from clutchjax.sim.objectives import objectives
from clutchjax.studies.uncertainty import default_uncertainty, member, sample_params

DRIVELINE = cj.SimConfig(thermal=False, t_end_s=1.6, save_dt_s=1e-2)
SMALL = cj.SimConfig(n_radial=11, n_axial=21, t_end_s=1.4, save_dt_s=1e-2, snapshot_times_s=())
PROFILE = cj.Bernstein(np.array([0.0, 0.05, 0.2, 0.6, 1.0, 1.0]), 1.3)
REFERENCE = np.array([0.8, 0.5, 0.2])


def _pi(kp=3000.0, ki=30000.0, actuator=None):
    return ctl.SlipPI(PROFILE, kp, ki, REFERENCE, 1.15, ctl.Actuator() if actuator is None else actuator)


def _equal_trees(a, b):
    la, lb = jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b)
    assert len(la) == len(lb)
    for x, y in zip(la, lb):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


_THERMAL = pytest.param(SMALL, marks=pytest.mark.slow, id="thermal")


@pytest.mark.parametrize(
    "config, coupling",
    [
        pytest.param(DRIVELINE, "one-way", id="driveline"),
        pytest.param(SMALL, "one-way", marks=pytest.mark.slow, id="thermal-one-way"),
        pytest.param(SMALL, "two-way", marks=pytest.mark.slow, id="thermal-two-way"),
    ],
)
def test_ideal_actuator_reproduces_the_bare_profile_exactly(config, coupling):
    p = cj.default_params()
    p = dataclasses.replace(p, thermal=dataclasses.replace(p.thermal, coupling=coupling))
    sim = cj.Simulation(p, config)
    bare, wrapped = sim(PROFILE), sim(ctl.OpenLoop(PROFILE, ctl.Actuator.ideal()))
    _equal_trees((bare.metrics, bare.history, bare.thermal), (wrapped.metrics, wrapped.history, wrapped.thermal))


@pytest.mark.parametrize("config", [DRIVELINE, _THERMAL], ids=["driveline", "thermal"])
def test_zero_gains_give_the_feedforward_result_exactly(config):
    p = cj.default_params()
    p = dataclasses.replace(p, thermal=dataclasses.replace(p.thermal, coupling="two-way")) if config.thermal else p
    sim = cj.Simulation(p, config)
    fb, ff = sim(_pi(0.0, 0.0)), sim(ctl.OpenLoop(PROFILE, ctl.Actuator()))
    _equal_trees((fb.metrics, fb.history, fb.thermal), (ff.metrics, ff.history, ff.thermal))
    # and the feedback does act when the gains are not zero
    assert abs(float(sim(_pi()).metrics.engagement_time_s) - float(ff.metrics.engagement_time_s)) > 1e-3


def _response(act, u, dt, n):
    """The plate pressure after each of ``n`` steps of a command step to ``u`` from 0."""
    step = jax.jit(lambda p, _: (act.advance(p, u, dt),) * 2)
    return np.asarray(jax.lax.scan(step, jnp.zeros(()), None, length=n)[1])


def test_actuator_step_response_against_its_closed_form():
    tau, dt, u = 0.03, 1e-4, 8e5
    act = ctl.Actuator(tau, math.inf)
    out = _response(act, u, dt, 3000)
    t = dt * np.arange(1, 3001)
    np.testing.assert_allclose(out, u * (1.0 - np.exp(-t / tau)), rtol=1e-12, atol=1e-6)


def test_actuator_rate_limit_caps_the_slope_and_passes_small_changes():
    rate, dt = 2e7, 1e-4
    act = ctl.Actuator(0.0, rate)
    out = _response(act, 1e6, dt, 1000)
    slope = np.diff(out[:200]) / dt
    np.testing.assert_allclose(slope, rate, rtol=1e-6)  # far from the command the limit holds (tanh = 1)
    assert out[-1] == pytest.approx(1e6, rel=1e-9)  # and the command is reached
    # a change much smaller than R·dt passes through: tanh(x) = x − x³/3
    small = float(act.advance(jnp.zeros(()), 1.0, dt))
    assert small == pytest.approx(1.0, rel=1e-6)


def test_actuator_lag_in_a_run_delays_the_plate_pressure():
    sim = cj.Simulation(cj.default_params(), DRIVELINE)
    fast, slow = sim(ctl.OpenLoop(PROFILE, ctl.Actuator.ideal())), sim(ctl.OpenLoop(PROFILE, ctl.Actuator(0.05, math.inf)))
    assert float(slow.metrics.engagement_time_s) > float(fast.metrics.engagement_time_s) + 0.02
    assert np.all(np.asarray(slow.history.pressure_Pa) <= np.asarray(fast.history.pressure_Pa) + 1e-6)  # a rising command, lagged
    assert abs(float(slow.metrics.energy_residual_J)) < 1e-6 * float(slow.metrics.engine_work_J)


def test_anti_windup_never_pushes_the_integral():
    """A saturating P term leaves the integral alone (pure P control stays P control), and
    while the command saturates the integral only moves back towards the unsaturated range."""
    p = cj.default_params()
    flat = cj.Bernstein(np.full(3, 0.5), 1.0)
    big_error = ctl.ControlState(jnp.zeros(()), jnp.asarray(600.0), jnp.asarray(600.0), jnp.zeros(()))  # measured slip far above the reference
    pure_p = ctl.SlipPI(flat, 1e5, 0.0, np.array([0.0]), 0.1, ctl.Actuator.ideal())
    u, integral = ctl._command(pure_p, big_error, p, jnp.asarray(0.5), 1e-4)
    assert float(u) == 1e6 and float(integral) == 0.0
    pi = ctl.SlipPI(flat, 1e5, 1e6, np.array([0.0]), 0.1, ctl.Actuator.ideal())
    u, integral = ctl._command(pi, big_error, p, jnp.asarray(0.5), 1e-4)
    assert float(u) == 1e6 and float(integral) == 0.0  # saturated high, error positive: no wind-up
    wound = dataclasses.replace(big_error, integral_Pa=jnp.asarray(3e5))
    _, integral = ctl._command(pi, wound, p, jnp.asarray(0.5), 1e-4)
    assert float(integral) == 3e5  # held where it was, not pushed below zero
    # saturated high by the integral (9e5 above the unsaturated range [-4e5, 6e5]), error -1 rad/s:
    # integrating moves it back towards the range
    high = dataclasses.replace(big_error, slip_lag_2_rad_s=jnp.asarray(-1.0), integral_Pa=jnp.asarray(9e5))
    u, integral = ctl._command(pi, high, p, jnp.asarray(0.5), 1e-4)
    assert float(u) == 1e6 and float(integral) == pytest.approx(9e5 - 1e-4 * 1e6, rel=1e-12)


def test_closed_loop_energy_balance_and_final_state():
    r = cj.Simulation(cj.default_params(), DRIVELINE)(_pi())
    assert abs(float(r.metrics.energy_residual_J)) < 1e-6 * float(r.metrics.engine_work_J)
    assert isinstance(r.final_state.control, ctl.ControlState)
    assert 0.0 <= float(r.final_state.control.pressure_Pa) <= 1e6


@pytest.mark.slow
def test_gradients_wrt_gains_reference_and_lockup_time_match_central_differences():
    """W_f is smooth in every control variable: central differences at a relative step of
    1e-4. The smooth peak jerk is a sharp log-sum-exp (``jerk_sharpness_s3_rad``) over the
    steps, nearly a max: its differences converge only for steps below about 1e-5 (measured:
    at 1e-3 and 1e-4 they are off by up to a factor 3), so they are taken at 1e-6."""
    sim = cj.Simulation(cj.default_params(), DRIVELINE)

    def metric(name):
        def f(v):
            c = ctl.SlipPI(PROFILE, v[0] * 1e3, v[1] * 1e4, v[2:5], v[5], ctl.Actuator())
            return getattr(sim(c).metrics, name) / 1e5

        return f

    v = jnp.asarray([3.0, 3.0, *REFERENCE, 1.15])
    for name, rel, tol in (("friction_work_J", 1e-4, 2e-3), ("peak_jerk_smooth_rad_s3", 1e-6, 1.5e-2)):
        f = metric(name)
        g = np.asarray(jax.jit(jax.grad(f))(v))
        fj = jax.jit(f)
        for i in range(v.shape[0]):
            h = rel * max(1.0, abs(float(v[i])))
            e = jnp.zeros_like(v).at[i].set(h)
            fd = (float(fj(v + e)) - float(fj(v - e))) / (2 * h)
            assert g[i] == pytest.approx(fd, rel=tol, abs=1e-6), (name, i, g[i], fd)


@pytest.mark.slow
def test_vmapped_robust_objective_equals_a_loop_over_the_samples():
    p = cj.default_params()
    unc = default_uncertainty()
    s = robust.RobustSettings(samples=3)
    batched, _ = sample_params(unc, p, 3, 7, "train")
    nominal = dataclasses.replace(p, thermal=dataclasses.replace(p.thermal, coupling="two-way"))
    sim = cj.Simulation(nominal, DRIVELINE)
    layout = robust.Layout("slip-pi", 6, 3, 1.3, s.deadline_s, 1e6, float(cj.rpm_to_rad_s(6000.0)), ctl.Actuator())
    theta = jnp.asarray([*PROFILE.coefficients, 2.0, 2.0, *REFERENCE, 1.15])
    refs = (1.4e5, 2.4e5, 130.0)
    value, obj = robust.robust_loss(layout, sim, s, DRIVELINE, refs, unc.paths)(theta, batched)
    rows = [objectives(sim(layout.controller(theta), member(batched, i)), member(batched, i), None, DRIVELINE) for i in range(3)]
    w = np.array([float(r.friction_work_J) for r in rows])
    j = np.array([float(r.peak_jerk_rad_s3) for r in rows])
    t = np.array([float(r.engagement_time_s) for r in rows])
    np.testing.assert_allclose(np.asarray(obj.friction_work_J), w, rtol=1e-12)
    late = max(np.quantile(t, s.quantile) - s.deadline_s, 0.0) / 0.01
    expected = (
        s.work_weight * (w.mean() + s.kappa * w.std(ddof=1)) / refs[0]
        + s.jerk_weight * (j.mean() + s.kappa * j.std(ddof=1)) / refs[1]
        + s.spread_weight * t.std(ddof=1) / (0.01 * s.deadline_s)
        + robust.CONSTRAINT_WEIGHT * late**2
    )
    assert float(value) == pytest.approx(expected, rel=1e-10)
    # against a design to beat: the dominance loss of the statistics (W_f and jerk: no field here)
    against = np.array([1.41e5, 2.3e5, 130.0])
    value2, _ = robust.robust_loss(layout, sim, s, DRIVELINE, refs, unc.paths, against)(theta, batched)
    stats = np.array([w.mean() + s.kappa * w.std(ddof=1), j.mean() + s.kappa * j.std(ddof=1)])
    d = 100.0 * (stats / against[:2] - 1.0)
    dominance = 10.0 * np.sum(np.maximum(d + 0.05, 0.0) ** 2) + 0.01 * np.sum(d)
    rest = s.spread_weight * t.std(ddof=1) / (0.01 * s.deadline_s) + robust.CONSTRAINT_WEIGHT * late**2
    assert float(value2) == pytest.approx(dominance + rest, rel=1e-10)


@pytest.mark.parametrize("kind, expected", [("mean", lambda x: x.mean()), ("cvar", lambda x: np.sort(x)[-2:].mean())])
def test_statistics(kind, expected):
    x = np.array([3.0, 1.0, 4.0, 1.5, 9.0, 2.6, 5.0, 3.5, 5.8, 9.7])
    s = robust.RobustSettings(statistic=kind, cvar_level=0.8)
    assert float(robust.statistic(jnp.asarray(x), s)) == pytest.approx(expected(x), rel=1e-12)


def test_held_out_samples_never_are_training_samples():
    p, unc = cj.default_params(), default_uncertainty()
    s = robust.RobustSettings(mc_samples=8)
    _, train = sample_params(unc, p, 16, 0, "train")
    _, test = sample_params(unc, p, 8, 0, "test")
    assert not {tuple(r) for r in train} & {tuple(r) for r in test}
    design = robust.Design("x", ctl.OpenLoop(PROFILE), np.zeros(6), None, [], 0)
    with pytest.raises(cj.ParameterError, match="held-out samples must not be training samples"):
        robust.monte_carlo(p, unc, {"x": design}, s, train_draws=test)


def test_controller_files_round_trip(tmp_path):
    for c in (_pi(), ctl.OpenLoop(PROFILE, ctl.Actuator(0.02, math.inf))):
        path = controller_files.save_controller(c, tmp_path / "c.json", 1e6)
        back = controller_files.load_controller(path)
        assert type(back) is type(c)
        _equal_trees(back, c)


@pytest.mark.parametrize(
    "change, match",
    [
        (lambda d: d | {"gain_Pa_s_rad": -1.0}, "gain_Pa_s_rad = -1"),
        (lambda d: d | {"lockup_time_s": 0.0}, "lockup_time_s = 0"),
        (lambda d: d | {"reference": [0.5, 1.5]}, "reference = 1.5"),
        (lambda d: d | {"actuator": {"time_constant_s": 2.0, "rate_limit_Pa_s": 1e7}}, "time_constant_s = 2"),
        (lambda d: d | {"controller": "pid"}, "'controller' = 'pid'"),
        (lambda d: d | {"format": "x"}, "'format' = 'x'"),
    ],
)
def test_bad_controller_files_are_refused(tmp_path, change, match):
    d = controller_files.controller_to_dict(_pi())
    with pytest.raises(cj.ParameterError, match=match.replace("(", r"\(")):
        controller_files.controller_from_dict(change(d))


def test_simulate_runs_a_controller_file(tmp_path, capsys):
    path = controller_files.save_controller(_pi(), tmp_path / "c.json", 1e6)
    rc, out, err = run(capsys, "simulate", "--controller", path, "--no-thermal", "--t-end", "1.6", "--json")
    assert rc == 0, err
    import json

    data = json.loads(out)
    ref = cj.Simulation(cj.default_params(), cj.SimConfig(thermal=False, t_end_s=1.6))(_pi()).metrics
    assert data["controller_file"] == str(path)
    assert data["friction_work_J"] == pytest.approx(float(ref.friction_work_J), rel=1e-12)
    rc, out, err = run(capsys, "simulate", "--controller", tmp_path / "missing.json", "--no-thermal")
    assert_one_line_error(rc, out, err, "missing.json")


@pytest.mark.parametrize(
    "text, match",
    [
        ("[[parameter]]\npath = 'clutch.mu_static'\nspread = 2.0\n", "spread"),
        ("[[parameter]]\npath = 'clutch.nothing'\nspread = 0.1\n", "clutch.nothing"),
        ("fade = 3\n[[parameter]]\npath = 'clutch.mu_static'\nspread = 0.1\n", "fade"),
        ("[[parameter\n", "uncertainty.toml"),
    ],
)
def test_bad_uncertainty_files_exit_2(tmp_path, capsys, text, match):
    path = tmp_path / "uncertainty.toml"
    path.write_text(text)
    rc, out, err = run(capsys, "optimize", "--controller", "slip-pi", "--robust", "--uncertainty", path, "--out", tmp_path / "never")
    assert_one_line_error(rc, out, err, match)
    assert not (tmp_path / "never").exists()


@pytest.mark.parametrize(
    "argv, match",
    [
        (["--robust"], "--robust needs --controller"),
        (["--samples", "4"], "--samples needs --controller"),
        (["--controller", "slip-pi", "--samples", "4"], "--samples needs --robust"),
        (["--controller", "slip-pi", "--robust", "--kappa", "11"], "--kappa = 11"),
        (["--controller", "slip-pi", "--robust", "--actuator-tau", "2"], "--actuator-tau = 2"),
        (["--controller", "slip-pi", "--optimizer", "lbfgs"], "--optimizer"),
    ],
)
def test_control_options_are_checked_before_any_work(tmp_path, capsys, argv, match):
    rc, out, err = run(capsys, "optimize", *argv, "--out", tmp_path / "never")
    assert_one_line_error(rc, out, err, match)
    assert not (tmp_path / "never").exists()


@pytest.mark.slow
def test_a_design_checkpoints_and_resumes(tmp_path):
    p, unc = cj.default_params(), default_uncertainty()
    s = robust.RobustSettings(samples=2, steps=3, checkpoint_every=1, patience=10)
    batched, _ = sample_params(unc, p, 2, 0, "train")
    nominal = dataclasses.replace(p, thermal=dataclasses.replace(p.thermal, coupling="two-way"))
    sim = cj.Simulation(nominal, DRIVELINE)
    layout = robust.Layout("open-loop", 6, 3, 1.3, s.deadline_s, 1e6, float(cj.rpm_to_rad_s(6000.0)), ctl.Actuator())
    kw = dict(sim=sim, settings=s, config=DRIVELINE, refs=(1.4e5, 2.4e5, 130.0), paths=unc.paths, out=tmp_path)
    first = robust.optimise_design("d", layout, np.asarray(PROFILE.coefficients), batched, **kw, log=lambda m: None)
    assert first.steps == 3 and (tmp_path / "checkpoint_d.npz").exists()
    said = []
    again = robust.optimise_design("d", layout, np.asarray(PROFILE.coefficients), batched, **kw, log=said.append)
    assert any("resuming" in m for m in said) and not any(m.startswith("step ") for m in said), said
    np.testing.assert_array_equal(again.theta, first.theta)
    # other settings do not resume: they start afresh
    other = robust.optimise_design(
        "d", layout, np.asarray(PROFILE.coefficients), batched, **{**kw, "settings": dataclasses.replace(s, lr=0.07)}, log=said.append
    )
    assert other.steps == 3 and any("starting afresh" in m for m in said)
