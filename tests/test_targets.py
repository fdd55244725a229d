"""Targets files and free parameters (clutchjax.studies.targets): every rule a targets file and a
[[free]] entry must satisfy, each refused with a ParameterError that names the case, the
target or the field and the offending value, before anything is simulated; and what a good
file becomes (absolute σ, the thermal flag of a case, profiles relative to the file). No
simulation runs here."""

import copy
import math

import pytest

import clutchjax as cj
from clutchjax.studies.targets import DRIVELINE_METRICS, TARGET_METRICS, THERMAL_METRICS, case_params, free_parameters, load_targets, targets_from_dict

WORK = {"value": 150000.0, "sigma": 1500.0}


def one_case(**case):
    """A valid one-case targets dict, with ``case``'s keys replacing or adding to its case."""
    spec = {"strategy": "sigmoid", "targets": {"friction_work_J": dict(WORK)}}
    spec.update(case)
    return {"case": [spec]}


def refused(data, params, *fragments):
    """``targets_from_dict(data)`` is refused with a message holding every fragment."""
    with pytest.raises(cj.ParameterError) as e:
        targets_from_dict(data, params)
    msg = str(e.value)
    for f in fragments:
        assert f in msg, (f, msg)
    return msg


def test_a_valid_file_and_its_numbers(params):
    data = {
        "case": [
            {
                "strategy": "sigmoid",
                "speed_rpm": 5000,
                "label": "rig run 3",
                "params": {"clutch.pressure_max_Pa": 1.2e6, "thermal.coupling": "two-way"},
                "targets": {
                    "friction_work_J": {"value": 150000.0, "sigma": 1500.0},
                    "engagement_time_s": {"value": 1.05, "rel_sigma": 0.02, "note": "5 repeats"},
                },
            },
            {"strategy": "linear", "targets": {"initial_torque_Nm": {"value": -400.0, "rel_sigma": 0.05}}},
        ],
        "free": [{"name": "clutch.mu_coulomb", "lower": 0.1, "upper": 0.5}],
        "about": "a comment table is allowed",
    }
    t, specs = targets_from_dict(data, params)
    assert specs == [{"name": "clutch.mu_coulomb", "lower": 0.1, "upper": 0.5}]
    assert [c.label for c in t.cases] == ["rig run 3", "linear @ 6000 r/min"]  # the default label uses the set's speed
    assert t.cases[0].speed_rpm == 5000.0 and t.cases[1].speed_rpm is None
    assert t.cases[0].overrides == (("clutch.pressure_max_Pa", 1.2e6), ("thermal.coupling", "two-way"))
    assert t.cases[0].source == "sigmoid" and t.cases[0].profile == cj.strategy("sigmoid")
    work, time_, torque = t.measured
    assert (work.case, work.metric, work.value, work.sigma, work.unit) == (0, "friction_work_J", 150000.0, 1500.0, "J")
    # rel_sigma becomes the absolute σ = rel · |value| in the metric's unit (|value|: a negative value too)
    assert time_.sigma == pytest.approx(0.02 * 1.05, rel=1e-15) and time_.note == "5 repeats" and time_.unit == "s"
    assert (torque.case, torque.sigma) == (1, pytest.approx(0.05 * 400.0, rel=1e-15))
    assert t.names() == ["rig run 3: friction_work_J", "rig run 3: engagement_time_s", "linear @ 6000 r/min: initial_torque_Nm"]
    # driveline-only targets skip the thermal field, unless two-way coupling feeds it back on the friction
    assert t.cases[0].thermal and not t.cases[1].thermal
    p = case_params(params, t.cases[0])
    assert float(p.engine.speed_rpm) == 5000.0 and float(p.clutch.pressure_max_Pa) == 1.2e6 and p.thermal.coupling == "two-way"
    assert case_params(params, t.cases[1]) == params


def test_a_thermal_target_marks_its_case_thermal(params):
    data = {
        "case": [
            {"strategy": "sigmoid", "targets": {"friction_work_J": dict(WORK), "peak_temperature_C": {"value": 120.0, "sigma": 2.0}}},
            {"strategy": "linear", "targets": {"friction_work_J": dict(WORK)}},
        ]
    }
    t, _ = targets_from_dict(data, params)
    assert [c.thermal for c in t.cases] == [True, False]
    assert t.measured[1].unit == TARGET_METRICS["peak_temperature_C"] == "°C"


def test_the_target_metrics_are_the_measured_numbers():
    assert set(TARGET_METRICS) == set(DRIVELINE_METRICS) | set(THERMAL_METRICS)
    for name in ("friction_work_J", "engagement_time_s", "peak_torque_Nm", "peak_temperature_C", "heat_in_J"):
        assert name in TARGET_METRICS
    for name in ("locked", "finite", "params_valid", "thermal_steps", "thermal_node_updates", "thermal_dt_s", "axial_line_r_m", "radial_line_z_m"):
        assert name not in TARGET_METRICS


@pytest.mark.parametrize(
    "name, reason",
    [
        ("friction_energy", "unknown metric"),
        ("locked", "a flag, not a measured number"),
        ("finite", "a flag, not a measured number"),
        ("thermal_steps", "a property of the grid, not of the clutch"),
        ("thermal_dt_s", "a property of the grid, not of the clutch"),
    ],
)
def test_targets_that_are_not_measured_numbers(params, name, reason):
    msg = refused(one_case(targets={name: {"value": 1.0, "sigma": 1.0}}), params, "case 1 (sigmoid @ 6000 r/min)", f"target {name}: {reason}", "valid targets:")
    for valid in TARGET_METRICS:  # the message lists every valid target
        assert valid in msg


@pytest.mark.parametrize(
    "spec, fragments",
    [
        ({"sigma": 1.0}, ["target friction_work_J: no value"]),
        ({"value": 1.0, "sigma": 1.0, "rel_sigma": 0.01}, ["target friction_work_J: give exactly one of sigma (absolute, J) and rel_sigma"]),
        ({"value": 1.0}, ["target friction_work_J: give exactly one of sigma (absolute, J) and rel_sigma"]),
        ({"value": 1.0, "sigma": 0.0}, ["target friction_work_J: sigma = 0 is outside the valid range (0, inf)"]),
        ({"value": 1.0, "sigma": -2.5}, ["target friction_work_J: sigma = -2.5 is outside the valid range (0, inf)"]),
        ({"value": 1.0, "rel_sigma": 0.0}, ["target friction_work_J: rel_sigma = 0 is outside the valid range (0, inf)"]),
        ({"value": 1.0, "rel_sigma": -0.1}, ["target friction_work_J: rel_sigma = -0.1 is outside"]),
        ({"value": 0.0, "rel_sigma": 0.01}, ["target friction_work_J: rel_sigma needs a nonzero value (the value is 0); give sigma instead"]),
        ({"value": "150 kJ", "sigma": 1.0}, ["target friction_work_J: value = '150 kJ' must be a finite number"]),
        ({"value": math.nan, "sigma": 1.0}, ["target friction_work_J: value = nan must be a finite number"]),
        ({"value": math.inf, "sigma": 1.0}, ["target friction_work_J: value = inf must be a finite number"]),
        ({"value": True, "sigma": 1.0}, ["target friction_work_J: value = True must be a finite number"]),
        ({"value": 1.0, "sigma": math.nan}, ["target friction_work_J: sigma = nan must be a finite number"]),
        ({"value": 1.0, "sigma": [1.0]}, ["target friction_work_J: sigma = [1.0] must be a finite number"]),
        ({"value": 1.0, "rel_sigma": False}, ["target friction_work_J: rel_sigma = False must be a finite number"]),
        ({"value": 1.0, "sigma": 1.0, "note": 3}, ["target friction_work_J: note = 3 must be text"]),
        ({"value": 1.0, "sigma": 1.0, "unit": "J"}, ["target friction_work_J: unknown key 'unit'", "valid keys: note, rel_sigma, sigma, value"]),
    ],
)
def test_bad_measured_numbers(params, spec, fragments):
    refused(one_case(targets={"friction_work_J": spec}), params, "targets: case 1 (sigmoid @ 6000 r/min)", *fragments)


def test_a_target_must_be_a_table(params):
    refused(one_case(targets={"friction_work_J": 150000.0}), params, "target friction_work_J = 150000.0 must be a table")


def test_the_failing_case_and_target_are_named(params):
    data = one_case()
    data["case"].append(
        {"strategy": "linear", "label": "second", "targets": {"friction_work_J": dict(WORK), "engagement_time_s": {"value": 1.0, "sigma": -1.0}}}
    )
    refused(data, params, "case 2 (second), target engagement_time_s: sigma = -1")


@pytest.mark.parametrize(
    "data, fragments",
    [
        ({"case": [], "free": []}, ["targets: no cases"]),
        ({"about": "nothing"}, ["targets: no cases"]),
        ({"case": {"strategy": "sigmoid"}}, ["targets: no cases"]),
        ([1, 2], ["targets: must be a table with [[case]] entries"]),
        (
            {"case": [{"strategy": "sigmoid", "targets": {"friction_work_J": WORK}}], "cases": []},
            ["targets: unknown key 'cases'", "valid keys: about, case, free"],
        ),
        ({"case": ["sigmoid"]}, ["targets: case 1 must be a table"]),
        # bounded before any case is read or run (10⁵ cases had run until killed)
        ({"case": [{"strategy": "sigmoid", "targets": {"friction_work_J": WORK}}] * 257}, ["targets: 257 cases; the limit is 256"]),
        (
            {"case": [{"strategy": "sigmoid", "targets": {"friction_work_J": WORK}}], "free": {"name": "clutch.mu_static"}},
            ["free must be a list of [[free]] tables"],
        ),
    ],
)
def test_bad_file_level(params, data, fragments):
    refused(data, params, *fragments)


@pytest.mark.parametrize(
    "change, fragments",
    [
        ({"speed": 6000}, ["case 1: unknown key 'speed'", "valid keys: label, params, profile, speed_rpm, strategy, targets"]),
        ({"targets": {}}, ["case 1 (sigmoid @ 6000 r/min): no targets"]),
        ({"targets": None}, ["case 1 (sigmoid @ 6000 r/min): no targets"]),
        ({"strategy": "cubic"}, ["case 1: strategy = 'cubic' is not one of linear, sigmoid, exponential, quartic"]),
        ({"profile": "p.json"}, ["case 1: give exactly one of strategy", "and profile"]),
        ({"speed_rpm": "fast"}, ["case 1: speed_rpm = 'fast' must be a finite number"]),
        ({"speed_rpm": math.nan}, ["case 1: speed_rpm = nan must be a finite number"]),
        ({"label": ""}, ["case 1: label = '' must be non-empty text"]),
        ({"label": 7}, ["case 1: label = 7 must be non-empty text"]),
        ({"params": {"clutch.mu": 0.3}}, ["case 1 (sigmoid @ 6000 r/min): params: unknown parameter 'clutch.mu'", "clutch.mu_static"]),
        ({"params": {"thermal.fade_factors": [1.0, 0.9]}}, ["params: thermal.fade_factors is a table; override it in a parameter file"]),
        ({"params": {"thermal.coupling": "three-way"}}, ["params: thermal.coupling = 'three-way' must be one of one-way, two-way"]),
        ({"params": {"clutch.mu_static": "high"}}, ["params: clutch.mu_static = 'high' must be a finite number"]),
        ({"params": [1.0]}, ["params = [1.0] must be a table"]),
        # values that parse but make the case invalid: checked with the case's overrides
        (
            {"params": {"clutch.radius_inner_m": 0.55}},
            ["case 1 (sigmoid @ 6000 r/min): this case cannot run", "clutch.radius_inner_m = 0.55 is outside the valid range"],
        ),
        ({"speed_rpm": 20000}, ["case 1 (sigmoid @ 20000 r/min): this case cannot run", "engine.speed_rpm = 20000 is outside the valid range"]),
    ],
)
def test_bad_cases(params, change, fragments):
    data = one_case(**change)
    if "profile" in change:
        assert data["case"][0]["strategy"] == "sigmoid"  # both given
    refused(data, params, "targets: ", *fragments)


def test_neither_strategy_nor_profile(params):
    data = one_case()
    del data["case"][0]["strategy"]
    refused(data, params, "targets: case 1: give exactly one of strategy (one of linear, sigmoid, exponential, quartic) and profile")


def test_a_missing_or_bad_profile_file(params, tmp_path):
    data = one_case()
    del data["case"][0]["strategy"]
    data["case"][0]["profile"] = "nowhere.json"
    with pytest.raises(cj.ParameterError, match="case 1: .*nowhere.json") as e:
        targets_from_dict(data, params, tmp_path)
    assert "does not exist" in str(e.value)
    data["case"][0]["profile"] = 3
    with pytest.raises(cj.ParameterError, match=r"case 1: profile = 3 must be a file name"):
        targets_from_dict(data, params, tmp_path)


def test_the_case_overrides_are_checked_against_the_base_set(params):
    """A case valid on its own can be invalid on another parameter set: r1 = 0.2 m is past
    a base whose r2 is 0.15 m."""
    small = cj.set_param(params, "clutch.radius_outer_m", 0.15)
    small = cj.set_param(small, "clutch.radius_inner_m", 0.1)
    data = one_case(params={"clutch.radius_inner_m": 0.12})
    targets_from_dict(data, small)
    refused(one_case(params={"clutch.radius_inner_m": 0.2}), small, "this case cannot run")


def test_duplicate_labels(params):
    data = one_case()
    data["case"].append(copy.deepcopy(data["case"][0]))
    refused(data, params, "two cases are labelled 'sigmoid @ 6000 r/min'; give each a distinct label")
    data["case"][1]["speed_rpm"] = 5000  # another default label
    t, _ = targets_from_dict(data, params)
    assert [c.label for c in t.cases] == ["sigmoid @ 6000 r/min", "sigmoid @ 5000 r/min"]
    data["case"][0]["label"] = data["case"][1]["label"] = "run"
    refused(data, params, "two cases are labelled 'run'")


def test_with_values_replaces_only_the_values(params):
    t, _ = targets_from_dict(
        one_case(targets={"friction_work_J": dict(WORK), "engagement_time_s": {"value": 1.0, "rel_sigma": 0.01}}),
        params,
    )
    s = t.with_values([1.0, 2.0])
    assert [m.value for m in s.measured] == [1.0, 2.0]
    assert [m.sigma for m in s.measured] == [m.sigma for m in t.measured] == [1500.0, 0.01]  # σ kept: it is not recomputed from the new value
    assert s.cases == t.cases and [m.metric for m in s.measured] == [m.metric for m in t.measured]
    with pytest.raises(cj.ParameterError, match="3 values for 2 targets"):
        t.with_values([1.0, 2.0, 3.0])


# ------------------------------------------------------------------ free parameters


def free_refused(params, names, specs, *fragments):
    with pytest.raises(cj.ParameterError) as e:
        free_parameters(names, params, specs, source="my.toml")
    msg = str(e.value)
    for f in fragments:
        assert f in msg, (f, msg)


def test_default_bounds_are_the_documented_range(params):
    ranges = cj.parameter_ranges()
    free = free_parameters(["clutch.mu_coulomb", "clutch.inertia_driven_kg_m2", "fan.load_rate"], params)
    for f in free:
        assert (f.lower, f.upper) == (ranges[f.path]["lo"], ranges[f.path]["hi"])
        assert f.prior_mean is None and f.prior_sigma is None and f.why == "the documented valid range"
    assert [f.path for f in free] == ["clutch.mu_coulomb", "clutch.inertia_driven_kg_m2", "fan.load_rate"]  # the names' order, not the specs'


def test_bounds_and_priors_from_the_specs(params):
    specs = [
        {"name": "clutch.mu_static", "lower": 0.2, "upper": 0.6, "prior_mean": 0.35, "prior_sigma": 0.05, "why": "supplier sheet"},
        {"name": "clutch.mu_coulomb", "upper": 0.5},
        {"name": "fan.load_rate", "lower": 0.5},  # not selected: its entry is kept for another run, not an error
    ]
    a, b = free_parameters(["clutch.mu_static", "clutch.mu_coulomb"], params, specs)
    assert (a.lower, a.upper, a.prior_mean, a.prior_sigma, a.why) == (0.2, 0.6, 0.35, 0.05, "supplier sheet")
    assert (b.lower, b.upper, b.why) == (cj.parameter_ranges()["clutch.mu_coulomb"]["lo"], 0.5, "given in the targets file")


@pytest.mark.parametrize(
    "names, specs, fragments",
    [
        ([], [], ["my.toml: no free parameters"]),
        (["clutch.mu"], [], ["free parameter clutch.mu: unknown parameter; valid:", "clutch.mu_static"]),
        (["clutch.n_pairs"], [], ["free parameter clutch.n_pairs: a count, not a continuous number; it cannot be fitted by gradients"]),
        (["thermal.fade_factors"], [], ["free parameter thermal.fade_factors: a table, not a continuous number"]),
        (["engine.model"], [], ["free parameter engine.model: a choice, not a continuous number"]),
        (["clutch.mu_static", "clutch.mu_static"], [], ["free parameter clutch.mu_static: named twice"]),
        (["clutch.mu_static"], [{"name": "clutch.mu_static", "lower": 0.01}], ["bounds [0.01, 1] must be increasing and within the valid range [0.05, 1]"]),
        (["clutch.mu_static"], [{"name": "clutch.mu_static", "upper": 1.5}], ["bounds [0.05, 1.5] must be increasing and within the valid range [0.05, 1]"]),
        (
            ["clutch.mu_static"],
            [{"name": "clutch.mu_static", "lower": 0.6, "upper": 0.4}],
            ["free parameter clutch.mu_static: bounds [0.6, 0.4] must be increasing"],
        ),
        (["clutch.mu_static"], [{"name": "clutch.mu_static", "lower": 0.4, "upper": 0.4}], ["bounds [0.4, 0.4] must be increasing"]),
        (["clutch.mu_static"], [{"name": "clutch.mu_static", "lower": "low"}], ["free parameter clutch.mu_static: lower = 'low' must be a finite number"]),
        (["clutch.mu_static"], [{"name": "clutch.mu_static", "upper": math.nan}], ["free parameter clutch.mu_static: upper = nan must be a finite number"]),
        # the starting value (the set's, 0.2449 for mu_coulomb) must lie strictly inside
        (
            ["clutch.mu_coulomb"],
            [{"name": "clutch.mu_coulomb", "lower": 0.3}],
            ["free parameter clutch.mu_coulomb: the starting value 0.2449 - must lie strictly inside the bounds [0.3, 1]"],
        ),
        (
            ["clutch.mu_coulomb"],
            [{"name": "clutch.mu_coulomb", "upper": 0.2449}],
            ["the starting value 0.2449 - must lie strictly inside the bounds [0.05, 0.2449]"],
        ),
        (
            ["clutch.mu_static"],
            [{"name": "clutch.mu_static", "prior_mean": 0.3}],
            ["free parameter clutch.mu_static: give both prior_mean and prior_sigma, or neither"],
        ),
        (["clutch.mu_static"], [{"name": "clutch.mu_static", "prior_sigma": 0.1}], ["give both prior_mean and prior_sigma, or neither"]),
        (
            ["clutch.mu_static"],
            [{"name": "clutch.mu_static", "prior_mean": 0.3, "prior_sigma": 0.0}],
            ["free parameter clutch.mu_static: prior_sigma = 0 is outside the valid range (0, inf)"],
        ),
        (["clutch.mu_static"], [{"name": "clutch.mu_static", "prior_mean": 0.3, "prior_sigma": -0.1}], ["prior_sigma = -0.1 is outside the valid range"]),
        (["clutch.mu_static"], [{"name": "clutch.mu_static", "prior_mean": "0.3", "prior_sigma": 0.1}], ["prior_mean = '0.3' must be a finite number"]),
        (
            ["clutch.mu_static"],
            [{"name": "clutch.mu_static", "bounds": [0.1, 0.5]}],
            ["my.toml: free clutch.mu_static: unknown key 'bounds'", "valid keys: lower, name, prior_mean"],
        ),
        (["clutch.mu_static"], [{"lower": 0.1}], ["my.toml: every [[free]] entry needs a name"]),
        (["clutch.mu_static"], ["clutch.mu_static"], ["every [[free]] entry needs a name", "'clutch.mu_static'"]),
    ],
)
def test_bad_free_parameters(params, names, specs, fragments):
    free_refused(params, names, specs, *fragments)


def test_the_starting_value_is_the_given_sets(params):
    """Bounds are checked against the parameter set the fit starts from, not the defaults."""
    spec = [{"name": "clutch.mu_coulomb", "lower": 0.3, "upper": 0.5}]
    moved = cj.set_param(params, "clutch.mu_coulomb", 0.4)
    (f,) = free_parameters(["clutch.mu_coulomb"], moved, spec)
    assert (f.lower, f.upper) == (0.3, 0.5)
    free_refused(params, ["clutch.mu_coulomb"], spec, "starting value 0.2449")


# ------------------------------------------------------------------ files


TOML = """\
about = "synthetic rig data"

[[case]]
profile = "profiles/ramp.json"
speed_rpm = 4500
[case.params]
"clutch.pressure_max_Pa" = 1.1e6
[case.targets]
friction_work_J = { value = 90000.0, rel_sigma = 0.02 }
engagement_time_s = { value = 1.2, sigma = 0.01, note = "rig" }

[[case]]
strategy = "sigmoid"
label = "hot run"
[case.targets]
heat_in_J = { value = 150000.0, sigma = 3000.0 }

[[free]]
name = "clutch.mu_coulomb"
lower = 0.1
upper = 0.5
prior_mean = 0.25
prior_sigma = 0.05
"""


def test_a_toml_file_round_trip(params, tmp_path):
    (tmp_path / "profiles").mkdir()
    ramp = cj.strategy("linear")
    cj.save_profile(ramp, tmp_path / "profiles" / "ramp.json")
    path = tmp_path / "rig.toml"
    path.write_text(TOML)
    t, specs = load_targets(path, params)
    assert t.source == f"targets file {str(path)!r}"
    one, two = t.cases
    assert one.source == "profiles/ramp.json" and one.label == "profiles/ramp.json @ 4500 r/min" and one.speed_rpm == 4500.0
    assert cj.profile_to_dict(one.profile) == cj.profile_to_dict(ramp)  # the profile file relative to the targets file
    assert one.overrides == (("clutch.pressure_max_Pa", 1.1e6),) and not one.thermal
    assert two.label == "hot run" and two.thermal  # heat_in_J needs the thermal field
    assert [(m.case, m.metric, m.value) for m in t.measured] == [(0, "friction_work_J", 90000.0), (0, "engagement_time_s", 1.2), (1, "heat_in_J", 150000.0)]
    assert [m.sigma for m in t.measured] == [pytest.approx(1800.0, rel=1e-15), 0.01, 3000.0]
    (free,) = free_parameters(["clutch.mu_coulomb"], params, specs, t.source)
    assert (free.lower, free.upper, free.prior_mean, free.prior_sigma) == (0.1, 0.5, 0.25, 0.05)
    # the same data as JSON give the same targets
    import json
    import tomllib

    jpath = tmp_path / "rig.json"
    jpath.write_text(json.dumps(tomllib.loads(TOML)))
    tj, specs_j = load_targets(jpath, params)
    assert tj.measured == t.measured and specs_j == specs and [c.label for c in tj.cases] == [c.label for c in t.cases]


def test_file_errors_name_the_file(params, tmp_path):
    path = tmp_path / "rig.toml"
    path.write_text(TOML)  # its profile file is missing
    with pytest.raises(cj.ParameterError) as e:
        load_targets(path, params)
    assert f"targets file {str(path)!r}: case 1" in str(e.value) and "ramp.json" in str(e.value)
    path.write_text(TOML.replace("profile = ", "strategy = 'linear'\nprofile = "))
    with pytest.raises(cj.ParameterError, match="case 1: give exactly one of strategy"):
        load_targets(path, params)
    path.write_text(TOML.replace('profile = "profiles/ramp.json"', 'strategy = "linear"').replace("heat_in_J", "peak_temp_C"))
    with pytest.raises(cj.ParameterError, match=r"rig.toml'?: case 2 \(hot run\), target peak_temp_C: unknown metric"):
        load_targets(path, params)
    bad = tmp_path / "rig.yaml"
    bad.write_text("case: []")
    with pytest.raises(cj.ParameterError, match="rig.yaml"):
        load_targets(bad, params)
    broken = tmp_path / "broken.toml"
    broken.write_text("[[case]\n")
    with pytest.raises(cj.ParameterError, match="broken.toml"):
        load_targets(broken, params)
