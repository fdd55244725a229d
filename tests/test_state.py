"""Named state: a run starts from any state and hands on its final state; states are saved,
loaded and validated; the prepared Simulation agrees with simulate under jit and grad."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import clutchjax as cj

GRID = {"n_radial": 11, "n_axial": 5}
T_SPLIT, T_END = 0.6, 1.2  # the split falls before lock-up (about 1.1 s for the sigmoid); the parts share one compiled program


def _config(t_end_s, thermal=True):
    return cj.SimConfig(t_end_s=t_end_s, thermal=thermal, snapshot_times_s=(), **GRID)


def _sigmoid(shift_s=0.0):
    # The paper's sigmoid as a run sees it that starts shift_s into the engagement.
    return cj.Shifted(cj.Sigmoid(), shift_s)


@pytest.fixture(scope="module")
def runs():
    params = cj.default_params()
    whole = cj.simulate(params, _sigmoid(), _config(T_END))
    first = cj.simulate(params, _sigmoid(), _config(T_SPLIT))
    second = cj.simulate(params, _sigmoid(T_SPLIT), _config(T_END - T_SPLIT), initial_state=first.final_state)
    return whole, first, second


def _close(a, b, rtol=1e-9, atol=0.0):
    np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=rtol, atol=atol)


def test_a_continued_run_ends_in_the_state_of_the_unbroken_run(runs):
    whole, _, second = runs
    for f in dataclasses.fields(cj.DrivelineState):
        a, b = getattr(whole.final_state.driveline, f.name), getattr(second.final_state.driveline, f.name)
        _close(b, a, rtol=1e-9, atol=1e-9)
    # The field: temperatures of ~100 °C to round-off.
    _close(second.final_state.field_C, whole.final_state.field_C, rtol=1e-11)


def test_a_continued_run_adds_up_to_the_unbroken_run(runs):
    whole, first, second = runs
    w, a, b = whole.metrics, first.metrics, second.metrics
    for key in ("friction_work_J", "engine_work_J", "damping_loss_J", "load_work_J", "kinetic_energy_change_J", "spring_energy_change_J"):
        _close(getattr(a, key) + getattr(b, key), getattr(w, key), rtol=1e-9, atol=1e-6)
    assert np.isnan(float(a.engagement_time_s))  # not locked by the split
    _close(T_SPLIT + b.engagement_time_s, w.engagement_time_s, rtol=1e-9)
    _close(max(float(a.peak_torque_Nm), float(b.peak_torque_Nm)), w.peak_torque_Nm, rtol=1e-12)
    _close(max(float(a.peak_jerk_rad_s3), float(b.peak_jerk_rad_s3)), w.peak_jerk_rad_s3, rtol=1e-9)
    assert bool(b.locked) and bool(w.locked)
    tw, ta, tb = whole.thermal.metrics, first.thermal.metrics, second.thermal.metrics
    _close(ta.heat_in_J + tb.heat_in_J, tw.heat_in_J, rtol=1e-9)
    _close(ta.convective_loss_J + tb.convective_loss_J, tw.convective_loss_J, rtol=1e-9)
    _close(ta.heat_content_change_J + tb.heat_content_change_J, tw.heat_content_change_J, rtol=1e-9)
    assert abs(float(tb.thermal_energy_residual_J)) < 1e-9 * float(tb.heat_in_J)
    _close(max(float(ta.peak_temperature_C), float(tb.peak_temperature_C)), tw.peak_temperature_C, rtol=1e-12)
    later = float(tb.peak_temperature_C) > float(ta.peak_temperature_C)
    _close(T_SPLIT + tb.peak_temperature_time_s if later else ta.peak_temperature_time_s, tw.peak_temperature_time_s, rtol=1e-12)


def test_the_histories_of_the_two_parts_join_into_the_unbroken_history(runs):
    whole, first, second = runs
    n1 = first.history.time_s.shape[0]
    for key in ("speed_engine_rad_s", "speed_driving_rad_s", "speed_driven_rad_s", "speed_fan_rad_s", "input_shaft_torque_Nm", "output_shaft_torque_Nm"):
        joined = np.concatenate([np.asarray(getattr(first.history, key)), np.asarray(getattr(second.history, key))[1:]])
        _close(joined, getattr(whole.history, key), rtol=1e-9, atol=1e-9)
    _close(T_SPLIT + second.history.time_s, whole.history.time_s[n1 - 1 :], rtol=1e-12)
    joined = np.concatenate([np.asarray(first.thermal.history.radial_line_C), np.asarray(second.thermal.history.radial_line_C)[1:]])
    _close(joined, whole.thermal.history.radial_line_C, rtol=1e-11)


def test_the_default_initial_state_is_the_steady_pre_engagement_state():
    params, config = cj.default_params(), _config(T_SPLIT)
    implicit = cj.simulate(params, _sigmoid(), config)
    explicit = cj.simulate(params, _sigmoid(), config, initial_state=cj.initial_state(params, config))
    assert implicit.metrics_dict() == explicit.metrics_dict()
    s = cj.initial_state(params, config)
    w_in = cj.rpm_to_rad_s(params.engine.speed_rpm)
    assert float(s.driveline.speed_driving_rad_s) == float(s.driveline.speed_engine_rad_s) == w_in
    assert float(s.driveline.speed_driven_rad_s) == float(s.driveline.speed_fan_rad_s) == 0.0
    # The input shaft carries the driving discs' drag: no acceleration at t = 0.
    drag = float(params.clutch.damping_driving_Nms_rad) * w_in
    assert float(s.driveline.input_twist_rad) * float(params.shafts.input_stiffness_Nm_rad) == pytest.approx(drag, rel=1e-12)
    assert np.all(np.asarray(s.field_C) == params.thermal.initial_temperature_C)
    assert cj.initial_state(params, _config(0.3, thermal=False)).field_C is None


def test_a_second_engagement_on_a_warm_disc_runs_hotter_with_the_same_driveline(runs):
    """One-way coupling: the heat does not feed back, so the driveline (and the heat that
    enters) is the same on a warm disc; only the temperatures are higher."""
    params, config, cold = cj.default_params(), _config(T_END), runs[0]
    warm_start = dataclasses.replace(cj.initial_state(params, config), field_C=cold.final_state.field_C)
    warm = cj.simulate(params, _sigmoid(), config, initial_state=warm_start)
    for key in ("friction_work_J", "engagement_time_s", "peak_torque_Nm", "peak_jerk_rad_s3"):
        assert float(getattr(warm.metrics, key)) == float(getattr(cold.metrics, key))
    _close(warm.thermal.metrics.heat_in_J, cold.thermal.metrics.heat_in_J, rtol=1e-12)
    rise = float(cold.thermal.metrics.final_peak_temperature_C) - params.thermal.initial_temperature_C
    assert float(warm.thermal.metrics.peak_temperature_C) > float(cold.thermal.metrics.peak_temperature_C) + 0.5 * rise
    assert abs(float(warm.thermal.metrics.thermal_energy_residual_J)) < 1e-9 * float(warm.thermal.metrics.heat_in_J)


def test_save_and_load_state_round_trip_exactly(tmp_path, runs):
    state = runs[1].final_state
    path = cj.save_state(state, tmp_path / "warm.npz")
    back = cj.load_state(path)
    for a, b in zip(jax.tree_util.tree_leaves(state), jax.tree_util.tree_leaves(back)):
        assert np.array_equal(np.asarray(a), np.asarray(b)) and np.asarray(a).dtype == np.asarray(b).dtype
    assert [p.name for p in tmp_path.iterdir()] == ["warm.npz"]  # no temporary left behind
    cj.save_state(cj.initial_state(cj.default_params()), tmp_path / "driveline.npz")
    assert cj.load_state(tmp_path / "driveline.npz").field_C is None


def test_a_damaged_or_foreign_state_file_is_refused(tmp_path, runs):
    path = cj.save_state(runs[1].final_state, tmp_path / "s.npz")
    data = bytearray(path.read_bytes())
    at = data.find(np.asarray(runs[1].final_state.field_C).tobytes()[:64])  # inside the field's bytes
    assert at > 0
    data[at + 20] ^= 0xFF
    (tmp_path / "bad.npz").write_bytes(bytes(data))
    (tmp_path / "short.npz").write_bytes(bytes(data[: len(data) // 2]))
    with pytest.raises(cj.ParameterError, match=r"state file .*short\.npz: unreadable or truncated"):
        cj.load_state(tmp_path / "short.npz")
    with pytest.raises(cj.ParameterError, match=r"state file .*bad\.npz: "):
        cj.load_state(tmp_path / "bad.npz")
    with pytest.raises(cj.ParameterError, match="no such file"):
        cj.load_state(tmp_path / "missing.npz")
    cj.save_record(tmp_path / "other.npz", "batch-chunk", "x", a=np.zeros(2))
    with pytest.raises(cj.ParameterError, match="'batch-chunk' record where a 'state' record was expected"):
        cj.load_state(tmp_path / "other.npz")


@pytest.mark.parametrize("bad", [np.array("abc"), np.array([1 + 2j]), np.array(True)], ids=["string", "complex", "bool"])
def test_a_state_file_whose_checksum_matches_but_holds_no_numbers_is_refused(tmp_path, bad):
    """A record written by hand (or another tool) with its checksum recomputed: the checksum
    proves only that it is the file written; strings had gone on into the run (a traceback)."""
    from clutchjax.io.state_files import STATE_FORMAT

    state = cj.initial_state(cj.default_params(), _config(0.1))
    arrays = dict(np.load(cj.save_state(state, tmp_path / "good.npz")))
    arrays = {k: v for k, v in arrays.items() if not k.startswith("__")} | {"driveline.speed_fan_rad_s": bad}
    cj.save_record(tmp_path / "bad.npz", "state", STATE_FORMAT, **arrays)
    with pytest.raises(cj.ParameterError, match=f"bad.npz: driveline.speed_fan_rad_s holds {bad.dtype} values; a state holds real numbers"):
        cj.load_state(tmp_path / "bad.npz")


def _with(state, **driveline):
    return dataclasses.replace(state, driveline=dataclasses.replace(state.driveline, **driveline))


@pytest.mark.parametrize(
    "change, message",
    [
        (lambda s: _with(s, speed_fan_rad_s=jnp.nan), r"initial_state.driveline.speed_fan_rad_s = nan must be a finite number"),
        (lambda s: _with(s, speed_engine_rad_s=jnp.inf), r"initial_state.driveline.speed_engine_rad_s = inf must be a finite number"),
        (lambda s: _with(s, input_twist_rad=jnp.zeros(2)), r"initial_state.driveline.input_twist_rad must be a scalar, got shape \(2,\)"),
        (lambda s: dataclasses.replace(s, field_C=jnp.full((10, 5), 30.0)), r"initial_state.field_C has shape \(10, 5\); valid: \(11, 5\)"),
        (
            lambda s: dataclasses.replace(s, field_C=s.field_C.at[3, 2].set(0.0)),
            r"initial_state.field_C\[3, 2\] = 0.0 °C is out of range; valid: \(0, 1000\] °C",
        ),
        (lambda s: dataclasses.replace(s, field_C=s.field_C.at[0, 0].set(1000.5)), r"field_C\[0, 0\] = 1000.5 °C is out of range"),
        (lambda s: dataclasses.replace(s, field_C=s.field_C.at[5, 4].set(jnp.nan)), r"field_C\[5, 4\] = nan °C is out of range"),
        (lambda s: dataclasses.replace(s, field_C=None), r"initial_state.field_C is None but config.thermal is True"),
        (lambda s: s.driveline, r"initial_state must be a clutchjax.State .*got DrivelineState"),
        (lambda s: dataclasses.replace(s, wear_depth_m=jnp.zeros(7)), r"initial_state.wear_depth_m has shape \(7,\); valid: \(11,\)"),
        (
            lambda s: dataclasses.replace(s, wear_depth_m=jnp.zeros(11).at[4].set(-1e-6)),
            r"initial_state.wear_depth_m\[4\] = -1e-06 m is out of range; valid: \[0, 1\] m",
        ),
    ],
)
def test_a_state_that_does_not_fit_the_run_is_refused_before_any_work(change, message):
    params, config = cj.default_params(), _config(0.1)
    with pytest.raises(cj.ParameterError, match=message):
        cj.simulate(params, "linear", config, initial_state=change(cj.initial_state(params, config)))


def test_a_state_with_wear_round_trips_through_a_file(tmp_path):
    params, config = cj.default_params(), _config(0.1)
    state = cj.initial_state(params, config, wear=True)
    state = dataclasses.replace(state, wear_depth_m=state.wear_depth_m + jnp.linspace(1e-7, 2e-7, config.n_radial))
    back = cj.load_state(cj.save_state(state, tmp_path / "worn.npz"))
    np.testing.assert_array_equal(np.asarray(back.wear_depth_m), np.asarray(state.wear_depth_m))
    cj.check_state(back, config)
    assert cj.initial_state(params, config).wear_depth_m is None  # untracked unless asked for
    with pytest.raises(cj.ParameterError, match="needs a config"):
        cj.initial_state(params, wear=True)


def test_a_field_for_a_driveline_only_run_is_refused():
    params = cj.default_params()
    with pytest.raises(cj.ParameterError, match="initial_state.field_C is a temperature field but config.thermal is False"):
        cj.simulate(params, "linear", _config(0.1, thermal=False), initial_state=cj.initial_state(params, _config(0.1)))


def test_rollout_with_the_field_on_needs_a_thermal_plan():
    """It used to drop the field silently."""
    params, config = cj.default_params(), _config(0.1)
    with pytest.raises(cj.ParameterError, match="must be a clutchjax.ThermalPlan when config.thermal is True"):
        cj.rollout(params, cj.Linear(), config)
    assert cj.rollout(params, cj.Linear(), config, cj.thermal_plan(params, config)).thermal is not None


def test_simulation_call_and_compile_agree_with_simulate():
    params, config = cj.default_params(), _config(T_SPLIT)
    sim = cj.Simulation(params, config)
    direct = cj.simulate(params, _sigmoid(), config).metrics_dict()
    assert sim(_sigmoid()).metrics_dict() == direct
    run = sim.compile(_sigmoid())
    assert run(_sigmoid()).metrics_dict() == direct
    assert run(_sigmoid(0.1)).metrics_dict() == cj.simulate(params, _sigmoid(0.1), config).metrics_dict()


# slow (18 s on 2 cores): keeps the default suite under its 10 minutes
@pytest.mark.slow
def test_gradients_through_a_simulation_match_finite_differences():
    """Driveline only: the coupled gradients are checked in test_thermal and test_profiles."""
    params = cj.default_params()
    sim = cj.Simulation(params, _config(T_END, thermal=False))

    def work(rate):
        return sim(cj.Sigmoid(rate_per_s=rate)).metrics.friction_work_J

    g, h = jax.grad(work)(10.0), 1e-4
    assert float(g) == pytest.approx(float((work(10.0 + h) - work(10.0 - h)) / (2 * h)), rel=1e-5)
    # Traced parameters go through the call (validated once, at construction): a heavier
    # driven side takes longer to catch up, with more slip work.
    dw = jax.grad(lambda p: sim(cj.Sigmoid(), p).metrics.friction_work_J)(params)
    assert float(dw.clutch.inertia_driven_kg_m2) > 0.0


def test_simulation_validates_at_construction():
    with pytest.raises(cj.ParameterError, match="config = 'x' must be a clutchjax.SimConfig"):
        cj.Simulation(cj.default_params(), "x")
    bad = dataclasses.replace(cj.default_params(), clutch=dataclasses.replace(cj.default_params().clutch, mu_coulomb=5.0))
    with pytest.raises(cj.ParameterError, match="clutch.mu_coulomb"):
        cj.Simulation(bad, _config(0.1))


def test_a_vmapped_batch_of_initial_states_matches_one_at_a_time():
    params, config = cj.default_params(), _config(0.3, thermal=False)
    sim = cj.Simulation(params, config)
    base = cj.initial_state(params, config)
    fans = jnp.array([0.0, 100.0, 300.0])
    states = jax.vmap(lambda w: _with(base, speed_fan_rad_s=w, speed_driven_rad_s=w))(fans)
    batched = jax.vmap(lambda s: sim("linear", initial_state=s).metrics.friction_work_J)(states)
    for i, w in enumerate(fans):
        one = sim("linear", initial_state=_with(base, speed_fan_rad_s=w, speed_driven_rad_s=w)).metrics.friction_work_J
        _close(batched[i], one, rtol=1e-10)
    # A disc already turning has less slip to take up: less friction work.
    assert float(batched[0]) > float(batched[1]) > float(batched[2])


def test_a_shifted_profile_is_the_profile_later_and_checks_its_offset():
    base = cj.Sigmoid()
    t = jnp.linspace(0.0, 2.0, 9)
    assert np.array_equal(np.asarray(cj.pressure_Pa(cj.Shifted(base, 0.0), t, 1e6)), np.asarray(cj.pressure_Pa(base, t, 1e6)))
    _close(cj.pressure_Pa(cj.Shifted("sigmoid", 0.25), t, 1e6), cj.pressure_Pa(base, t + 0.25, 1e6), rtol=1e-15)
    for bad, message in ((-0.1, r"Shifted.offset_s = -0.1 is outside the valid range \[0, 3600\] s"), (float("nan"), "Shifted.offset_s = nan is not finite")):
        with pytest.raises(cj.ParameterError, match=message):
            cj.Shifted(base, bad)


def test_the_cli_hands_a_state_on_and_checks_it_against_the_grid(capsys, tmp_path):
    import json

    from cli_helpers import assert_one_line_error, run

    grid = ["--n-radial", GRID["n_radial"], "--n-axial", GRID["n_axial"]]
    rc, out, _ = run(capsys, "simulate", "--t-end", T_SPLIT, *grid, "--save-state", tmp_path / "warm.npz", "--json")
    first = json.loads(out)
    assert rc == 0 and first["final_state_file"] == str(tmp_path / "warm.npz") and not first["locked"]
    state = cj.load_state(tmp_path / "warm.npz")
    assert state.field_C.shape == (GRID["n_radial"], GRID["n_axial"])
    rc, out, _ = run(capsys, "simulate", "--t-end", T_SPLIT, *grid, "--initial-state", tmp_path / "warm.npz", "--json")
    second = json.loads(out)
    # Started with the driven discs already turning: less slip left, less friction work.
    assert rc == 0 and second["initial_state_file"] == str(tmp_path / "warm.npz")
    assert second["friction_work_J"] < first["friction_work_J"] and second["peak_temperature_C"] > first["peak_temperature_C"]
    rc, out, err = run(capsys, "simulate", "--t-end", T_SPLIT, "--n-radial", 13, "--n-axial", 5, "--initial-state", tmp_path / "warm.npz")
    assert_one_line_error(rc, out, err, "field_C has shape (11, 5); valid: (13, 5)")
    rc, out, err = run(capsys, "simulate", "--save-state", tmp_path / "missing" / "s.npz")
    assert_one_line_error(rc, out, err, "--save-state")


@pytest.mark.parametrize(
    "field, value, match",
    [
        ("speed_engine_rad_s", 1e300, r"speed_engine_rad_s = 1e\+300 rad/s is outside the valid range \[-2513.27, 2513.27\] rad/s"),
        ("speed_fan_rad_s", -3000.0, r"speed_fan_rad_s = -3000 rad/s is outside"),
        ("input_twist_rad", 7.0, r"input_twist_rad = 7 rad is outside the valid range \[-6.28319, 6.28319\] rad"),
        ("governor_integral_Nm", 2e7, "governor_integral_Nm = 2e\\+07 N·m is outside"),
        ("sensor_lag_1_rad_s2", -1e10, "sensor_lag_1_rad_s2 = -1e\\+10 rad/s² is outside"),
    ],
)
def test_a_state_far_beyond_any_engagement_is_refused_before_work(field, value, match):
    """A finite start at 1e300 rad/s passed and ran to non-finite values after compiling;
    every driveline field is now bounded far beyond what an engagement reaches."""
    state = cj.initial_state(cj.default_params())
    bad = dataclasses.replace(state, driveline=dataclasses.replace(state.driveline, **{field: np.float64(value)}))
    with pytest.raises(cj.ParameterError, match=match):
        cj.check_state(bad, cj.SimConfig(thermal=False))
    cj.check_state(state, cj.SimConfig(thermal=False))
