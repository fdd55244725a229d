"""The σ of every reported number (clutchjax.studies.paper.PAPER_SIGMA) and the paper's numbers as
measured targets (paper_targets, paper_free): fast, no simulation."""

import math

import pytest

from clutchjax.studies import calibration, paper
from clutchjax.studies.targets import Free, Measured, Targets


def test_every_target_has_a_sigma_rule_with_a_reason():
    keys = {(t.case, t.key) for t in paper.TARGETS}
    assert set(paper.PAPER_SIGMA) == keys
    for k, rule in paper.PAPER_SIGMA.items():
        assert rule.reason, k
        assert rule.kind in paper.FLOORS, k
        assert rule.resolution > 0, k
        assert "../shared" not in rule.reason, k


def test_fitted_numbers_have_a_positive_sigma():
    for t in paper.TARGETS:
        rule = paper.PAPER_SIGMA[(t.case, t.key)]
        s = paper.paper_sigma(t)
        if rule.fitted:
            assert s is not None and s > 0 and math.isfinite(s), (t.case, t.key)


def _target(case, key):
    return next(t for t in paper.TARGETS if (t.case, t.key) == (case, key))


def test_rounding_sigma_by_hand():
    # 1.049 s printed to the ms: uniform ±0.5 ms, σ = 0.5e-3/√3, with the 3 % time floor
    rule = paper.PAPER_SIGMA[("sigmoid", "engagement_time_s")]
    assert rule.rounding() == pytest.approx(0.5e-3 / math.sqrt(3))
    assert paper.paper_sigma(_target("sigmoid", "engagement_time_s")) == pytest.approx(math.hypot(0.5e-3 / math.sqrt(3), 0.03 * 1.049))
    # 156.05 kJ printed to 10 J, 2 % energy floor
    assert paper.paper_sigma(_target("sigmoid", "friction_work_J")) == pytest.approx(math.hypot(5.0 / math.sqrt(3), 0.02 * 156050.0))
    # 0.4854 printed to 1e-4, 5 % floor
    assert paper.paper_sigma(_target("sigmoid", "uniformity_axial_max")) == pytest.approx(math.hypot(0.5e-4 / math.sqrt(3), 0.05 * 0.4854))
    # 132.999 °C: the 5 % floor is on the rise above 30 °C
    assert paper.paper_sigma(_target("sigmoid", "peak_temperature_C")) == pytest.approx(math.hypot(0.5e-3 / math.sqrt(3), 0.05 * 102.999))
    # "approximately 156 kJ": printed to 1 kJ, 2 % floor and 10 % for "about"
    assert paper.paper_sigma(_target("quartic", "friction_work_J_approx")) == pytest.approx(
        math.sqrt((500.0 / math.sqrt(3)) ** 2 + (0.02 * 156000.0) ** 2 + (0.1 * 156000.0) ** 2)
    )


def test_the_jerk_is_less_certain_than_the_friction_work():
    for case, wf_key in (("sigmoid", "friction_work_J"), ("linear", "friction_work_J"), ("quartic", "friction_work_J_approx")):
        jerk, wf = _target(case, "peak_jerk_rad_s3"), _target(case, wf_key)
        rel_jerk, rel_wf = paper.paper_sigma(jerk) / jerk.paper, paper.paper_sigma(wf) / wf.paper
        assert rel_jerk > rel_wf
        if case != "quartic":  # the quartic W_f is "about": wider
            assert rel_jerk > 10 * rel_wf
    assert paper.FLOORS["jerk"] >= 0.3 and paper.FLOORS["energy"] <= 0.02


def test_not_fitted_numbers():
    not_fitted = {k for k, r in paper.PAPER_SIGMA.items() if not r.fitted}
    assert ("sigmoid", "response_time_s") in not_fitted  # not defined in the paper (d)
    assert paper.paper_sigma(_target("sigmoid", "response_time_s")) is None
    assert ("sigmoid", "sliding_end_s") in not_fitted  # 1.094 contradicts 1.049 (e)
    assert ("sigmoid", "initial_temperature_C_approx") in not_fitted  # an input (f)
    for t in paper.TARGETS:
        if t.key.endswith("_time_s") and t.key not in ("engagement_time_s",):
            assert (t.case, t.key) in not_fitted, t  # times of a maximum (f)
        if t.key == "uniformity_radial_max":
            assert (t.case, t.key) in not_fitted  # contradicted by the paper's own range (e)


def test_paper_targets():
    targets = paper.paper_targets()
    assert isinstance(targets, Targets)
    assert [c.label for c in targets.cases] == list(paper.CASES)
    assert all(c.thermal and c.speed_rpm is None for c in targets.cases)
    fitted = [t for t in paper.TARGETS if paper.PAPER_SIGMA[(t.case, t.key)].fitted]
    assert len(targets.measured) == len(fitted) == 23
    for m, t in zip(targets.measured, fitted):
        assert isinstance(m, Measured)
        assert (targets.cases[m.case].label, m.metric, m.value) == (t.case, t.key, t.paper)
        assert m.sigma == pytest.approx(paper.paper_sigma(t)) and m.measure is t.measure and m.note
    everything = paper.paper_targets(fitted_only=False)
    assert len(everything.measured) == len(paper.TARGETS) - 1  # all but the response time (no σ)


def test_paper_free():
    free = paper.paper_free()
    assert len(free) == len(calibration.PAPER_FREE) == 13
    for f, (sub, field, lo, hi, why) in zip(free, calibration.PAPER_FREE):
        assert isinstance(f, Free)
        assert (f.path, f.lower, f.upper, f.why) == (f"{sub}.{field}", lo, hi, why)
        assert f.prior_mean is None and f.prior_sigma is None
