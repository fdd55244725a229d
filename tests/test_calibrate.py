"""The calibration machinery: bounded transform, residuals, checkpoint and resume."""

import math

import jax.numpy as jnp
import numpy as np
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


@pytest.mark.slow
def test_interrupted_calibration_resumes_to_the_same_point(tmp_path):
    cfg = cj.SimConfig(n_radial=21, n_axial=5, snapshot_times_s=())
    kw = dict(lr=0.05, checkpoint_every=1, config=cfg, write_report=False, log=lambda m: None, patience=100)
    cal.calibrate(tmp_path / "a", steps=2, **kw)
    resumed = cal.calibrate(tmp_path / "a", steps=4, **kw)
    straight = cal.calibrate(tmp_path / "b", steps=4, **kw)
    assert resumed["steps"] == straight["steps"] == 4
    assert np.allclose(resumed["last_u"], straight["last_u"], rtol=0, atol=1e-12)
    assert math.isfinite(resumed["loss"]) and resumed["loss"] == pytest.approx(straight["loss"], rel=1e-12)
    assert sorted(p.name for p in (tmp_path / "a").iterdir()) == ["checkpoint.npz"]  # no temporary left behind
