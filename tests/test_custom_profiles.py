"""Custom pressure profiles (issue 17): the pytree protocol compiles once for any values of
its leaves and differentiates with respect to them; a plain callable warns that it
recompiles; a Tabulated curve differentiates with respect to its knot times."""

import dataclasses
import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import clutchjax as cj
from clutchjax.model.params import RecompileWarning, check_number
from clutchjax.model.pressure import FunctionProfile, as_profile, profile_pytree
from clutchjax.sim.simulate import rollout_unchecked

P_MAX = 1e6
# the driveline alone, 0.9 s: lock-up near 0.6 s for the profiles below
FAST = cj.SimConfig(thermal=False, t_end_s=0.9, save_dt_s=1e-2, snapshot_times_s=())

TRACES = {"two_stage": 0}


@profile_pytree
class TwoStage:
    """A user's two-stage ramp: steep to (knee_s, knee_Pa), then slower to P_max at end_s."""

    knee_s: float = 0.15
    knee_Pa: float = 4e5
    end_s: float = 0.8

    def __post_init__(self):
        object.__setattr__(self, "knee_s", check_number("TwoStage.knee_s", self.knee_s, lo=0.0, hi=3600.0, unit="s", lo_open=True))

    def unclipped_Pa(self, t, p_max, xp=jnp):
        if isinstance(t, jax.core.Tracer):
            TRACES["two_stage"] += 1  # Python side effect: runs only while JAX traces
        first = self.knee_Pa * t / self.knee_s
        second = self.knee_Pa + (p_max - self.knee_Pa) * (t - self.knee_s) / (self.end_s - self.knee_s)
        return xp.where(t < self.knee_s, first, second)


@pytest.fixture(scope="module")
def sim(params):
    return cj.Simulation(params, FAST)


def _work(sim, profile):
    return float(sim(profile).metrics.friction_work_J)


# ---- the protocol ----------------------------------------------------------------------------


def test_a_pytree_profile_compiles_once_for_any_leaf_values(sim):
    before, traces = rollout_unchecked._cache_size(), TRACES["two_stage"]
    a = sim(TwoStage(0.15, 4e5, 0.8))
    assert rollout_unchecked._cache_size() == before + 1
    traced = TRACES["two_stage"]
    assert traced > traces
    b = sim(TwoStage(0.2, 5e5, 0.7))
    c = sim(TwoStage(knee_s=1, knee_Pa=np.float64(3e5), end_s=np.array(0.9)))  # an int and NumPy scalars: the same program
    assert rollout_unchecked._cache_size() == before + 1  # no second compilation
    assert TRACES["two_stage"] == traced  # and no second trace
    works = [float(r.metrics.friction_work_J) for r in (a, b, c)]
    assert len(set(works)) == 3  # the values did reach the compiled program


def _energy(q):
    """∫₀¹ P dt [Pa·s] by the trapezoidal rule on a fine grid: a cheap functional of the curve."""
    t = jnp.linspace(0.0, 1.0, 20001)
    p = cj.pressure_Pa(q, t, P_MAX)
    return jnp.sum(0.5 * (p[1:] + p[:-1]) * jnp.diff(t))


def test_a_pytree_profile_differentiates_with_respect_to_its_leaves():
    q = TwoStage(0.15, 4e5, 0.8)
    grad = jax.jit(jax.grad(_energy))(q)
    assert type(grad) is TwoStage
    # closed form: ∫ = ½·knee_Pa·knee_s + the second stage's trapezoid up to end_s + P_max·(1 − end_s)
    closed = lambda k, pk, e: 0.5 * pk * k + 0.5 * (pk + P_MAX) * (e - k) + P_MAX * (1.0 - e)  # noqa: E731
    assert float(_energy(q)) == pytest.approx(closed(0.15, 4e5, 0.8), rel=1e-6)
    for field, h in (("knee_s", 1e-5), ("knee_Pa", 1e1), ("end_s", 1e-5)):
        x = getattr(q, field)
        up, down = (float(_energy(dataclasses.replace(q, **{field: x + s * h}))) for s in (1, -1))
        assert float(getattr(grad, field)) == pytest.approx((up - down) / (2 * h), rel=1e-4), field
    assert float(grad.knee_s) == pytest.approx(0.5 * 4e5 - 0.5 * (4e5 + P_MAX), rel=1e-3)


@pytest.mark.slow
def test_the_gradient_of_a_run_with_respect_to_a_pytree_profile_matches_central_differences(sim):
    q = TwoStage(0.15, 4e5, 0.8)
    grad = jax.grad(lambda q: sim(q).metrics.friction_work_J)(q)
    assert type(grad) is TwoStage
    # steps below dt/2: a knee moved by more would cross an evaluation time (n + ½)·dt of the step
    for field, h in (("knee_s", 1e-5), ("knee_Pa", 1.0), ("end_s", 1e-5)):
        x = getattr(q, field)
        up, down = (_work(sim, dataclasses.replace(q, **{field: x + s * h})) for s in (1, -1))
        fd = (up - down) / (2 * h)
        assert float(getattr(grad, field)) == pytest.approx(fd, rel=2e-3), field


def test_pytree_profiles_batch_over_their_leaves(sim):
    batch = TwoStage(np.array([0.15, 0.2]), np.array([4e5, 5e5]), np.array([0.8, 0.7]))
    works = jax.vmap(lambda q: sim(q).metrics.friction_work_J)(batch)
    assert np.allclose(works, [_work(sim, TwoStage(0.15, 4e5, 0.8)), _work(sim, TwoStage(0.2, 5e5, 0.7))], rtol=1e-12)


def test_profile_pytree_checks_at_the_boundary():
    q = TwoStage(1, 4e5, 0.8)
    assert type(q.knee_s) is float and q.knee_s == 1.0  # a Python float: weakly typed, one compilation
    assert isinstance(TwoStage([0.1, 0.2], 4e5, 0.8).knee_s, np.ndarray)
    with pytest.raises(cj.ParameterError, match=r"TwoStage.knee_s = -0.1 is outside"):  # the class's own __post_init__
        TwoStage(-0.1)
    with pytest.raises(cj.ParameterError, match=r"TwoStage.knee_Pa = 'high' is not a number.*static"):
        TwoStage(0.1, "high")
    with pytest.raises(TypeError, match="unclipped_Pa"):

        @profile_pytree
        class NoCurve:
            x: float = 1.0

    # rebuilding from leaves (a gradient, a batch) runs no check: a negative tangent is fine
    leaves, tree = jax.tree_util.tree_flatten(q)
    assert jax.tree_util.tree_unflatten(tree, [-1.0, 0.0, 0.0]).knee_s == -1.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        q.knee_s = 0.2


def test_a_static_field_is_part_of_the_program():
    @profile_pytree(static=("stages",))
    class Steps:
        height_Pa: float = 5e5
        stages: int = 2

        def unclipped_Pa(self, t, p_max, xp=jnp):
            return self.height_Pa * xp.floor(self.stages * t) / self.stages

    f = jax.jit(lambda q: cj.pressure_Pa(q, 0.75, P_MAX))
    assert float(f(Steps(5e5, 2))) == pytest.approx(5e5 * 1 / 2)
    assert float(f(Steps(6e5, 2))) == pytest.approx(6e5 * 1 / 2)
    assert f._cache_size() == 1  # a new leaf value: the same program
    assert float(f(Steps(5e5, 4))) == pytest.approx(5e5 * 3 / 4)
    assert f._cache_size() == 2  # a new static value: a new program
    assert jax.tree_util.tree_leaves(Steps()) == [5e5]


def test_the_pressure_of_a_pytree_profile_is_clipped_to_zero_and_p_max():
    q = TwoStage(0.15, 4e5, 0.8)
    t = np.array([-0.1, 0.075, 0.8, 2.0])
    np.testing.assert_allclose(np.asarray(cj.pressure_Pa(q, t, P_MAX)), [0.0, 2e5, P_MAX, P_MAX], rtol=1e-12)


# ---- plain callables ------------------------------------------------------------------------


def test_a_plain_callable_warns_once_per_new_callable_at_the_callers_line(sim):
    f = lambda t: 3e5 * t  # noqa: E731
    g = lambda t: 4e5 * t  # noqa: E731
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        jax.eval_shape(lambda: sim(f).metrics)  # traced, not run: the warning is raised in Python, at the boundary
        jax.eval_shape(lambda: sim(f).metrics)  # the same callable: silent
        as_profile(f)
        cj.Shifted(f, 0.1)
        as_profile(g)  # a new callable: warned
        FunctionProfile(lambda t: 5e5 * t)  # the explicit wrapper is the silent, deliberate choice
        as_profile(cj.Sigmoid())
        as_profile("linear")
    warned = [w for w in caught if issubclass(w.category, RecompileWarning)]
    assert len(warned) == 2, [str(w.message) for w in caught]
    assert all(w.filename == __file__ for w in warned)  # it points at the user's call, not into the library
    assert "docs/PROFILES.md" in str(warned[0].message) and "profile_pytree" in str(warned[0].message)
    assert issubclass(RecompileWarning, UserWarning)


def test_each_new_plain_callable_is_traced_again(sim):
    """The reason for the warning, counted: a callable is static, a pytree's leaves are not."""
    calls = {"n": 0}

    def make(rate):
        def fn(t):
            calls["n"] += isinstance(t, jax.core.Tracer)
            return rate * t

        return FunctionProfile(fn)

    for rate in (3e5, 4e5, 5e5):
        jax.eval_shape(lambda q: sim(q).metrics, make(rate))
    per_trace = calls["n"] // 3
    assert per_trace > 0 and calls["n"] == 3 * per_trace  # three callables, three traces
    before = TRACES["two_stage"]
    for knee in (0.11, 0.12, 0.13):
        jax.eval_shape(lambda q: sim(q).metrics, TwoStage(knee))
    assert TRACES["two_stage"] - before <= per_trace  # at most one trace for three values


def test_an_unhashable_callable_is_refused_at_the_boundary():
    @dataclasses.dataclass  # eq without frozen: unhashable
    class Curve:
        rate: float

        def __call__(self, t):
            return self.rate * t

    with pytest.raises(cj.ParameterError, match="unhashable callable"):
        as_profile(Curve(3e5))


# ---- Tabulated: differentiable in its times ----------------------------------------------


def test_tabulated_time_gradient_matches_the_slope_formula():
    times, values = np.array([0.0, 0.4, 1.0]), np.array([0.0, 6e5, 9e5])
    t = 0.55
    g = jax.grad(lambda ts: cj.pressure_Pa(cj.Tabulated(ts, values), t, P_MAX))(times)
    # P = p1 + (t − t1)(p2 − p1)/(t2 − t1): dP/dt1 = −s(t2 − t)/(t2 − t1), dP/dt2 = −s(t − t1)/(t2 − t1), s the slope
    s = (values[2] - values[1]) / (times[2] - times[1])
    np.testing.assert_allclose(np.asarray(g), [0.0, -s * (1.0 - t) / 0.6, -s * (t - 0.4) / 0.6], rtol=1e-12)


@pytest.mark.slow
def test_tabulated_gradient_through_a_run_matches_central_differences(sim):
    # the first knot before t = 0, so that no knot sits on an evaluation time (t = 0, (n + ½)·dt)
    times, values = np.array([-0.05, 0.2, 0.7]), np.array([0.0, 5e5, P_MAX])
    work = lambda ts, ps: sim(cj.Tabulated(ts, ps)).metrics.friction_work_J  # noqa: E731
    # the table of a two-stage curve and the pytree of it (independent routes): the same run to round-off
    same = float(work(np.array([0.0, 0.2, 0.7]), values))
    assert same == pytest.approx(_work(sim, TwoStage(0.2, 5e5, 0.7)), rel=1e-9)
    g_t, g_p = jax.grad(work, argnums=(0, 1))(times, values)
    assert np.all(np.isfinite(g_t)) and np.all(np.isfinite(g_p))
    for i in range(3):
        e = np.eye(3)[i]
        # steps below dt/2 = 5e-5 s: a knot moved by more would cross an evaluation time
        fd_t = (float(work(times + 1e-5 * e, values)) - float(work(times - 1e-5 * e, values))) / 2e-5
        fd_p = (float(work(times, values + 1.0 * e)) - float(work(times, values - 1.0 * e))) / 2.0
        assert float(g_t[i]) == pytest.approx(fd_t, rel=2e-3), ("times", i)
        assert float(g_p[i]) == pytest.approx(fd_p, rel=2e-3, abs=1e-9), ("pressures", i)


def test_tabulated_still_refuses_bad_times_and_round_trips_through_a_file():
    with pytest.raises(cj.ParameterError, match="strictly increasing"):
        cj.Tabulated(np.array([0.0, 0.5, 0.5]), np.array([0.0, 1.0, 2.0]))
    tab = cj.Tabulated(np.array([0.0, 0.2, 0.7]), np.array([0.0, 5e5, P_MAX]))
    back = cj.profile_from_dict(cj.profile_to_dict(tab))
    np.testing.assert_array_equal(back.times_s, tab.times_s)
    np.testing.assert_array_equal(back.pressures_Pa, tab.pressures_Pa)
    with pytest.raises(cj.ParameterError, match="cannot write a profile of type TwoStage"):
        cj.profile_to_dict(TwoStage())


def test_a_pytree_profile_leaf_is_a_sample_path_of_a_batch(params):
    from clutchjax.io.batch import get_leaf, set_leaf

    q = TwoStage(0.15, 4e5, 0.8)
    assert get_leaf(params, q, "profile.knee_Pa") == 4e5
    _, moved = set_leaf(params, q, "profile.knee_s", 0.2)
    assert moved == TwoStage(0.2, 4e5, 0.8)
    knees = np.array([0.1, 0.2, 0.4])  # traced through the class's own check (it passes tracers)
    p = jax.vmap(lambda k: cj.pressure_Pa(set_leaf(params, q, "profile.knee_s", k)[1], 0.05, P_MAX))(knees)
    np.testing.assert_allclose(np.asarray(p), 4e5 * 0.05 / knees, rtol=1e-12)
