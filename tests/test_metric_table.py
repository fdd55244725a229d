"""The one metric table (clutchjax.sim.metric_table): every metric of a run is in it, once,
with the unit its name states and the tally that computes it; the outputs that name metrics
use its names."""

import dataclasses

from clutchjax.report.control_outputs import MC_METRICS
from clutchjax.sim.metric_table import METRIC_NAMES, METRICS, metric_label, metric_unit, suffix_unit
from clutchjax.sim.results import Metrics, ThermalMetrics
from clutchjax.studies.targets import TARGET_METRICS


def test_every_metric_of_a_run_is_in_the_table_with_its_layer():
    driveline = [f.name for f in dataclasses.fields(Metrics)]
    thermal = [f.name for f in dataclasses.fields(ThermalMetrics)]
    assert sorted(METRICS) == sorted(driveline + thermal) == sorted(METRIC_NAMES)
    assert all(METRICS[n].layer == "driveline" for n in driveline)
    assert all(METRICS[n].layer == "thermal" for n in thermal)


def test_each_unit_is_the_one_its_name_states():
    for name, spec in METRICS.items():
        assert spec.unit == suffix_unit(name), name
    assert metric_unit("peak_jerk_rad_s3") == "rad/s³" and metric_unit("uniformity_axial_max") == "-"
    assert metric_unit("friction_work_J") == "J" and metric_unit("final_fan_speed_rad_s") == "rad/s"


def test_the_monte_carlo_and_the_targets_files_use_the_table():
    assert set(MC_METRICS) <= set(METRICS), set(MC_METRICS) - set(METRICS)
    assert "engagement_time_s" in MC_METRICS and "lockup_time_s" not in MC_METRICS
    assert MC_METRICS["engagement_time_s"] == (metric_label("engagement_time_s", short=True), "s")
    for name, unit in TARGET_METRICS.items():
        assert name in METRICS and unit == METRICS[name].unit, name


def test_the_paper_targets_state_a_metric_in_its_unit():
    """A reported number that is one of our metrics carries the metric's unit (the paper's
    labels stay the paper's)."""
    from clutchjax.studies.paper import TARGETS

    for t in TARGETS:
        if t.key in METRICS:
            assert t.unit == METRICS[t.key].unit, (t.case, t.key, t.unit)
