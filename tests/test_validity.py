"""The traced parameter-range flag (``Metrics.params_valid``) and the float32 precision warning."""

import dataclasses
import math
import warnings

import jax
import numpy as np
import pytest

import clutchjax as cj
from clutchjax.model.config import SimConfig
from clutchjax.model.params import ParameterError, parameter_ranges, validate
from clutchjax.model.validity import PRECISION_RTOL, PrecisionWarning, params_in_range, params_in_range_by_field

# 0.05 s: float32 leaves an energy residual of 0.14 J, 500 x the tolerance (3e-4 J)
SHORT = SimConfig(thermal=False, t_end_s=0.05, save_dt_s=1e-2)


def _with(params, label, value):
    sub, field = label.split(".")
    return dataclasses.replace(params, **{sub: dataclasses.replace(getattr(params, sub), **{field: value})})


def _mu(params, mu):
    return _with(params, "clutch.mu_coulomb", mu)


def test_vmap_flags_the_out_of_range_member():
    # validate cannot see inside vmap: mu_coulomb = 5.0 (valid range [0.05, 1]) runs; the
    # params_valid metric says which member was outside its range
    params = cj.Params()
    sim = cj.Simulation(params, SHORT)
    flags = jax.vmap(lambda mu: sim("sigmoid", _mu(params, mu)).metrics.params_valid)(np.array([0.2449, 5.0]))
    assert flags.dtype == bool
    assert flags.tolist() == [True, False]
    with pytest.raises(ParameterError, match="clutch.mu_coulomb"):
        validate(_mu(params, 5.0))
    assert sim("sigmoid").metrics_dict()["params_valid"] is True


def test_under_jit_and_the_breakdown_names_the_field():
    params = cj.Params()
    flag = jax.jit(params_in_range)
    assert bool(flag(params)) and not bool(flag(_mu(params, 5.0)))
    by_field = jax.jit(params_in_range_by_field)(_mu(params, 5.0))
    assert [k for k, v in by_field.items() if not bool(v)] == ["clutch.mu_coulomb"]
    # every documented range has its entry
    assert set(parameter_ranges()) <= set(by_field)


def _probe_values(rng):
    """At and just beyond each end of the range, and just inside it."""
    lo, hi = float(rng["lo"]), float(rng["hi"])
    out = [lo, hi, np.nextafter(lo, -math.inf), np.nextafter(hi, math.inf), np.nextafter(lo, math.inf), np.nextafter(hi, -math.inf), math.nan, math.inf]
    if rng["whole"]:
        out.append(lo + 0.5)
    return [float(v) for v in out]


def _validate_accepts(params) -> bool:
    try:
        validate(params)
    except ParameterError:
        return False
    return True


def test_the_flag_agrees_with_validate_at_and_beyond_every_bound():
    # validate (NumPy, raises) and params_in_range (jax.numpy, traced) are separate codes of
    # the same rules: at, just outside and just inside both ends of every scalar field,
    # open ends included, they must agree
    params = cj.Params()
    flag = jax.jit(params_in_range)
    ranges = parameter_ranges()
    checked = 0
    for label, rng in ranges.items():
        if rng["kind"] != "scalar":
            continue
        for v in _probe_values(rng):
            p = _with(params, label, v)
            assert bool(flag(p)) == _validate_accepts(p), (label, v)
            checked += 1
    assert checked > 100
    open_ends = [k for k, r in ranges.items() if r["kind"] == "scalar" and r["lo_open"]]
    assert open_ends, "the table has open lower ends; this test must meet one"
    lo = ranges[open_ends[0]]["lo"]
    assert not bool(flag(_with(params, open_ends[0], float(lo))))
    # tables: an entry out of range, or not increasing; and a choice that is not one
    temps = params.thermal.fade_temperatures_C
    for bad in ((temps[1], temps[0]) + tuple(temps[2:]), (-100.0,) + tuple(temps[1:])):
        p = _with(params, "thermal.fade_temperatures_C", bad)
        assert not bool(flag(p)) and not _validate_accepts(p)
    p = _with(params, "engine.model", "diesel")
    assert not bool(params_in_range(p)) and not _validate_accepts(p)


def _float32(params):
    return jax.tree_util.tree_map(lambda x: np.float32(x), params)


def test_float32_run_warns_and_float64_does_not():
    # the library computes in the parameters' dtype: float32 leaves give a float32 run even
    # with x64 on (conftest); its energy balance is off by 0.14 J here, the float64 one by ~1e-7 J
    params = cj.Params()
    with warnings.catch_warnings():
        warnings.simplefilter("error", PrecisionWarning)
        r64 = cj.simulate(params, "sigmoid", SHORT)
    assert r64.metrics.energy_residual_J.dtype == np.float64
    assert abs(float(r64.metrics.energy_residual_J)) < PRECISION_RTOL * abs(float(r64.metrics.engine_work_J))
    p32 = _float32(params)
    with pytest.warns(PrecisionWarning, match="jax_enable_x64") as caught:
        r32 = cj.simulate(p32, "sigmoid", SHORT)
    assert r32.metrics.energy_residual_J.dtype == np.float32
    assert caught[0].filename == __file__  # points at the caller's line
    residual = abs(float(r32.metrics.energy_residual_J))
    assert residual > PRECISION_RTOL * abs(float(r32.metrics.engine_work_J))
    with pytest.warns(PrecisionWarning):
        cj.Simulation(p32, SHORT)("sigmoid")  # the same compiled program as simulate's


@pytest.mark.slow
def test_float32_compiled_run_warns_and_a_traced_one_does_not():
    p32 = _float32(cj.Params())
    sim = cj.Simulation(p32, SHORT)
    with pytest.warns(PrecisionWarning):
        r32 = sim("sigmoid")
    residual = abs(float(r32.metrics.energy_residual_J))
    run = sim.compile("sigmoid")
    with pytest.warns(PrecisionWarning):
        run("sigmoid")
    # traced: nothing is known inside jit, so nothing is said
    with warnings.catch_warnings():
        warnings.simplefilter("error", PrecisionWarning)
        out = jax.jit(lambda p: sim("sigmoid", p).metrics.energy_residual_J)(p32)
    assert abs(float(out) - float(r32.metrics.energy_residual_J)) <= 1e-3 * residual
