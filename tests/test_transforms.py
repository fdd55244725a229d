"""jit, vmap and grad: batched = looped, gradients = finite differences, no recompiles,
dtype preserved."""

import dataclasses
import logging

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import clutchjax as cj

CFG = cj.SimConfig(thermal=False, t_end_s=1.3)


def _with_speed(params, rpm):
    return dataclasses.replace(params, engine=dataclasses.replace(params.engine, speed_rpm=rpm))


def test_vmap_over_speeds_equals_loop(params):
    speeds = jnp.array([3000.0, 4500.0, 6000.0])
    batched = jax.vmap(lambda s: cj.rollout(_with_speed(params, s), cj.Sigmoid(), CFG).metrics)(speeds)
    for i, s in enumerate(speeds):
        single = cj.simulate(_with_speed(params, float(s)), "sigmoid", CFG).metrics
        for key in ("engagement_time_s", "friction_work_J", "peak_torque_Nm", "peak_jerk_rad_s3"):
            assert float(getattr(batched, key)[i]) == pytest.approx(float(getattr(single, key)), rel=1e-10)
    # friction work grows with the input speed (more kinetic energy to give the fan)
    assert np.all(np.diff(np.asarray(batched.friction_work_J)) > 0)


def _metric(profile_fn, key):
    return lambda x: getattr(cj.rollout(cj.default_params(), profile_fn(x), CFG).metrics, key)


@pytest.mark.parametrize("key", ["friction_work_J", "engagement_time_s"])
@pytest.mark.parametrize(
    "profile_fn,x0,h",
    [(lambda r: cj.Sigmoid(rate_per_s=r), 10.0, 1e-4), (lambda r: cj.Linear(rate_Pa_s=r), 793625.45, 0.05)],
    ids=["sigmoid-rate", "linear-rate"],
)
def test_gradient_matches_central_differences(key, profile_fn, x0, h):
    """The metrics are smooth between the kinks where lock-up moves from one time step to
    the next, and sharply curved near them at the default corner width ε = 1e-4, so the
    difference step is kept well inside one smooth piece (relative 1e-5 and 6e-8)."""
    f = _metric(profile_fn, key)
    g = float(jax.grad(f)(x0))
    fd = float((f(x0 + h) - f(x0 - h)) / (2 * h))
    assert np.isfinite(g) and g != 0.0
    assert g == pytest.approx(fd, rel=1e-4)


def test_grad_jacfwd_and_vmap_grad_agree():
    f = _metric(lambda r: cj.Sigmoid(rate_per_s=r), "friction_work_J")
    g_rev = jax.grad(f)(10.0)
    g_fwd = jax.jacfwd(f)(10.0)
    g_vmap = jax.vmap(jax.grad(f))(jnp.array([10.0, 12.0]))
    assert float(g_fwd) == pytest.approx(float(g_rev), rel=1e-10)
    assert float(g_vmap[0]) == pytest.approx(float(g_rev), rel=1e-10)


def test_gradients_wrt_physical_parameters_are_finite_and_match_finite_differences(params):
    def wf(p):
        return cj.rollout(p, cj.Sigmoid(), CFG).metrics.friction_work_J

    grads = jax.grad(wf)(params)
    leaves = jax.tree_util.tree_leaves(grads)
    assert all(np.isfinite(float(x)) for x in leaves)
    # more fan inertia: more kinetic energy to transfer, more friction work
    assert float(grads.fan.inertia_kg_m2) > 0
    # and three of them against central differences. The step h = 1e-6·x keeps both runs on
    # the same lock-up step (at 1e-4·x the lock-up moves by a step and the difference quotient
    # is off by 1e-4); then truncation, O((h/x)²), is negligible and round-off dominates: each
    # run's W_f carries up to n_steps·ε·W_f of it, so the quotient is good to n·ε·W_f/h.
    forward = jax.jit(wf)
    w = float(forward(params))
    for sub, field in (("fan", "inertia_kg_m2"), ("clutch", "mu_coulomb"), ("engine", "speed_rpm")):
        x = float(getattr(getattr(params, sub), field))
        h = 1e-6 * x

        def moved(v, sub=sub, field=field):
            return dataclasses.replace(params, **{sub: dataclasses.replace(getattr(params, sub), **{field: v})})

        fd = (float(forward(moved(x + h))) - float(forward(moved(x - h)))) / (2 * h)
        assert float(getattr(getattr(grads, sub), field)) == pytest.approx(fd, abs=CFG.n_steps * np.finfo(float).eps * w / h), (sub, field)


def test_no_recompilation_on_second_call(params, caplog):
    cfg = cj.SimConfig(thermal=False, t_end_s=0.05)
    cj.simulate(params, cj.Sigmoid(rate_per_s=9.0), cfg)
    with caplog.at_level(logging.WARNING), jax.log_compiles(True):
        cj.simulate(params, cj.Sigmoid(rate_per_s=11.0), cfg)
        cj.simulate(_with_speed(params, 5000.0), cj.Sigmoid(rate_per_s=8.0), cfg)
        cj.simulate(params, cj.Bernstein((0.0, 0.5, 1.0), 1.0), cfg)  # another profile structure: must compile
    compiled = [r.getMessage() for r in caplog.records if r.getMessage().startswith("Compiling jit(rollout_unchecked)")]
    assert len(compiled) == 1, compiled


def test_float32_is_preserved(params):
    p32 = jax.tree_util.tree_map(lambda x: jnp.asarray(x, jnp.float32), params)
    with pytest.warns(cj.PrecisionWarning, match="float32"):  # its energy balance misses by ~10 J: the run says so
        r32 = cj.simulate(p32, "sigmoid", CFG)
    r64 = cj.simulate(params, "sigmoid", CFG)
    assert r32.metrics.friction_work_J.dtype == jnp.float32
    assert r32.history.speed_fan_rad_s.dtype == jnp.float32
    assert r64.metrics.friction_work_J.dtype == jnp.float64
    assert float(r32.metrics.friction_work_J) == pytest.approx(float(r64.metrics.friction_work_J), rel=1e-3)
    assert float(r32.metrics.engagement_time_s) == pytest.approx(float(r64.metrics.engagement_time_s), rel=1e-3)
