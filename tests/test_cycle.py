"""Duty cycles (clutchjax/studies/cycle.py): the state carried through engage, hold, release and
coast; the energy balance of a whole cycle; the open clutch; the fan's coast-down against an
independent integration; the large-step cool-down against the explicit solver; wear; fade;
a gradient through a cycle against finite differences."""

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import clutchjax as cj
from clutchjax.studies import schedule as sch
from clutchjax.model import thermal
from clutchjax.studies.cycle import KIND_CODES, Cycle, CycleConfig, run_coast, coast_plan, coast_cooling

# One small grid and one set of phase lengths for the whole module: the phases of equal
# length share one compiled program.
SIM = cj.SimConfig(n_radial=11, n_axial=5, snapshot_times_s=())
CONFIG = CycleConfig(sim=SIM)
ENGAGE_S, HOLD_S, RELEASE_S = 1.3, 0.3, 0.4


def _schedule(coast_s=(5.0, 3.0), fade=True):
    phases = []
    for c in coast_s:
        phases += [sch.engage(ENGAGE_S, "sigmoid"), sch.hold(HOLD_S), sch.release(RELEASE_S, ramp_s=0.2), sch.coast(c)]
    return sch.Schedule(tuple(phases), fade=fade)


@pytest.fixture(scope="module")
def cycle():
    return Cycle(cj.Params(), _schedule(), CONFIG)


@pytest.fixture(scope="module")
def result(cycle):
    return cycle()


def test_a_schedule_of_one_engagement_is_simulate(cycle):
    one = Cycle(cj.Params(), sch.Schedule((sch.engage(ENGAGE_S, "sigmoid"),)), CONFIG)()
    params = cycle.params  # the fade (two-way coupling) the cycle switched on
    assert params.thermal.coupling == "two-way"
    # the cycle's own start (zero wear): the same compiled program as the cycle's first phase
    direct = cj.Simulation(params, dataclasses.replace(SIM, t_end_s=ENGAGE_S))("sigmoid", initial_state=cycle.initial_state())
    e = one.engagements[0]
    assert e["engagement_time_s"] == float(direct.metrics.engagement_time_s)
    assert e["friction_work_J"] == float(direct.metrics.friction_work_J)
    assert e["peak_jerk_rad_s3"] == float(direct.metrics.peak_jerk_rad_s3)
    assert e["peak_temperature_C"] == float(direct.thermal.metrics.peak_temperature_C)
    np.testing.assert_array_equal(np.asarray(one.final_state.field_C), np.asarray(direct.final_state.field_C))
    np.testing.assert_array_equal(np.asarray(one.history.speed_driven_rad_s), np.asarray(direct.history.speed_driven_rad_s))


def test_energy_balance_of_the_whole_cycle(result):
    e = jax.tree_util.tree_map(float, result.energy)
    # engine work = kinetic + spring + damping + load + friction, over every phase and hand-off
    assert abs(e.energy_residual_J) < 1e-9 * e.engine_work_J
    assert abs(e.thermal_energy_residual_J) < 1e-9 * e.heat_in_J
    p = cj.Params()
    # the heat entering the disc is its share of the friction work: η per interface, two faces of N
    assert e.heat_in_J == pytest.approx(float(p.thermal.heat_partition) * 2.0 / float(p.clutch.n_pairs) * e.friction_work_J, rel=1e-12)
    assert e.convective_loss_J > 0
    # the coasts' unresolved shaft modes hold next to nothing
    assert 0 <= e.settling_J < 1e-6 * e.friction_work_J
    # every phase's own books add up to the cycle's
    assert e.friction_work_J == pytest.approx(float(jnp.sum(result.phases.friction_work_J)), rel=1e-14)
    # a coast's convected heat is split by rim (the pressed phases book only the total)
    ph = result.phases
    coast = np.asarray(ph.kind_code) == cj.studies.cycle.KIND_CODES["coast"]
    inner, outer, total = (np.asarray(getattr(ph, k)) for k in ("convective_loss_inner_J", "convective_loss_outer_J", "convective_loss_J"))
    assert coast.any() and np.all(np.isnan(inner[~coast])) and np.all(np.isnan(outer[~coast]))
    np.testing.assert_allclose(inner[coast] + outer[coast], total[coast], rtol=1e-14)
    assert np.all(outer[coast] > inner[coast]) and np.all(inner[coast] > 0)


def test_the_state_is_carried_through_every_phase(result):
    ph = result.phases
    kinds = [int(k) for k in np.asarray(ph.kind_code)]
    assert kinds == [KIND_CODES[k] for k in ("engage", "hold", "release", "coast")] * 2
    start = np.asarray(ph.start_temperature_max_C)
    end = np.asarray(ph.end_temperature_max_C)
    np.testing.assert_array_equal(start[1:], end[:-1])  # each phase starts where the last ended
    assert start[4] > start[0] + 5.0  # the second engagement starts on a warm disc
    times = np.asarray(result.history.time_s)
    assert np.all(np.diff(times) > 0)
    assert times[-1] == pytest.approx(2 * (ENGAGE_S + HOLD_S + RELEASE_S) + 8.0, abs=1e-9)
    locked = np.asarray(ph.locked)
    assert locked[0] == 1 and locked[1] == 1 and locked[2] == 0  # locked, held, released


def test_a_released_clutch_transmits_no_torque_once_open(result):
    h = result.history
    phase, t = np.asarray(h.phase), np.asarray(h.time_s)
    start = float(result.phases.start_time_s[2])
    open_ = (phase == 2) & (t > start + 0.2 + 1e-9)  # after the 0.2 s ramp
    assert open_.sum() > 100
    assert np.max(np.abs(np.asarray(h.pressure_Pa)[open_])) == 0.0
    assert np.max(np.abs(np.asarray(h.friction_torque_Nm)[open_])) < 1e-5  # the smooth clip's 1e-6 N·m floor
    slip = np.asarray(h.speed_driving_rad_s - h.speed_driven_rad_s)[open_]
    assert slip[-1] > slip[0] > 1.0  # the fan side runs down, the engine side holds its speed


def _fan_reference(params, w0, t_end, h=1e-3, every_s=1.0):
    """I dω/dt = −T_v(ω) − c ω, classical RK4 in plain Python, Eq. 6 written out here;
    I and c of the driven discs and the fan together (they stay coupled by the output shaft).
    Returns the speed every ``every_s`` [s] up to ``t_end``."""
    f, c = params.fan, params.clutch
    inertia = float(c.inertia_driven_kg_m2) + float(f.inertia_kg_m2)
    drag = float(c.damping_driven_Nms_rad) + float(f.damping_Nms_rad)
    omega0 = float(f.reference_speed_rpm) * 2 * math.pi / 60

    def load(w):
        x = w / omega0
        return 0.0 if x < float(f.cut_in_ratio) else max(float(f.load_scale_Nm) * math.exp(x / float(f.load_rate)) - float(f.load_offset_Nm), 0.0)

    def rhs(w):
        return -(load(w) + drag * w) / inertia

    w, out = w0, []
    for k in range(1, int(round(t_end / h)) + 1):
        k1 = rhs(w)
        k2 = rhs(w + 0.5 * h * k1)
        k3 = rhs(w + 0.5 * h * k2)
        k4 = rhs(w + h * k3)
        w += h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        if k % int(round(every_s / h)) == 0:
            out.append(w)
    return np.array(out)


def test_the_fan_coast_down_matches_an_independent_integration():
    p = cj.Params()
    sim = dataclasses.replace(SIM, thermal=False)
    y = cj.DrivelineState(*(jnp.asarray(v) for v in (0.0, 0.0, 628.0, 628.0, 600.0, 600.0, 200.0, 0.0, 0.0, 600.0)))
    ref = _fan_reference(p, 600.0, 8.0)
    errors = []
    for sub in (1e-2, 5e-3):
        config = CycleConfig(sim=sim, coast_substep_s=sub, coast_save_dt_s=1.0)
        _, _, rows = run_coast(p, cj.State(y), None, 8.0, coast_plan(8.0, config), config)
        errors.append(np.max(np.abs(np.asarray(rows[:, 7]) - ref)))
    # Heun's method: second order (the 600 -> 100 rad/s spin-down crosses the cut-in)
    assert errors[0] < 0.01  # rad/s, of 600
    assert errors[0] / errors[1] == pytest.approx(4.0, rel=0.35)
    assert ref[-1] < 0.2 * 600.0  # it did spin down


def test_the_large_step_cool_down_agrees_with_the_explicit_solver():
    """A 1 s coast from the field of an engagement, on a 41 x 13 grid: the exact conduction
    with the rim sink at 0.1 s steps against the explicit solver, Richardson-extrapolated
    from its stable step and half of it (so that its own first-order error is gone)."""
    p = cj.Params()
    nr, nz = 41, 13
    field0 = cj.simulate(p, "sigmoid", cj.SimConfig(t_end_s=1.2, n_radial=nr, n_axial=nz, snapshot_times_s=())).final_state.field_C
    grid = thermal.make_grid(p.clutch, p.thermal, nr, nz)
    h_in = thermal.convection_coefficient(p.thermal, 300.0, p.clutch.radius_inner_m)
    h_out = thermal.convection_coefficient(p.thermal, 300.0, p.clutch.radius_outer_m)
    stable = thermal.stable_step_s(p, nr, nz)

    def explicit(fraction):
        n = int(math.ceil(1.0 / (stable * fraction)))
        step = jax.jit(
            lambda f: jax.lax.fori_loop(
                0, n, lambda i, f: thermal.step(grid, f, 1.0 / n, 0.0, h_in, h_out, p.clutch.radius_inner_m, p.clutch.radius_outer_m, 30.0)[0], f
            )
        )
        return step(field0)

    reference = 2 * explicit(0.5) - explicit(1.0)
    cooling = coast_cooling(p, nr, nz)
    modes = thermal.to_modes(cooling, field0, 30.0)
    loss = 0.0
    for _ in range(10):
        modes, q = thermal.cool(cooling, modes, 0.1, h_in, h_out)
        assert q.shape == (2,) and bool(jnp.all(q > 0))  # inner and outer rim, both hotter than the air
        loss += jnp.sum(q)
    cooled = thermal.from_modes(cooling, modes, 30.0)
    assert float(jnp.max(jnp.abs(cooled - reference))) < 0.01  # K
    assert float(jnp.max(field0) - jnp.max(cooled)) > 1.0  # it did cool and spread
    # the heat content falls by exactly the heat convected
    drop = thermal.heat_content_J(grid, field0, 30.0) - thermal.heat_content_J(grid, cooled, 30.0)
    assert float(drop) == pytest.approx(float(loss), rel=1e-9)


@pytest.mark.slow
def test_the_large_step_cool_down_agrees_with_the_explicit_solver_on_the_paper_grid():
    """As above on the 401 x 61 grid (benchmarks/cycle_coast.py measures 1.7e-3 K)."""
    p = cj.Params()
    field0 = cj.simulate(p, "sigmoid", cj.SimConfig(t_end_s=1.5, snapshot_times_s=())).final_state.field_C
    grid = thermal.make_grid(p.clutch, p.thermal, 401, 61)
    h_in = thermal.convection_coefficient(p.thermal, 300.0, p.clutch.radius_inner_m)
    h_out = thermal.convection_coefficient(p.thermal, 300.0, p.clutch.radius_outer_m)
    stable = thermal.stable_step_s(p, 401, 61)
    fields = []
    for fraction in (1.0, 0.5):
        n = int(math.ceil(1.0 / (stable * fraction)))
        run = jax.jit(
            lambda f, n=n: jax.lax.fori_loop(
                0, n, lambda i, f: thermal.step(grid, f, 1.0 / n, 0.0, h_in, h_out, p.clutch.radius_inner_m, p.clutch.radius_outer_m, 30.0)[0], f
            )
        )
        fields.append(run(field0))
    reference = 2 * fields[1] - fields[0]
    cooling = coast_cooling(p, 401, 61)
    factors = thermal.cooling_factors(cooling, 0.1)
    modes = thermal.to_modes(cooling, field0, 30.0)
    for _ in range(10):
        modes, _ = thermal.cool(cooling, modes, 0.1, h_in, h_out, factors)
    assert float(jnp.max(jnp.abs(thermal.from_modes(cooling, modes, 30.0) - reference))) < 0.01


def test_the_cool_down_operator_is_the_explicit_stencil():
    """The diagonalised operator applied to a field equals the explicit step's rate of
    change on that field (no convection), node by node."""
    p = cj.Params()
    nr, nz = 9, 6
    grid = thermal.make_grid(p.clutch, p.thermal, nr, nz)
    field = jnp.asarray(np.random.default_rng(3).uniform(20.0, 200.0, (nr, nz)))
    dt = 1e-7
    stepped, _, _ = thermal.step(grid, field, dt, 0.0, 0.0, 0.0, p.clutch.radius_inner_m, p.clutch.radius_outer_m, 30.0)
    cooling = coast_cooling(p, nr, nz)
    rate = cooling.rate_r_per_s[:, None] + cooling.rate_z_per_s[None, :]
    applied = thermal.from_modes(cooling, -rate * thermal.to_modes(cooling, field, 30.0), 0.0)
    np.testing.assert_allclose(np.asarray((stepped - field) / dt), np.asarray(applied), rtol=1e-6, atol=1e-6 * float(jnp.max(jnp.abs(applied))))


def test_wear_is_proportional_to_the_friction_work(result):
    p = cj.Params()
    c = p.clutch
    r = np.asarray(result.wear_r_m)
    depth = np.asarray(result.wear_depth_m)
    w_f = float(result.energy.friction_work_J)
    # ∝ r (the heat flux of Eq. 11 at uniform pressure), and the volume worn over all N faces,
    # N·∫ h(r) 2πr dr = N·2π·(h(r2)/r2)·(r2³ − r1³)/3, is k_w · W_f
    np.testing.assert_allclose(depth / r, depth[-1] / r[-1], rtol=1e-12)
    volume = float(c.n_pairs) * 2 * np.pi * depth[-1] / r[-1] * (r[-1] ** 3 - r[0] ** 3) / 3
    assert volume == pytest.approx(float(c.specific_wear_m3_J) * w_f, rel=1e-12)
    per_phase = np.asarray(result.phases.wear_depth_max_m)
    expected = (
        float(c.specific_wear_m3_J)
        * np.asarray(result.phases.friction_work_J)
        / float(c.n_pairs)
        * 3
        * float(c.radius_outer_m)
        / (2 * np.pi * float(c.radius_outer_m**3 - c.radius_inner_m**3))
    )
    np.testing.assert_allclose(per_phase, expected, rtol=1e-12, atol=1e-20)
    assert float(result.engagements_to_wear_limit) == pytest.approx(float(c.wear_limit_m) / (depth[-1] / 2), rel=1e-12)


def test_fade_makes_a_hot_disc_lock_later():
    """With a μ(T) table that fades above 35 °C, the second engagement (on the disc the first
    left warm) locks later than with a table that never fades (same program: the table's
    values are leaves), and the first (on a cold disc) alike."""

    def run(factors):
        th = dataclasses.replace(cj.Params().thermal, fade_temperatures_C=(0.0, 35.0, 80.0, 400.0), fade_factors=factors)
        return Cycle(dataclasses.replace(cj.Params(), thermal=th), _schedule(), CONFIG)()

    faded, plain = run((1.0, 1.0, 0.9, 0.6)), run((1.0, 1.0, 1.0, 1.0))
    t_fade = [e["engagement_time_s"] for e in faded.engagements]
    t_plain = [e["engagement_time_s"] for e in plain.engagements]
    assert faded.engagements[1]["start_temperature_max_C"] > 35.0
    assert t_fade[1] > t_plain[1] + 0.005
    assert t_fade[0] - t_plain[0] < t_fade[1] - t_plain[1]


@pytest.mark.slow
def test_gradient_of_the_last_peak_temperature_with_respect_to_a_coast_duration():
    # engage, release, coast, engage: the reverse pass of each kind of phase compiled once
    short = sch.Schedule((sch.engage(ENGAGE_S, "sigmoid"), sch.release(RELEASE_S, ramp_s=0.2), sch.coast(5.0), sch.engage(ENGAGE_S, "sigmoid")))
    cycle = Cycle(cj.Params(), short, CONFIG)

    def last_peak(coast):
        return cycle(coast_s=(coast,)).phases.peak_temperature_C[3]

    g = float(jax.grad(last_peak)(5.0))
    h = 0.25
    fd = (float(last_peak(5.0 + h)) - float(last_peak(5.0 - h))) / (2 * h)
    # (positive here: after 5 s the fan is still spinning down, so a longer coast leaves more
    # slip for the next engagement, which outweighs the disc's slow cooling)
    assert g == pytest.approx(fd, rel=0.02), (g, fd)


def test_gradient_through_a_coast_against_finite_differences():
    """d(mean disc temperature at the end of a coast)/d(its duration) and d/d(conductivity)
    by reverse mode through the cool-down (eigen-decompositions included) against central
    differences."""
    p = cj.Params()
    sim = cj.SimConfig(n_radial=9, n_axial=5, snapshot_times_s=())
    config = CycleConfig(sim=sim, coast_save_dt_s=1.0)
    start = cj.initial_state(p, sim, wear=True)
    z = jnp.linspace(0.0, 1.0, 5)
    start = dataclasses.replace(
        start,
        field_C=start.field_C + 80.0 * z[None, :] ** 2,
        driveline=dataclasses.replace(start.driveline, speed_fan_rad_s=jnp.asarray(300.0), speed_driven_rad_s=jnp.asarray(300.0)),
    )
    plan = coast_plan(4.0, config)
    grid = thermal.make_grid(p.clutch, p.thermal, 9, 5)

    def hot(duration, conductivity):
        q = dataclasses.replace(p, thermal=dataclasses.replace(p.thermal, conductivity_W_m_K=conductivity))
        end, _, _ = run_coast(q, start, thermal.cooling_operator(q, 9, 5), duration, plan, config)
        return jnp.sum(grid.capacity_J_K * end.field_C[:, -1:]) / jnp.sum(grid.capacity_J_K[:, -1:])

    g = jax.grad(hot, argnums=(0, 1))(4.0, 59.19)
    for k, (x, h) in enumerate(((4.0, 0.01), (59.19, 0.5))):
        args = [4.0, 59.19]
        args[k] = x + h
        up = float(hot(*args))
        args[k] = x - h
        fd = (up - float(hot(*args))) / (2 * h)
        assert float(g[k]) == pytest.approx(fd, rel=1e-4), (k, float(g[k]), fd)
    assert float(g[0]) < 0  # the face cools as the coast goes on


def test_validation_before_anything_runs():
    with pytest.raises(cj.ParameterError, match="schedule must be a clutchjax.Schedule"):
        Cycle(cj.Params(), "example", CONFIG)
    with pytest.raises(cj.ParameterError, match="CycleConfig.coast_dt_s"):
        CycleConfig(coast_dt_s=0.0)
    with pytest.raises(cj.ParameterError, match="coast_substep_s"):
        CycleConfig(coast_dt_s=0.1, coast_substep_s=0.2)
    with pytest.raises(cj.ParameterError, match=r"phase 1 \(engage\): duration_s = 5e-05 is shorter than one step"):
        Cycle(cj.Params(), sch.Schedule((sch.engage(5e-5, "sigmoid"),)), CONFIG)
    with pytest.raises(cj.ParameterError, match="profiles has 1 entries; the schedule has 2"):
        Cycle(cj.Params(), _schedule(), CONFIG)(profiles=["sigmoid"])


# -- The command line.

SMALL = ("--n-radial", "11", "--n-axial", "5")
SCHEDULE_TOML = f"""
[[phase]]
kind = "engage"
duration_s = {ENGAGE_S}
strategy = "sigmoid"
[[phase]]
kind = "hold"
duration_s = {HOLD_S}
[[phase]]
kind = "release"
duration_s = {RELEASE_S}
[[phase]]
kind = "coast"
duration_s = 5.0
[[phase]]
kind = "engage"
duration_s = {ENGAGE_S}
strategy = "sigmoid"
"""


def _cli(capsys, *argv):
    from clutchjax import cli

    rc = cli.main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


def test_cli_cycle_json_out_and_resume(capsys, tmp_path):
    import json

    path = tmp_path / "s.toml"
    path.write_text(SCHEDULE_TOML)
    out = tmp_path / "run"
    rc, stdout, err = _cli(capsys, "cycle", "--schedule", str(path), *SMALL, "--out", str(out), "--json")
    assert rc == 0, err
    d = json.loads(stdout)
    assert [e["phase"] for e in d["engagements"]] == [1, 5]
    for key in ("engagement_time_s", "friction_work_J", "peak_temperature_C", "start_temperature_max_C", "peak_jerk_rad_s3"):
        assert all(isinstance(e[key], float) for e in d["engagements"]), key
    for key in ("wear_depth_max_m", "engagements_to_wear_limit", "peak_temperature_C"):
        assert isinstance(d[key], float) and d[key] > 0, key
    assert d["engagements"][1]["start_temperature_max_C"] > d["engagements"][0]["start_temperature_max_C"]
    assert "phase 5/5 (engage" in err  # progress on stderr
    for name in (
        "engagements.csv",
        "engagements.md",
        "phases.csv",
        "history.csv",
        "history.npz",
        "summary.json",
        "cycle_temperature.png",
        "cycle_engagements.png",
        "cycle_wear.png",
    ):
        assert (out / name).stat().st_size > 0, name
    # an interrupted run: the last two phases lost; --resume reads the first three back, recomputes the rest
    (out / "phases" / "phase_004.npz").unlink()
    (out / "phases" / "phase_003.npz").write_bytes(b"not a record")
    rc, stdout2, err2 = _cli(capsys, "cycle", "--schedule", str(path), *SMALL, "--out", str(out), "--json", "--resume")
    assert rc == 0, err2
    assert "phase_003.npz: unreadable or truncated" in err2 and "resuming after phase 3 of 5" in err2
    assert "phase 1/5" not in err2 and "phase 4/5" in err2
    again = json.loads(stdout2)
    assert again["engagements"] == d["engagements"]  # bit for bit
    # another run's records are never read back: a different schedule recomputes everything,
    # named by its file (inputs.json) ...
    path.write_text(SCHEDULE_TOML.replace("duration_s = 5.0", "duration_s = 6.0"))
    rc, stdout3, err3 = _cli(capsys, "cycle", "--schedule", str(path), *SMALL, "--out", str(out), "--json", "--resume")
    assert rc == 0, err3
    assert f"the schedule file {path} has changed since the run stored in {out} read it; starting afresh" in err3 and "phase 1/5" in err3
    assert json.loads(stdout3)["engagements"][1]["start_temperature_max_C"] < d["engagements"][1]["start_temperature_max_C"]
    # ... and, in a folder without that record, by the phase records' own identities
    path.write_text(SCHEDULE_TOML)
    (out / "inputs.json").unlink()
    rc, stdout4, err4 = _cli(capsys, "cycle", "--schedule", str(path), *SMALL, "--out", str(out), "--json", "--resume")
    assert rc == 0 and "the result of other inputs" in err4 and "phase 1/5" in err4, err4
    assert json.loads(stdout4)["engagements"] == d["engagements"]
    # an existing folder needs --resume or --force
    rc, _, err4 = _cli(capsys, "cycle", "--schedule", str(path), *SMALL, "--out", str(out))
    assert rc == 2 and err4.count("\n") == 1 and "already exists" in err4


@pytest.mark.parametrize(
    "text, message",
    [
        ('[[phase]]\nkind = "spin"\nduration_s = 1.0\n', "phase 1"),
        ('[[phase]]\nkind = "engage"\nduration_s = -1.0\nstrategy = "sigmoid"\n', "duration_s"),
        ('[[phase]]\nkind = "engage"\nduration_s = 1.0\nprofile = "missing.json"\n', "missing.json"),
        ('[[phase]]\nkind = "engage"\nduration_s = 1.0\nstrategy = "sigmoid"\ncolour = "red"\n', "colour"),
        ('[[phase]]\nkind = "hold"\nduration_s = 1.0\n', "hold"),
    ],
)
def test_cli_bad_schedules_exit_2_with_one_line(capsys, tmp_path, text, message):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    rc, out, err = _cli(capsys, "cycle", "--schedule", str(path), *SMALL)
    assert rc == 2 and out == ""
    assert err.count("\n") == 1 and message in err and "Traceback" not in err


def test_cli_prints_the_example_schedule_it_runs(capsys):
    rc, out, _ = _cli(capsys, "cycle", "--print-example")
    assert rc == 0
    example = sch.example_schedule()
    read = sch.schedule_from_dict(__import__("tomllib").loads(out))
    assert (read.phases, read.fade) == (example.phases, example.fade)


def test_the_mean_and_coldest_temperature_histories_are_those_of_the_field():
    """ThermalHistory.mean_temperature_C comes from the heat balance, not from the field;
    it must still be the field's heat-capacity-weighted mean at every saved point."""
    p = cj.Params()
    config = dataclasses.replace(SIM, t_end_s=0.8, snapshot_times_s=(0.3, 0.8))
    r = cj.simulate(p, "sigmoid", config)
    grid = thermal.make_grid(p.clutch, p.thermal, SIM.n_radial, SIM.n_axial)
    times = np.asarray(r.history.time_s)
    for t, field in zip(np.asarray(r.thermal.snapshot_times_s), np.asarray(r.thermal.field_C)):
        i = int(np.argmin(np.abs(times - t)))
        mean = float(np.sum(np.asarray(grid.capacity_J_K) * field) / np.sum(np.asarray(grid.capacity_J_K)))
        assert float(r.thermal.history.mean_temperature_C[i]) == pytest.approx(mean, rel=1e-12)
        # the modal solver reads the coolest node off the mid-plane row, the snapshot is the whole
        # field made from the same modes: equal to round-off (and so the coolest node is there)
        assert float(r.thermal.history.min_temperature_C[i]) == pytest.approx(float(field.min()), rel=1e-13, abs=0)
    assert float(r.thermal.history.mean_temperature_C[-1]) > float(p.thermal.initial_temperature_C) + 1.0


def test_a_coast_from_the_steady_state_holds_the_engine_at_its_set_speed(params):
    """The governed engine coasting with the clutch open, from the steady pre-engagement state:
    the governor's integral already holds the drag (c_e + c_c1)·ω_set and the speed error is
    zero, so a coast of 20 s in 0.01 s steps must keep both, to round-off (a governor whose
    error were wrong in the coast would wind its integral up to the torque limit and lift
    the engine some 13 rad/s above ω_set). The fan side, at rest, stays at rest."""
    from clutchjax.model import driveline

    e, c = params.engine, params.clutch
    w_set = cj.rpm_to_rad_s(float(e.speed_rpm))
    y, _ = driveline.open_clutch(params, cj.initial_state(params).driveline, 0.01)

    def body(y, _):
        return driveline.coast_step(params, y, 0.01)[0], None

    y = jax.lax.scan(body, y, None, length=2000)[0]
    assert float(y.speed_engine_rad_s) == pytest.approx(w_set, rel=1e-12)
    assert float(y.governor_integral_Nm) == pytest.approx((float(e.damping_Nms_rad) + float(c.damping_driving_Nms_rad)) * w_set, rel=1e-9)
    assert float(y.speed_fan_rad_s) == 0.0


def _rim_h(th, speed, radius):
    """Eq. 13-14 written out here: h = (λ_air/r)·0.02 Re^0.8 below Re = 2.4e5, 0.35 Re^0.55 above, Re = ω r²/ν."""
    re = abs(speed) * radius**2 / float(th.air_viscosity_m2_s)
    nusselt = 0.02 * re**0.8 if re < 2.4e5 else 0.35 * re**0.55
    return float(th.air_conductivity_W_m_K) / radius * nusselt


def test_a_whole_coast_matches_an_independent_cool_down():
    """A 2 s coast of run_coast itself (the loop that takes each step's rim coefficients at the
    fan side's current speed), against the explicit solver stepped with coefficients computed
    here from Eq. 13-14 at each rim's own radius and at the fan speed of an independent
    integration: the field, the heat convected, and the fan's speed. The outer rim starts
    turbulent and turns laminar as the fan slows; a coefficient taken at the wrong radius, or
    at the wrong side's speed, moves the field by far more than the tolerance (checked below)."""
    p = cj.Params()
    th, c = p.thermal, p.clutch
    # at 0.02 s coast steps: the coast's scheme is first order in its step (the rim sink is
    # applied beside the exact conduction), 0.011 K on this field at the default 0.1 s, 0.0022 K here
    nr, nz, dt, n = 11, 5, 0.02, 100
    config = CycleConfig(sim=SIM, coast_dt_s=dt, coast_substep_s=1e-2, coast_save_dt_s=dt * n)
    grid = thermal.make_grid(c, th, nr, nz)
    x = np.linspace(0.0, 1.0, nr)[:, None]
    field0 = jnp.asarray(30.0 + 110.0 * (2 * x - 1) ** 2 + 15.0 * np.linspace(0.0, 1.0, nz)[None, :])  # both rims hot: each rim's sink matters
    y = cj.DrivelineState(*(jnp.asarray(v) for v in (0.0, 0.0, 628.0, 628.0, 600.0, 600.0, 200.0, 0.0, 0.0, 600.0)))
    state, (_, _, _, _, loss), rows = run_coast(p, cj.State(y, field0), coast_cooling(p, nr, nz), dt * n, coast_plan(dt * n, config), config)

    speeds = _fan_reference(p, 600.0, dt * n, 1e-3, every_s=dt)  # at the end of each coast step, as the coast takes them
    assert speeds.shape == (n,)
    assert float(rows[-1, 7]) == pytest.approx(speeds[-1], abs=0.01)  # rad/s
    r1, r2 = float(c.radius_inner_m), float(c.radius_outer_m)
    re_out = [s * r2**2 / float(th.air_viscosity_m2_s) for s in (speeds[0], speeds[-1])]
    assert re_out[0] > 2.4e5 > re_out[-1]  # both branches of Eq. 14 on the outer rim
    assert thermal.stable_step_s(p, nr, nz, 600.0) > dt / 10  # the explicit steps below are stable

    # each rim's convected heat written out here: h·(rim area of each cell: 2π·r·Δz_k, half
    # cells at the faces)·(T_rim,k − T_air), summed over the explicit steps
    dz = np.full(nz, float(th.thickness_m) / (nz - 1))
    dz[[0, -1]] *= 0.5
    rim_area = 2.0 * np.pi * np.array([r1, r2])[:, None] * dz[None, :]  # (2, Nz) [m²]

    def explicit(sub, h_of):  # sub explicit steps per coast step, each rim's h held over the step
        def one(carry, _, hi, ho):
            f, rims = carry
            h = jnp.stack([hi, ho])
            rims = rims + dt / sub * h * jnp.sum(rim_area * (jnp.stack([f[0], f[-1]]) - 30.0), axis=1)
            return (thermal.step(grid, f, dt / sub, 0.0, hi, ho, r1, r2, 30.0)[0], rims), None

        run = jax.jit(lambda c, hi, ho: jax.lax.scan(lambda c, x: one(c, x, hi, ho), c, None, length=sub)[0])
        carry = (field0, jnp.zeros(2))
        for s in speeds:
            carry = run(carry, *h_of(s))
        return carry

    def reference(h_of):  # Richardson over the explicit solver's first-order time error
        (f20, q20), (f10, q10) = explicit(20, h_of), explicit(10, h_of)
        return 2 * f20 - f10, 2 * q20 - q10

    right, rims = reference(lambda s: (_rim_h(th, s, r1), _rim_h(th, s, r2)))
    err = float(jnp.max(jnp.abs(state.field_C - right)))
    assert err < 4e-3, err  # K
    drop = thermal.heat_content_J(grid, field0, 30.0) - thermal.heat_content_J(grid, right, 30.0)
    own = thermal.heat_content_J(grid, field0, 30.0) - thermal.heat_content_J(grid, state.field_C, 30.0)
    assert loss.shape == (2,)
    assert float(jnp.sum(loss)) == pytest.approx(float(own), rel=1e-9)  # the coast's books: heat lost = heat convected
    assert float(jnp.sum(loss)) == pytest.approx(float(drop), rel=5e-3)
    assert float(jnp.sum(rims)) == pytest.approx(float(drop), rel=1e-6)  # the rim sums written out here hold the explicit books
    # each rim on its own: the outer rim (larger, faster air) carries most of it, and a
    # swap of the two, or a split in proportion to area, is far outside the tolerance
    np.testing.assert_allclose(np.asarray(loss), np.asarray(rims), rtol=5e-3)
    assert float(rims[1]) > 2.0 * float(rims[0]) > 0.0
    assert abs(float(rims[0]) / float(jnp.sum(rims)) - r1 / (r1 + r2)) > 0.05
    # what the tolerance would see: one rim's coefficient at the other rim's radius, or both at
    # the engine side's speed (628 rad/s, held by the governor)
    wrong = {
        "inner at r2": lambda s: (_rim_h(th, s, r2), _rim_h(th, s, r2)),
        "outer at r1": lambda s: (_rim_h(th, s, r1), _rim_h(th, s, r1)),
        "engine side": lambda s: (_rim_h(th, 628.0, r1), _rim_h(th, 628.0, r2)),
    }
    seen = {k: float(jnp.max(jnp.abs(reference(h_of)[0] - right))) for k, h_of in wrong.items()}
    assert all(v > 0.1 for v in seen.values()), seen  # 25 times the tolerance
