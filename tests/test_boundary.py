"""The library boundary: bad values are a ParameterError naming the field, the value and the
valid range, before any computation; NumPy scalars are taken as the numbers they hold.

One test per case: strings, bools and non-finite values for every numeric parameter field;
NumPy scalars accepted (and giving the same results as Python numbers); counts must be
whole numbers; profile constructors check their fields; profile times are bounded;
SimConfig accepts NumPy scalars and refuses bad values; check_step checks its step;
simulate/rollout check the types of their arguments.
"""

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import clutchjax as cj
from clutchjax.model.params import SUBSYSTEMS, range_text, is_real_number

DRIVELINE = cj.SimConfig(thermal=False, t_end_s=0.05)


def _replace(params, sub, **kw):
    return dataclasses.replace(params, **{sub: dataclasses.replace(getattr(params, sub), **kw)})


def _fields(table):
    return [(n, f) for n, cls in SUBSYSTEMS.items() for f in dataclasses.fields(cls) if not f.metadata.get("static") and bool(f.metadata.get("table")) == table]


SCALARS = _fields(table=False)
TABLES = _fields(table=True)
IDS = lambda x: getattr(x, "name", x)  # noqa: E731


def _raises(fn, *parts):
    """``fn()`` raises a one-line ParameterError whose message contains every part."""
    with pytest.raises(cj.ParameterError) as err:
        fn()
    msg = str(err.value)
    assert "\n" not in msg, msg
    for part in parts:
        assert part in msg, f"{part!r} not in {msg!r}"
    return msg


def test_is_real_number():
    for x in (1, 1.5, np.float32(2.0), np.float64(2.0), np.int64(3), np.uint8(3), np.array(4.0), np.array(5)):
        assert is_real_number(x), repr(x)
    for x in (True, False, np.True_, "6000", None, 1 + 2j, np.array([1.0]), np.array(True), np.array("1"), jnp.array(1.0), [1.0]):
        assert not is_real_number(x), repr(x)


# 1. strings


@pytest.mark.parametrize("name,field", SCALARS, ids=IDS)
def test_numeric_strings_are_refused_for_every_field(params, name, field):
    meta = field.metadata
    text = f"{getattr(getattr(params, name), field.name):g}"  # the default, as a string
    _raises(lambda: cj.validate(_replace(params, name, **{field.name: text})), f"{name}.{field.name} = '{text}' must be a number", range_text(meta))


@pytest.mark.parametrize("name,field", TABLES, ids=IDS)
def test_tables_hold_numbers_only(params, name, field):
    good = getattr(getattr(params, name), field.name)
    for bad in ((str(good[0]),) + tuple(good[1:]), (True,) + tuple(good[1:]), "0, 1", None):
        _raises(
            lambda bad=bad: cj.validate(_replace(params, name, **{field.name: bad})),
            f"{name}.{field.name} = ",
            "must be a tuple of numbers",
            range_text(field.metadata),
        )


def test_a_string_speed_no_longer_reaches_jax(params):
    msg = _raises(lambda: cj.validate(_replace(params, "engine", speed_rpm="6000")), "engine.speed_rpm = '6000' must be a number", "(0, 12000] r/min")
    assert msg == "engine.speed_rpm = '6000' must be a number; valid range (0, 12000] r/min"


# 2. bools


@pytest.mark.parametrize("name,field", SCALARS, ids=IDS)
def test_bools_are_refused_for_every_field(params, name, field):
    for flag in (True, False, np.True_):
        _raises(
            lambda flag=flag: cj.validate(_replace(params, name, **{field.name: flag})),
            f"{name}.{field.name} = ",
            "must be a number, not a bool",
            range_text(field.metadata),
        )
    _raises(lambda: cj.validate(_replace(params, name, **{field.name: np.array([True, False])})), f"{name}.{field.name}", "not a bool")


# 3. non-finite values


@pytest.mark.parametrize("name,field", SCALARS + TABLES, ids=IDS)
def test_non_finite_values_are_refused_for_every_field(params, name, field):
    good = getattr(getattr(params, name), field.name)
    for bad in (math.nan, math.inf, -math.inf, np.float32("nan")):
        value = (bad,) + tuple(good[1:]) if field.metadata.get("table") else bad
        msg = _raises(
            lambda value=value: cj.validate(_replace(params, name, **{field.name: value})),
            f"{name}.{field.name} = ",
            "valid range",
            range_text(field.metadata),
        )
        assert "is not finite" in msg
    if not field.metadata.get("table"):  # one bad element of a batch
        _raises(lambda: cj.validate(_replace(params, name, **{field.name: np.array([float(good), math.nan])})), f"{name}.{field.name} = nan is not finite")


# 4. NumPy scalars accepted, and the same as Python numbers


@pytest.mark.parametrize("name,field", SCALARS, ids=IDS)
def test_numpy_scalars_are_accepted_for_every_field(params, name, field):
    good = getattr(getattr(params, name), field.name)
    kinds = [np.float64, np.float32, np.array] + ([np.int64] if float(good).is_integer() else [])
    for kind in kinds:
        p = _replace(params, name, **{field.name: kind(good)})
        assert cj.validate(p) is p
        stored = getattr(getattr(p, name), field.name)
        assert type(stored) in (int, float) and stored == float(kind(good))  # made the Python number it holds


def test_numpy_scalars_in_tables_are_accepted(params):
    p = _replace(params, "thermal", fade_factors=tuple(np.float32(v) for v in params.thermal.fade_factors))
    assert cj.validate(p) is p and all(type(v) is float for v in p.thermal.fade_factors)
    cj.validate(_replace(params, "thermal", fade_temperatures_C=np.array([0.0, 250.0, 300.0, 400.0])))


def test_batched_and_traced_leaves_still_work(params):
    cj.validate(_replace(params, "engine", speed_rpm=np.array([1000.0, 6000.0])))  # every element checked
    _raises(lambda: cj.validate(_replace(params, "engine", speed_rpm=np.array([1000.0, 13000.0]))), "engine.speed_rpm = 13000 is outside")
    cj.validate(_replace(params, "engine", speed_rpm=jnp.array([1000.0, 6000.0])))
    # a tracer is skipped (validate before transforming), and is not made a Python number
    out = jax.jit(lambda s: cj.validate(_replace(params, "engine", speed_rpm=s)).engine.speed_rpm * 2.0)(3000.0)
    assert float(out) == 6000.0
    grad = jax.grad(lambda s: cj.validate(_replace(params, "clutch", mu_static=s)).clutch.mu_static ** 2)(0.3)
    assert float(grad) == pytest.approx(0.6)


def test_numpy_scalars_give_the_same_run_as_python_numbers(params):
    """np.float32(6000.0) is 6000 exactly: the run must be the float64 one, not a float32
    run (one float32 leaf would otherwise set the precision of the whole simulation)."""
    ref = cj.simulate(params, cj.Sigmoid(10.0, 0.5), DRIVELINE).metrics_dict()
    p = _replace(params, "engine", speed_rpm=np.float32(6000.0), inertia_kg_m2=np.array(1.5))
    p = _replace(p, "clutch", n_pairs=np.int64(2), pressure_max_Pa=np.float32(1e6))
    config = cj.SimConfig(thermal=np.bool_(False), t_end_s=np.float64(0.05), dt_s=np.float64(1e-4), n_axial=np.int64(61))
    res = cj.simulate(p, cj.Sigmoid(np.float32(10.0), np.float64(0.5)), config)
    assert res.history.time_s.dtype == jnp.float64
    assert res.metrics_dict() == ref


# 5. counts are whole numbers


def test_counts_must_be_whole_numbers(params):
    counts = [f"{n}.{f.name}" for n, f in SCALARS if f.metadata.get("whole")]
    assert counts == ["clutch.n_pairs"] and cj.parameter_ranges()["clutch.n_pairs"]["whole"]
    for bad in (2.5, 8.5, np.float64(3.25)):
        msg = _raises(
            lambda bad=bad: cj.validate(_replace(params, "clutch", n_pairs=bad)), f"clutch.n_pairs = {float(bad):g} must be a whole number", "[1, 16]"
        )
        assert msg.startswith("clutch.n_pairs")
    _raises(lambda: cj.validate(_replace(params, "clutch", n_pairs=np.array([2.0, 2.5]))), "clutch.n_pairs = 2.5 must be a whole number")
    for good in (8.0, 8, np.int64(8), np.float32(8.0), np.array([2.0, 4.0])):
        cj.validate(_replace(params, "clutch", n_pairs=good))
    # the thermal model's own rule stays: an even number, tested at both ends of n_pairs's
    # range [1, 16] (the bottom, 1, is valid for the driveline but not for the field) and next to them
    grid = cj.SimConfig(n_radial=11, n_axial=6)
    for good in (2, 2.0, 16, np.int64(14)):
        cj.thermal_plan(_replace(params, "clutch", n_pairs=good), grid)
    for bad in (1, 3.0, 15):
        cj.validate(_replace(params, "clutch", n_pairs=bad))  # a valid parameter set...
        with pytest.raises(cj.ParameterError, match=f"clutch.n_pairs = {bad:g} must be an even whole number"):
            cj.thermal_plan(_replace(params, "clutch", n_pairs=bad), grid)  # ...without a thermal model


# 6. profile constructors

PROFILE_FIELDS = [
    (cj.Linear, "rate_Pa_s", 793625.45),
    (cj.Sigmoid, "rate_per_s", 10.0),
    (cj.Sigmoid, "midpoint_s", 0.5),
    (cj.Exponential, "rate_per_s", 6.0323),
    (cj.Quartic, "coef_Pa_s4", 396700.0),
]


@pytest.mark.parametrize("cls,field,good", PROFILE_FIELDS, ids=[f"{c.__name__}.{f}" for c, f, _ in PROFILE_FIELDS])
def test_profile_constructors_check_their_fields(cls, field, good):
    label = f"{cls.__name__}.{field}"
    _raises(lambda: cls(**{field: str(good)}), f"{label} = '{good}' must be a number", "valid range")
    _raises(lambda: cls(**{field: True}), f"{label} = True must be a number, not a bool", "valid range")
    for bad in (math.nan, math.inf, -math.inf):
        _raises(lambda bad=bad: cls(**{field: bad}), f"{label} = {bad} is not finite", "valid range")
    _raises(lambda: cls(**{field: -1.0}), f"{label} = -1 is outside the valid range")
    _raises(lambda: cls(**{field: None}), f"{label} = None must be a number")
    t = np.linspace(0.0, 2.0, 21)
    ref = np.asarray(cj.pressure_Pa(cls(**{field: good}), t, 1e6, np))
    for kind in (np.float64, np.array) + ((np.float32,) if float(np.float32(good)) == good else ()):
        prof = cls(**{field: kind(good)})
        assert type(getattr(prof, field)) is float
        np.testing.assert_array_equal(np.asarray(cj.pressure_Pa(prof, t, 1e6, np)), ref)


def test_every_profile_field_has_a_documented_range():
    from clutchjax.model.pressure import PROFILE_RANGES

    for cls in (cj.Linear, cj.Sigmoid, cj.Exponential, cj.Quartic):
        fields = {f.name for f in dataclasses.fields(cls)}
        assert set(PROFILE_RANGES[cls.__name__]) == fields
        for field, spec in PROFILE_RANGES[cls.__name__].items():
            assert spec["lo"] < spec["hi"] and math.isfinite(spec["hi"]) and spec["unit"] and spec["why"], f"{cls.__name__}.{field}"
            assert f"{field}: " in cls.__doc__ and f"[{spec['unit']}]" in cls.__doc__, f"{cls.__name__}.{field}: state the unit and the range"


def test_family_constructors_check_their_fields():
    _raises(lambda: cj.Monotone(np.full(4, 0.25), "1.5"), "Monotone.t_span_s = '1.5' must be a number", "(0, 3600] s")
    _raises(lambda: cj.Bernstein(np.full(4, 0.25), True), "Bernstein.t_span_s = True must be a number", "(0, 3600] s")
    _raises(lambda: cj.Bernstein(np.full(4, 0.25), math.nan), "Bernstein.t_span_s = nan must be in (0, 3600] s")
    _raises(lambda: cj.Monotone(["0.1", "0.2"]), "Monotone.increments = ['0.1', '0.2'] must be an array of numbers")
    _raises(lambda: cj.Bernstein(np.array([True, False])), "Bernstein.coefficients", "must be an array of numbers")
    _raises(lambda: cj.Monotone(np.full(4, 0.25), 1.0, rate_limit_Pa_s=True), "Monotone.rate_limit_Pa_s = True must be a finite number > 0", "(0, 1e+11] Pa/s")
    _raises(lambda: cj.Monotone(np.full(4, 0.25), 1.0, rate_limit_Pa_s="2e6"), "Monotone.rate_limit_Pa_s = '2e6' must be a finite number > 0")
    _raises(lambda: cj.Monotone(np.full(4, 0.25), 1.0, rate_limit_Pa_s=math.inf), "Monotone.rate_limit_Pa_s = inf")
    # NumPy scalars are the numbers they hold (the rate limit is static: it must hash as a float)
    m = cj.Monotone(np.full(4, 0.25), np.float64(1.0), rate_limit_Pa_s=np.float32(2e6))
    assert type(m.t_span_s) is float and type(m.rate_limit_Pa_s) is float and m.rate_limit_Pa_s == 2e6
    b = cj.Bernstein([0.0, 0.5, 1.0], np.int64(1))  # a list becomes an array leaf
    assert isinstance(b.coefficients, np.ndarray) and b.t_span_s == 1 and len(jax.tree_util.tree_leaves(b)) == 2


def test_rebuilt_profiles_are_not_validated():
    """JAX rebuilds profiles without __init__ (tangents, batches): no check runs there."""
    neg = jax.tree_util.tree_map(lambda x: -x, cj.Sigmoid())
    assert neg.rate_per_s == -10.0
    g = jax.grad(lambda m: cj.pressure_Pa(cj.Sigmoid(10.0, m), 0.5, 1e6))(0.5)
    assert float(g) == pytest.approx(-1e6 * 10.0 / 4)
    batched = jax.vmap(lambda r: cj.pressure_Pa(cj.Linear(r), 1.0, 1e6))(jnp.array([1e5, 2e5]))
    np.testing.assert_allclose(np.asarray(batched), [1e5, 2e5])


# 7. profile times are bounded


def test_profile_times_are_bounded():
    # each of these overflowed (t − 1e308, 1e308 − (−1e308)) and silently gave zero pressure
    _raises(lambda: cj.Tabulated(times_s=[-1e308, 1e308], pressures_Pa=[0.0, 1e6]), "Tabulated.times_s[0] = -1e+308 is outside the valid range [-3600, 3600] s")
    _raises(lambda: cj.Tabulated(times_s=[0.0, 1e308], pressures_Pa=[0.0, 1e6]), "Tabulated.times_s[1] = 1e+308 is outside the valid range [-3600, 3600] s")
    _raises(lambda: cj.Sigmoid(10.0, 1e308), "Sigmoid.midpoint_s = 1e+308 is outside the valid range [0, 3600] s")
    _raises(lambda: cj.Sigmoid(10.0, -1e308), "Sigmoid.midpoint_s = -1e+308 is outside the valid range [0, 3600] s")
    _raises(lambda: cj.Bernstein(np.full(4, 0.5), 1e308), "Bernstein.t_span_s = 1e+308 must be in (0, 3600] s")
    _raises(lambda: cj.Monotone(np.full(4, 0.25), 1e308), "Monotone.t_span_s = 1e+308 must be in (0, 3600] s")
    _raises(
        lambda: cj.Tabulated(times_s=[0.0, math.inf], pressures_Pa=[0.0, 1e6]), "Tabulated.times_s must be finite and strictly increasing", "[-3600, 3600] s"
    )
    _raises(
        lambda: cj.Tabulated(times_s=[0.0, 1.0], pressures_Pa=[0.0, 1e300]), "Tabulated.pressures_Pa[1] = 1e+300 is outside the valid range [-1e+09, 1e+09] Pa"
    )
    _raises(lambda: cj.Tabulated(times_s=["0", "1"], pressures_Pa=[0.0, 1e6]), "Tabulated.times_s = ['0', '1'] must be an array of numbers")
    # the ends of the ranges are valid, and a table from lists works (it is stored as an array)
    tab = cj.Tabulated(times_s=[-3600.0, 0.0, 3600.0], pressures_Pa=[0.0, 0.0, 3.6e6])
    assert float(cj.pressure_Pa(tab, 1800.0, 1e7)) == pytest.approx(1.8e6)
    assert float(cj.pressure_Pa(cj.Sigmoid(10.0, 3600.0), 3600.0, 1e6)) == pytest.approx(5e5)
    cj.Bernstein(np.full(4, 0.5), 3600.0)


# 8. SimConfig


@pytest.mark.parametrize(
    "field",
    [
        "dt_s",
        "t_end_s",
        "save_dt_s",
        "lockup_smoothing",
        "jerk_filter_s",
        "response_speed_fraction",
        "peak_sharpness_per_K",
        "jerk_sharpness_s3_rad",
        "thermal_dt_s",
    ],
)
def test_config_refuses_strings_bools_and_non_finite_values(field):
    for bad, part in (
        ("1e-4", "must be a finite number"),
        (True, "not a bool"),
        (math.nan, "is not finite"),
        (math.inf, "is not finite"),
        (np.array([1e-4]), "must be a finite number"),
    ):
        _raises(lambda bad=bad: cj.SimConfig(**{field: bad}), f"config.{field} = ", part, "valid range (0, ")


def test_config_accepts_numpy_scalars():
    config = cj.SimConfig(
        dt_s=np.float64(1e-4), t_end_s=np.array(3.0), n_radial=np.int64(401), n_axial=np.int64(61), thermal=np.bool_(True), snapshot_times_s=(np.float32(0.5),)
    )
    assert config == cj.SimConfig(snapshot_times_s=(0.5,)) and hash(config) == hash(cj.SimConfig(snapshot_times_s=(0.5,)))
    assert type(config.dt_s) is float and type(config.n_axial) is int and type(config.thermal) is bool
    assert cj.SimConfig(n_radial=61.0).n_radial == 61 and type(cj.SimConfig(n_radial=61.0).n_radial) is int
    for bad in (61.5, "61", True, math.nan, np.float64(2.0), 10**400):
        _raises(lambda bad=bad: cj.SimConfig(n_radial=bad), "config.n_radial = ", "must be an integer in [3, 20001]")
    _raises(lambda: cj.SimConfig(thermal="yes"), "config.thermal = 'yes' must be True or False")
    _raises(lambda: cj.SimConfig(snapshot_times_s=(0.1, "0.2")), "config.snapshot_times_s = ", "must be a tuple of times >= 0 s")
    _raises(lambda: cj.SimConfig(snapshot_times_s=(True,)), "config.snapshot_times_s = (True,)")


# 9. check_step


def test_check_step_checks_the_step(params):
    ref = cj.check_step(params, 1e-4)
    assert cj.check_step(params, np.float64(1e-4)) == ref and cj.check_step(params, np.array(1e-4)) == ref
    assert cj.check_step(params, cj.SimConfig(dt_s=np.float64(1e-4))) == ref
    for bad, part in (
        (math.nan, "dt_s = nan is not finite"),
        (math.inf, "dt_s = inf is not finite"),
        (0.0, "dt_s = 0 is outside"),
        (-1e-4, "dt_s = -0.0001 is outside"),
    ):
        _raises(lambda bad=bad: cj.check_step(params, bad), part, "valid range (0, 0.1] s")
    _raises(lambda: cj.check_step(params, True), "dt_s = True must be a finite number, not a bool")
    _raises(lambda: cj.check_step(params, "1e-4"), "dt_s = '1e-4' must be a finite number")
    for bad in (None, [1e-4], {"dt_s": 1e-4}):
        _raises(lambda bad=bad: cj.check_step(params, bad), "must be a clutchjax.SimConfig or a time step dt_s in (0, 0.1] s")
    # batched parameters: the periods cannot be computed here (NaN), but the step is still checked
    batched = _replace(params, "engine", inertia_kg_m2=np.array([1.5, 2.0]))
    assert math.isnan(cj.check_step(batched, 1e-4))
    _raises(lambda: cj.check_step(batched, math.nan), "dt_s = nan is not finite")


# 10. simulate / rollout


def test_simulate_and_rollout_check_their_argument_types(params):
    msg = _raises(lambda: cj.simulate(params, "sigmoid", config="x"), "config = 'x' must be a clutchjax.SimConfig")
    assert "None" in msg  # simulate's config may be left out
    _raises(lambda: cj.simulate(params, "sigmoid", config=1e-4), "config = 0.0001 must be a clutchjax.SimConfig")
    _raises(lambda: cj.simulate({"engine": {}}, "sigmoid", DRIVELINE), "params must be a clutchjax.Params, got dict")
    _raises(lambda: cj.rollout(params, cj.Sigmoid(), "x"), "config = 'x' must be a clutchjax.SimConfig")
    _raises(lambda: cj.rollout(params.engine, cj.Sigmoid(), DRIVELINE), "params must be a clutchjax.Params, got Engine")
    _raises(lambda: cj.simulate(params, cj.Sigmoid(rate_per_s="10"), DRIVELINE), "Sigmoid.rate_per_s = '10' must be a number")
