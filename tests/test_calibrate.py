"""The calibration machinery: bounded transform, residuals, checkpoint and resume."""

import jax.numpy as jnp
import pytest

import clutchjax as cj
from optimize import calibrate as cal


def test_transform_respects_bounds_and_round_trips(params):
    u = cal.to_unconstrained(params)
    back = cal.to_params(u, params)
    for sub, field, lo, hi, _ in cal.FREE:
        v = float(getattr(getattr(params, sub), field))
        b = float(getattr(getattr(back, sub), field))
        assert lo <= b <= hi
        if lo < v < hi:
            assert b == pytest.approx(v, rel=1e-9)
    extreme = cal.to_params(jnp.full(len(cal.FREE), 50.0), params)
    for sub, field, _lo, hi, _ in cal.FREE:
        assert float(getattr(getattr(extreme, sub), field)) == pytest.approx(hi)


def test_every_reported_number_is_a_target():
    keys = {(t.case, t.key) for t in cj.paper.TARGETS}
    for case, values in cj.paper.REPORTED.items():
        for key in values:
            assert (case, key) in keys, (case, key)
    assert all(t.weight == 0 or not t.key.endswith("_time_s") or t.key == "engagement_time_s" for t in cj.paper.TARGETS)


# The kill-and-resume test of the calibration: tests/test_resume.py.
