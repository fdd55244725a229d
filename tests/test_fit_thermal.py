"""A calibration with a thermal case: the residual Jacobian (reverse mode there, since the
thermal metrics have no forward mode) against central differences, and a fit that raises
the conductivity past the starting thermal plan's stability limit, which must re-plan and
still recover the conductivity that made the data."""

import dataclasses

import numpy as np
import pytest

import clutchjax as cj
from clutchjax.studies.calibration import case_plans, compile_fit, model_values
from clutchjax.model.thermal import stable_step_s

CONFIG = cj.SimConfig(n_radial=61, n_axial=61, t_end_s=1.5, snapshot_times_s=())
DATA = {
    "case": [
        {
            "strategy": "sigmoid",
            "targets": {"peak_temperature_C": {"value": 100.0, "sigma": 1.0}, "max_axial_delta_C": {"value": 50.0, "sigma": 1.0}},
        }
    ]
}


def _problem():
    base = cj.default_params()
    targets, _ = cj.targets_from_dict(DATA, base)
    free = cj.free_parameters(["thermal.conductivity_W_m_K", "thermal.heat_partition"], base, [{"name": "thermal.conductivity_W_m_K", "upper": 200.0}])
    return base, targets, free


@pytest.mark.slow
def test_thermal_jacobian_by_reverse_mode_matches_central_differences():
    base, targets, free = _problem()
    fit = compile_fit(base, free, targets, CONFIG)
    theta = np.array([float(base.thermal.conductivity_W_m_K), float(base.thermal.heat_partition)])
    values = np.array([m.value for m in targets.measured])
    sigmas = np.array([m.sigma for m in targets.measured])
    r, jac = (np.asarray(x) for x in fit.jacobian(theta, values, sigmas))
    plans = case_plans(base, targets, CONFIG)
    assert np.allclose(r, (np.asarray(model_values(theta, base, free, targets, CONFIG, plans)) - values) / sigmas)
    for j in range(theta.size):
        h = 1e-5 * theta[j]
        up, down = theta.copy(), theta.copy()
        up[j] += h
        down[j] -= h
        fd = (np.asarray(model_values(up, base, free, targets, CONFIG, plans)) - np.asarray(model_values(down, base, free, targets, CONFIG, plans))) / (2 * h)
        assert np.allclose(jac[:, j], fd / sigmas, rtol=1e-4, atol=1e-9), (j, jac[:, j], fd / sigmas)


@pytest.mark.slow
def test_fit_past_the_stability_limit_replans_and_recovers():
    """The explicit stencil's stability limit (the modal solver, the default, has none)."""
    config = dataclasses.replace(CONFIG, thermal_solver="explicit")
    base, targets, free = _problem()
    truth = np.array([150.0, 0.30])
    true_params = cj.set_param(cj.set_param(base, "thermal.conductivity_W_m_K", truth[0]), "thermal.heat_partition", truth[1])
    start_plan = case_plans(base, targets, config)[0]
    # the premise: the data's conductivity makes the starting thermal step unstable (Eq. 18)
    assert start_plan.dt_s > stable_step_s(true_params, config.n_radial, config.n_axial)
    data = np.asarray(model_values(truth, base, free, targets, config, case_plans(true_params, targets, config)))
    log = []
    fit = cj.fit_targets(targets.with_values(data), free, base, config, steps=15, lr=0.3, log=log.append)
    assert any("re-planned" in line for line in log)
    assert np.allclose(fit.posterior.mean, truth, rtol=1e-4)
    assert fit.analysis["chi2"] < 1e-8
