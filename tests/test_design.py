"""A clutch design over its duty cycle (clutchjax.studies.design): at the starting set's own
geometry it is the cycle's numbers exactly; its metrics' derivatives with respect to r1, r2,
H_f and P_max agree with central differences; the margins follow their definitions."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import clutchjax as cj
from clutchjax.model import geometry
from clutchjax.studies import schedule as sch
from clutchjax.studies.cycle import Cycle, CycleConfig
from clutchjax.studies.design import MARGINS, DesignProblem
from clutchjax.studies.requirements import DESIGN_VARIABLES, requirements_from_dict

# test_cycle.py's grid and phase lengths: the phases share its compiled programs
SIM = cj.SimConfig(n_radial=11, n_axial=5, snapshot_times_s=())
CONFIG = CycleConfig(sim=SIM)
SCHEDULE = sch.Schedule((sch.engage(1.3, "sigmoid"), sch.hold(0.3), sch.release(0.4, ramp_s=0.2), sch.coast(5.0)), fade=True, source="test schedule")
REQ = {
    "format": "clutchjax-requirements/1",
    "requirements": {"lockup_deadline_s": 1.25, "temperature_limit_C": 250.0, "wear_life_engagements": 1500, "holding_margin": 1.5},
    "bounds": {
        "radius_inner_m": [0.04, 0.08],
        "radius_outer_m": [0.07, 0.12],
        "thickness_m": [0.006, 0.025],
        "pressure_max_Pa": [0.5e6, 2e6],
        "n_pairs": [2, 4],
    },
}


@pytest.fixture(scope="module")
def problem():
    return DesignProblem(requirements_from_dict(REQ), config=CONFIG, schedule=SCHEDULE)


@pytest.mark.slow  # 35 s: the default suite was over its 10 minutes
def test_default_geometry_is_the_cycle_bit_for_bit(problem):
    m = problem.evaluate(None, 2)
    ref = Cycle(cj.Params(), SCHEDULE, CONFIG)()
    assert float(m.peak_temperature_C) == float(ref.peak_temperature_C)
    assert float(m.engagements_to_wear_limit) == float(ref.engagements_to_wear_limit)
    assert float(m.engagement_time_s[0]) == float(ref.phases.engagement_time_s[0])
    assert float(m.locked[0]) == 1.0
    # and the explicit values give the same numbers
    p = cj.Params()
    same = problem.evaluate({"radius_inner_m": p.clutch.radius_inner_m, "radius_outer_m": p.clutch.radius_outer_m, "thickness_m": p.thermal.thickness_m}, 2)
    assert float(same.peak_temperature_C) == float(ref.peak_temperature_C)


@pytest.mark.slow  # 48 s in the default suite, its second-longest test
def test_one_program_for_every_count_is_each_counts_own_cycle(problem):
    """evaluate_any_count runs the starting count's cycle with the count as a number: the
    same numbers, bit for bit, as the cycle built for that count (and traced, under jit)."""
    v = {"thickness_m": 0.012, "radius_outer_m": 0.095}
    own = problem.evaluate(v, 4)
    shared = problem.evaluate_any_count(v, 4.0)
    jitted = jax.jit(lambda n: problem.evaluate_any_count(v, n))(jnp.asarray(4.0))
    for name in ("mass_kg", "inertia_kg_m2", "capacity_Nm", "peak_temperature_C", "engagements_to_wear_limit", "engagement_time_s"):
        assert np.array_equal(np.asarray(getattr(own, name)), np.asarray(getattr(shared, name))), name
        np.testing.assert_allclose(np.asarray(getattr(jitted, name)), np.asarray(getattr(own, name)), rtol=1e-10, err_msg=name)


def test_pack_numbers_are_the_geometry_modules(problem):
    m = problem.evaluate(None, 4)
    p = geometry.with_geometry(cj.Params(), n_pairs=4.0)
    assert float(m.mass_kg) == pytest.approx(float(geometry.pack_mass_kg(p)), rel=1e-15)
    # four pairs: two friction discs, three steel plates, by hand
    disc = 7455.0 * math.pi * (0.1**2 - p.clutch.radius_inner_m**2) * 0.017
    steel = 7850.0 * math.pi * (0.1**2 - p.clutch.radius_inner_m**2) * 0.004
    assert float(m.mass_kg) == pytest.approx(2 * disc + 3 * steel, rel=1e-3)
    assert float(m.capacity_Nm) == pytest.approx(2.0 * float(problem.evaluate(None, 2).capacity_Nm), rel=1e-12)
    # four pairs lock sooner and run cooler than two
    two = problem.evaluate(None, 2)
    assert float(m.engagement_time_s[0]) < float(two.engagement_time_s[0])
    assert float(m.peak_temperature_C) < float(two.peak_temperature_C)


def test_margins_follow_their_definitions(problem):
    m = problem.evaluate(None, 2)
    g = problem.margins(m)
    assert set(g) == set(MARGINS)
    r = problem.requirements
    assert float(g["lockup"]) == pytest.approx((1.25 - float(m.engagement_time_s[0])) / 1.25, rel=1e-12)
    assert float(g["temperature"]) == pytest.approx((250.0 - float(m.peak_temperature_C)) / (250.0 - float(m.initial_temperature_C)), rel=1e-12)
    assert float(g["wear_life"]) == pytest.approx(math.log(float(m.engagements_to_wear_limit) / 1500.0), rel=1e-12)
    assert float(g["holding"]) == pytest.approx(float(m.capacity_Nm) / (r.holding_margin * float(m.fan_load_Nm)) - 1.0, rel=1e-12)
    # the fan's load at the top speed, Eq. 6 by hand: a·exp(ω/(b·ω0)) − c
    fan = cj.Params().fan
    x = 6000.0 / float(fan.reference_speed_rpm)
    by_hand = float(fan.load_scale_Nm) * math.exp(x / float(fan.load_rate)) - float(fan.load_offset_Nm)
    assert float(m.fan_load_Nm) == pytest.approx(by_hand, rel=1e-12)
    # an engagement that does not lock has at most a zero lock-up margin, whatever its time
    unlocked = m.__class__(**{**m.__dict__, "locked": jnp.zeros_like(m.locked), "engagement_time_s": jnp.full_like(m.engagement_time_s, 0.5)})
    assert float(problem.margins(unlocked)["lockup"]) == 0.0


def _metrics(problem, x):
    v = dict(zip(DESIGN_VARIABLES, x))
    m = problem.evaluate(v, 2)
    return jnp.stack([m.mass_kg, m.capacity_Nm, m.peak_temperature_C, m.engagements_to_wear_limit, m.engagement_time_s[0]])


@pytest.mark.slow
def test_gradients_against_central_differences(problem):
    """d(mass, capacity, peak temperature over the cycle, wear life, lock-up time)/d(r1, r2,
    H_f, P_max), forward mode through the cycle against central differences."""
    p = cj.Params()
    x0 = np.array([p.clutch.radius_inner_m, p.clutch.radius_outer_m, p.thermal.thickness_m, p.clutch.pressure_max_Pa])
    f = jax.jit(lambda x: _metrics(problem, x))
    jac = np.asarray(jax.jacfwd(f)(jnp.asarray(x0)))
    for j in range(4):
        h = 1e-4 * x0[j]
        e = np.zeros(4)
        e[j] = h
        fd = (np.asarray(f(jnp.asarray(x0 + e))) - np.asarray(f(jnp.asarray(x0 - e)))) / (2 * h)
        for i, name in enumerate(("mass", "capacity", "peak temperature", "wear life", "lock-up time")):
            scale = abs(fd[i]) + 1e-9 * abs(float(f(jnp.asarray(x0))[i])) / x0[j]
            assert abs(jac[i, j] - fd[i]) <= 2e-3 * scale, (name, list(DESIGN_VARIABLES)[j], jac[i, j], fd[i])


def test_bad_arguments_are_refused():
    req = requirements_from_dict(REQ)
    with pytest.raises(cj.ParameterError, match="requirements must be"):
        DesignProblem({"lockup": 1.0})
    with pytest.raises(cj.ParameterError, match="schedule must be"):
        DesignProblem(req, schedule="three conversions")
    with pytest.raises(cj.ParameterError, match="no engage phase"):
        DesignProblem(req, config=CONFIG, schedule=sch.Schedule((sch.coast(5.0),), source="coast only"))
    problem = DesignProblem(req, config=CONFIG, schedule=SCHEDULE)
    with pytest.raises(cj.ParameterError, match="design variable 'radius_m'"):
        problem.params_for({"radius_m": 0.1})


@pytest.mark.slow  # one vmapped cycle program (about 60 s)
def test_scattered_margins_are_each_clutchs_own(problem):
    """The margins of a batch of scattered clutches in one vmap equal each clutch's margins
    evaluated alone (member by member), and the clutches do scatter."""
    from clutchjax.studies.uncertainty import default_uncertainty, member, sample_params

    unc = default_uncertainty()
    batched, _ = sample_params(unc, problem.params, 3, seed=7, stream="test")
    v = {"thickness_m": 0.012, "radius_outer_m": 0.095}
    together = problem.scattered_margins(v, 2, batched, unc.paths)
    for i in range(3):
        alone = problem.margins(problem.evaluate(v, 2, params=member(batched, i)))
        for k in MARGINS:
            assert float(together[k][i]) == pytest.approx(float(alone[k]), rel=1e-9, abs=1e-12), (i, k)
    assert len({round(float(x), 9) for x in together["lockup"]}) == 3
