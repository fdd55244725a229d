"""The requirements file of ``clutchjax design`` (clutchjax/studies/requirements.py): the example
reads back as written, and every rule refuses a bad file with one line naming the key, its value
and the valid range."""

from pathlib import Path

import pytest

import clutchjax as cj
from clutchjax.studies.requirements import DESIGN_VARIABLES, load_requirements

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "docs" / "design_example" / "requirements.toml"

GOOD = """
objective = "mass"
[requirements]
lockup_deadline_s = 1.25
temperature_limit_C = 250.0
wear_life_engagements = 1500
holding_margin = 1.5
[bounds]
radius_inner_m = [0.04, 0.08]
radius_outer_m = [0.07, 0.12]
n_pairs = [2, 4]
"""


def _write(tmp_path, text, name="req.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_the_example_reads_back_as_written():
    r = load_requirements(EXAMPLE)
    assert (r.lockup_deadline_s, r.temperature_limit_C, r.wear_life_engagements, r.holding_margin) == (1.25, 250.0, 1500.0, 1.5)
    assert r.bounds == {"radius_inner_m": (0.04, 0.08), "radius_outer_m": (0.07, 0.12), "thickness_m": (0.006, 0.025), "pressure_max_Pa": (0.5e6, 2.0e6)}
    assert r.n_pairs == (2, 4) and r.objective == "mass" and r.schedule_file is None
    assert (r.uncertainty_file, r.quantile, r.samples) == ("built-in", 0.95, 16)
    # the default clutch lies inside the example's bounds, so it is a candidate design
    p = cj.default_params()
    for name, path in DESIGN_VARIABLES.items():
        lo, hi = r.bounds[name]
        assert lo <= cj.get_param(p, path) <= hi, name
    assert int(p.clutch.n_pairs) in r.n_pairs


def test_defaults_without_the_optional_keys(tmp_path):
    r = load_requirements(_write(tmp_path, GOOD))
    assert r.uncertainty_file is None and r.schedule_file is None and set(r.bounds) == {"radius_inner_m", "radius_outer_m"}


def test_files_named_are_found_next_to_the_requirements(tmp_path):
    (tmp_path / "cycle.toml").write_text(cj.schedule_to_toml(cj.example_schedule()))
    (tmp_path / "u.toml").write_text('[[parameter]]\npath = "clutch.mu_static"\nspread = 0.1\n')
    text = GOOD.replace('objective = "mass"', 'objective = "inertia"\nschedule = "cycle.toml"') + '[scatter]\nuncertainty = "u.toml"\nquantile = 0.9\nsamples = 8\n'
    r = load_requirements(_write(tmp_path, text))
    assert r.schedule_file == str(tmp_path / "cycle.toml") and r.uncertainty_file == str(tmp_path / "u.toml")
    assert (r.objective, r.quantile, r.samples) == ("inertia", 0.9, 8)


@pytest.mark.parametrize(
    "old,new,match",
    [
        ('objective = "mass"', 'objective = "cost"', r"objective = 'cost' must be one of mass, inertia"),
        ('objective = "mass"', 'objective = "mass"\ncolour = 1', r"unknown key 'colour'; valid keys: "),
        ('objective = "mass"', 'format = "clutchjax-requirements/9"', r"format = 'clutchjax-requirements/9' is not 'clutchjax-requirements/1'"),
        ('objective = "mass"', 'schedule = "missing.toml"', r"schedule = 'missing.toml': no such file"),
        ('objective = "mass"', "schedule = 3", r"schedule = 3 must be \"built-in\" or a file path"),
        ("lockup_deadline_s = 1.25", "lockup_deadline_s = -1.0", r"requirements.lockup_deadline_s = -1 .*\(0.001, 60\] s"),
        ("lockup_deadline_s = 1.25", "", r"requirements.lockup_deadline_s is missing; give it in \[0.001, 60\] s"),
        ("lockup_deadline_s = 1.25", 'lockup_deadline_s = "soon"', r"requirements.lockup_deadline_s = 'soon'"),
        ("temperature_limit_C = 250.0", "temperature_limit_C = nan", r"requirements.temperature_limit_C = nan"),
        ("wear_life_engagements = 1500", "wear_life_engagements = 1e13", r"requirements.wear_life_engagements = 1e\+13 .*1e\+12\] engagements"),
        ("holding_margin = 1.5", "holding_margin = 0.8", r"requirements.holding_margin = 0.8 .*\(1, 10\]"),
        ("holding_margin = 1.5", "holding_margin = 1.5\nspeed = 3", r"\[requirements\]: unknown key 'speed'"),
        ("radius_inner_m = [0.04, 0.08]", "radius_inner_m = [0.08, 0.04]", r"bounds.radius_inner_m = \[0.08, 0.04\]: low must be less than high"),
        ("radius_inner_m = [0.04, 0.08]", "radius_inner_m = 0.05", r"bounds.radius_inner_m = 0.05 must be \[low, high\] m"),
        ("radius_inner_m = [0.04, 0.08]", "radius_inner_m = [0.001, 0.08]", r"bounds.radius_inner_m\[0\] = 0.001 .*\[0.01, 0.5\] m"),
        ("radius_inner_m = [0.04, 0.08]", "radius_inner_m = [0.13, 0.2]", r"leave no r1 < r2"),
        ("radius_inner_m = [0.04, 0.08]", "radius_in_m = [0.04, 0.08]", r"\[bounds\]: unknown key 'radius_in_m'"),
        ("n_pairs = [2, 4]", "n_pairs = [2, 3]", r"bounds.n_pairs\[1\] = 3 must be even"),
        ("n_pairs = [2, 4]", "n_pairs = [2, 2]", r"bounds.n_pairs = \[2, 2\]: a count is given twice"),
        ("n_pairs = [2, 4]", "n_pairs = [20]", r"bounds.n_pairs\[0\] = 20 .*\[1, 16\]"),
        ("n_pairs = [2, 4]", "n_pairs = []", r"bounds.n_pairs = \[\] must be a list of even friction-pair counts"),
        ("n_pairs = [2, 4]", "", r"bounds.n_pairs is missing"),
        ("[bounds]", "[bound]", r"unknown key 'bound'"),
        ("holding_margin = 1.5\n", "holding_margin = 1.5\n[scatter]\nquantile = 1.0\n", r"scatter.quantile = 1 .*\[0.5, 1\)"),
        ("holding_margin = 1.5\n", "holding_margin = 1.5\n[scatter]\nsamples = 1\n", r"scatter.samples = 1 .*\[2, 4096\]"),
        ("holding_margin = 1.5\n", "holding_margin = 1.5\n[scatter]\nsamples = 2.5\n", r"scatter.samples = 2.5"),
        ("holding_margin = 1.5\n", "holding_margin = 1.5\n[scatter]\nuncertainty = \"none.toml\"\n", r"scatter.uncertainty = 'none.toml': no such file"),
    ],
)
def test_every_rule_refuses_a_bad_file_with_one_line(tmp_path, old, new, match):
    assert old in GOOD
    path = _write(tmp_path, GOOD.replace(old, new, 1))
    with pytest.raises(cj.ParameterError, match=match) as e:
        load_requirements(path)
    message = str(e.value)
    assert "\n" not in message and str(path) in message


def test_a_file_that_is_not_toml_or_not_there_is_refused(tmp_path):
    with pytest.raises(cj.ParameterError, match=r"a requirements file is a .toml file"):
        load_requirements(_write(tmp_path, "{}", "req.json"))
    with pytest.raises(cj.ParameterError, match=r"req.toml"):
        load_requirements(tmp_path / "req.toml")
    with pytest.raises(cj.ParameterError, match=r"req.toml"):
        load_requirements(_write(tmp_path, "objective = \n"))
