"""The calibration machinery (clutchjax.studies.calibration): bounded transform, targets, residuals;
the paper study's entry point (optimize/calibrate.py). The kill-and-resume test of the
calibration: tests/test_resume.py."""

import dataclasses
import math

import jax.numpy as jnp
import numpy as np
import pytest

import clutchjax as cj
from clutchjax.studies import calibration as cal
from clutchjax import cli


def test_transform_respects_bounds_and_round_trips(params):
    u = cal.to_unconstrained(params)
    back = cal.to_params(u, params)
    for sub, field, lo, hi, _ in cal.PAPER_FREE:
        v = float(getattr(getattr(params, sub), field))
        b = float(getattr(getattr(back, sub), field))
        assert lo <= b <= hi
        if lo < v < hi:
            assert b == pytest.approx(v, rel=1e-9)
    extreme = cal.to_params(jnp.full(len(cal.PAPER_FREE), 50.0), params)
    for sub, field, _lo, hi, _ in cal.PAPER_FREE:
        assert float(getattr(getattr(extreme, sub), field)) == pytest.approx(hi)


def test_other_free_parameters_and_targets(params):
    """Parameters in, targets in: any bounded fields, any targets of the paper's cases."""
    free = (("fan", "damping_Nms_rad", 1e-4, 0.05, "test"),)
    u = cal.to_unconstrained(params, free)
    assert u.shape == (1,)
    moved = cal.to_params(jnp.array([0.0]), params, free)
    assert float(moved.fan.damping_Nms_rad) == pytest.approx(0.5 * (1e-4 + 0.05))
    assert moved.clutch == params.clutch  # nothing else moves
    one = cj.paper.TARGETS[0]
    mine = dataclasses.replace(one, weight=2.0)
    targets, cases = cal.select_targets([mine])
    assert targets == (mine,) and cases == (one.case,)

    class Fake:  # a result whose measure gives 10 % above the target
        pass

    fake = Fake()
    res = cal.residuals(params, {one.case: fake}, [dataclasses.replace(one, measure=lambda p, r: 1.1 * one.paper)])
    assert float(res[0]) == pytest.approx(0.1 if one.paper > 0 else -0.1)


def test_cases_must_be_distinct_known_names():
    assert cal.select_targets(None, ["quartic", "sigmoid"])[1] == ("sigmoid", "quartic")  # the targets' order
    for bad in ([], ["sigmoid", "sigmoid"], ["cubic"]):
        with pytest.raises(cj.ParameterError, match="must be distinct names among sigmoid, linear, exponential, quartic"):
            cal.select_targets(None, bad)


def test_every_reported_number_is_a_target():
    keys = {(t.case, t.key) for t in cj.paper.TARGETS}
    for case, values in cj.paper.REPORTED.items():
        for key in values:
            assert (case, key) in keys, (case, key)
    assert all(t.weight == 0 or not t.key.endswith("_time_s") or t.key == "engagement_time_s" for t in cj.paper.TARGETS)


def test_the_start_is_package_data():
    assert cal.START.is_file() and cal.START.parent.name == "data"
    cj.load_params(cal.START)


def test_the_paper_study_writes_into_its_committed_results_by_default(capsys, tmp_path):
    from optimize import calibrate as study

    args = cli.build_parser({"calibrate": {"out": study.RESULTS}}).parse_args(["calibrate"])
    assert args.out == study.RESULTS and study.RESULTS.parts[-3:] == ("optimize", "results", "calibration")
    # the command's own default, resolved by the command: the paper fit and a fit to targets write apart
    assert cli.build_parser().parse_args(["calibrate"]).out is None
    assert (cal.DEFAULT_OUT, cal.TARGETS_OUT) == ("clutchjax-calibrate", "clutchjax-calibrate-targets")
    assert study.main(["--steps", "0"]) == 2
    assert "--steps = 0 must be at least 1" in capsys.readouterr().err


@pytest.mark.slow  # about 60 s: a two-parameter driveline fit of 200 gradient steps
def test_a_fit_recovers_the_parameters_that_made_its_targets(params, tmp_path):
    """Calibration quality: the targets are the model's own numbers at a known set (μ_s and μ_c
    10 % and 8 % above the defaults); a fit from the defaults must find that set again.

    Tolerances. The loss cannot reach zero: the lock-up time and the peak torque move in
    steps as lock-up moves from one time step to the next (tests/test_reference.py bounds
    their resolution by one step, 1e-4 s in 1.1 s, and a few 1e-3 of the peak torque), so
    the residuals are resolved to about 1e-3 and the loss (their mean square) to 1e-6. The
    parameters then come back to within ‖r‖/σ_min of the sensitivity matrix J of the
    relative residuals to the relative parameters (first order; twice that allows for the
    curvature), computed here by forward differentiation at the known set."""
    import jax

    cfg = cj.SimConfig(thermal=False, t_end_s=2.0, dt_s=1e-4)
    c = params.clutch
    known = dataclasses.replace(params, clutch=dataclasses.replace(c, mu_static=1.10 * c.mu_static, mu_coulomb=1.08 * c.mu_coulomb))
    keys = ("friction_work_J", "engagement_time_s", "peak_torque_Nm")
    truth = cj.simulate(known, "sigmoid", cfg).metrics
    free = tuple(f for f in cal.PAPER_FREE if f[1] in ("mu_static", "mu_coulomb"))

    def target(key):
        one = next(t for t in cj.paper.TARGETS if t.case == "sigmoid" and t.key == key)
        scale = one.paper / float(getattr(truth, key))  # residual (measure − paper)/|paper| is zero at the known set
        return dataclasses.replace(one, measure=lambda p, r, k=key, s=scale: getattr(r.metrics, k) * s, weight=1.0)

    fit = cal.calibrate(
        tmp_path,
        steps=200,
        lr=0.01,
        patience=200,
        base=params,
        log=lambda m: None,
        config=cfg,
        write_report=False,
        cases=("sigmoid",),
        free=free,
        targets=[target(k) for k in keys],
    )
    assert fit["loss"] < 1e-6

    def residuals(x):  # relative residuals at relative parameters x = θ/θ_known − 1
        kc = known.clutch
        p = dataclasses.replace(known, clutch=dataclasses.replace(kc, mu_static=kc.mu_static * (1 + x[0]), mu_coulomb=kc.mu_coulomb * (1 + x[1])))
        m = cj.rollout(p, cj.strategy("sigmoid"), cfg).metrics
        return jnp.stack([getattr(m, k) / float(getattr(truth, k)) - 1 for k in keys])

    sigma_min = float(np.linalg.svd(np.asarray(jax.jacfwd(residuals)(jnp.zeros(2))), compute_uv=False)[-1])
    found = cal.to_params(jnp.asarray(fit["u"]), params, free)
    error = np.array([float(found.clutch.mu_static) / float(known.clutch.mu_static) - 1, float(found.clutch.mu_coulomb) / float(known.clutch.mu_coulomb) - 1])
    assert np.linalg.norm(error) <= 2 * math.sqrt(3 * fit["loss"]) / sigma_min, (error, fit["loss"], sigma_min)
    assert np.linalg.norm(error) < 0.01  # and the fit closes the 10 % and 8 % offsets to under 1 %
