"""Every metric that ``clutchjax simulate --json`` prints has at least one check that does not
share the code path it checks: an independent implementation (the hard-switch reference, a
NumPy recomputation from saved data), a closed form, or a conservation law. This file keeps
the list, and fails when a metric is added without a check, when a listed test disappears,
or when the listed test's file never names the metric. The list is also docs/TESTING.md's."""

import ast
import dataclasses
from pathlib import Path

import pytest

from clutchjax.sim.results import Metrics, ThermalMetrics

TESTS = Path(__file__).resolve().parent

_REF = "test_reference.py::test_every_metric_within_one_step_and_first_order"
_LINES = "test_thermal_independent.py::test_line_metrics_and_peaks_recomputed_from_the_saved_lines"

# metric -> the independent check(s): "file::test"
CHECKS = {
    # driveline: the hard-switch reference (its own friction, fan, engine and metric code)
    "engagement_time_s": [_REF],
    "response_time_s": [_REF, "test_reference.py::test_response_time_closed_form"],
    "initial_torque_Nm": ["test_reference.py::test_initial_torque_closed_form"],
    "peak_torque_Nm": ["test_reference.py::test_peak_torque_is_the_capacity_at_lockup"],
    "peak_torque_time_s": ["test_reference.py::test_peak_torque_is_the_capacity_at_lockup"],
    "peak_torque_continuous_Nm": ["test_reference.py::test_continuous_peak_torque_is_the_capacity_at_the_lockup_instant", "test_metrics.py::test_the_continuous_peak_torque_does_not_jump_as_lockup_crosses_a_step"],
    "friction_work_J": [_REF],
    "peak_jerk_rad_s3": ["test_reference.py::test_peak_jerk_matches_the_reference", "test_reference.py::test_jerk_magnitude_closed_form"],
    "peak_jerk_time_s": ["test_reference.py::test_peak_jerk_matches_the_reference"],
    "peak_jerk_smooth_rad_s3": ["test_metrics.py::test_the_smooth_jerk_peak_of_a_run_is_the_log_sum_exp_of_its_jerk_history"],
    "peak_raw_jerk_rad_s3": ["test_reference.py::test_peak_jerk_matches_the_reference"],
    "locked": [_REF],
    "final_slip_rad_s": [_REF],
    "final_fan_speed_rad_s": [_REF],
    "final_engine_speed_rad_s": [_REF],
    "min_engine_speed_rad_s": [_REF, "test_reference.py::test_governor_integral_gain_sets_the_engine_speed_dip"],
    "engine_work_J": [_REF],
    "damping_loss_J": [_REF],
    "load_work_J": [_REF],
    "kinetic_energy_change_J": [_REF],
    "spring_energy_change_J": [_REF],
    "energy_residual_J": [_REF],
    "finite": ["test_bad_inputs.py::test_a_run_that_blows_up_is_flagged_and_a_batch_marks_only_its_bad_members"],
    # the traced range flag against validate (NumPy, raising) at and beyond every bound, and under vmap
    "params_valid": [
        "test_validity.py::test_the_flag_agrees_with_validate_at_and_beyond_every_bound",
        "test_validity.py::test_vmap_flags_the_out_of_range_member",
    ],
    # thermal: NumPy recomputations from lines and snapshots saved at every thermal step,
    # closed forms (Eq. 11, 13, 18, Carslaw and Jaeger) and the heat balance
    "peak_temperature_C": [_LINES, "test_thermal_independent.py::test_field_matches_an_independent_numpy_march"],
    "peak_temperature_time_s": [_LINES],
    "peak_temperature_smooth_C": [_LINES, "test_thermal_independent.py::test_thermal_metric_gradients_match_finite_differences"],
    "max_axial_delta_C": [_LINES, "test_thermal_independent.py::test_thermal_metric_gradients_match_finite_differences"],
    "max_axial_delta_time_s": [_LINES],
    "max_radial_delta_C": [_LINES, "test_thermal_independent.py::test_thermal_metric_gradients_match_finite_differences"],
    "max_radial_delta_time_s": [_LINES],
    "uniformity_radial_max": [_LINES, "test_thermal_independent.py::test_thermal_metric_gradients_match_finite_differences"],
    "uniformity_radial_max_time_s": [_LINES],
    "uniformity_axial_max": [_LINES, "test_thermal_independent.py::test_thermal_metric_gradients_match_finite_differences"],
    "uniformity_axial_max_time_s": [_LINES],
    "final_peak_temperature_C": [_LINES],
    "heat_in_J": [
        "test_thermal_independent.py::test_no_air_conductivity_no_loss_and_the_heat_balance",
        "test_thermal.py::test_conservation_over_the_paper_case",
    ],
    "convective_loss_J": ["test_thermal_independent.py::test_convective_loss_is_eq13_at_the_chosen_disc_speed"],
    "heat_content_change_J": ["test_thermal_independent.py::test_no_air_conductivity_no_loss_and_the_heat_balance"],
    "thermal_energy_residual_J": ["test_thermal_independent.py::test_no_air_conductivity_no_loss_and_the_heat_balance"],
    "axial_line_r_m": ["test_thermal_independent.py::test_saved_rows_hold_every_thermal_step"],
    "radial_line_z_m": ["test_thermal_independent.py::test_saved_rows_hold_every_thermal_step"],
    "thermal_dt_s": ["test_thermal.py::test_stable_step_matches_eq18", "test_thermal.py::test_sub_cycling_when_the_thermal_step_is_the_smaller"],
    "thermal_steps": ["test_thermal.py::test_sub_cycling_when_the_thermal_step_is_the_smaller"],
    "thermal_node_updates": ["test_thermal.py::test_sub_cycling_when_the_thermal_step_is_the_smaller"],
}


def _functions(path: Path) -> set:
    return {n.name for n in ast.walk(ast.parse(path.read_text())) if isinstance(n, ast.FunctionDef)}


def test_every_printed_metric_has_an_independent_check():
    printed = {f.name for cls in (Metrics, ThermalMetrics) for f in dataclasses.fields(cls)}
    assert set(CHECKS) == printed, (sorted(printed - set(CHECKS)), sorted(set(CHECKS) - printed))
    assert all(CHECKS.values())


@pytest.mark.parametrize("metric", sorted(CHECKS))
def test_the_listed_checks_exist_and_name_their_metric(metric):
    for check in CHECKS[metric]:
        name, test = check.split("::")
        path = TESTS / name
        assert path.exists(), check
        assert test in _functions(path), check
        # a time metric may be named through its quantity (``name + "_time_s"``)
        assert metric in path.read_text() or metric.removesuffix("_time_s") in path.read_text(), f"{check} never names {metric}"
