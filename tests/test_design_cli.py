"""``clutchjax design``: bad inputs are one line and exit 2 before anything runs; a small run
writes what it says, its design meets every requirement when re-run by ``clutchjax cycle``
from the files it wrote (an independent path), and an impossible requirement is reported as
such (``verified: false``, the binding requirement named, exit 0)."""

import json
import math

import pytest

from clutchjax import cli
from clutchjax.model.params import default_params
from tests.cli_helpers import assert_one_line_error, run

SCHEDULE = """fade = true
[[phase]]
kind = "engage"
duration_s = 1.3
strategy = "sigmoid"
[[phase]]
kind = "hold"
duration_s = 0.3
[[phase]]
kind = "release"
duration_s = 0.4
ramp_s = 0.2
[[phase]]
kind = "coast"
duration_s = 5.0
"""


def _requirements(tmp_path, life=1500, extra="", bounds=None, schedule=True):
    if schedule:
        (tmp_path / "schedule.toml").write_text(SCHEDULE)
    bounds = bounds or "thickness_m = [0.008, 0.02]\nn_pairs = [2]\n"
    text = (
        'format = "clutchjax-requirements/1"\nobjective = "mass"\n'
        + ('schedule = "schedule.toml"\n' if schedule else "")
        + f"[requirements]\nlockup_deadline_s = 1.25\ntemperature_limit_C = 250.0\nwear_life_engagements = {life}\nholding_margin = 1.5\n"
        + f"[bounds]\n{bounds}"
        + extra
    )
    path = tmp_path / "requirements.toml"
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    "edit, match",
    [
        (lambda t: t.replace("lockup_deadline_s = 1.25", "lockup_deadline_s = -1"), "lockup_deadline_s"),
        (lambda t: t.replace("n_pairs = [2]", "n_pairs = [3]"), "n_pairs"),
        (lambda t: t.replace("thickness_m = [0.008, 0.02]", "thickness_m = [0.02, 0.008]"), "thickness_m"),
        (lambda t: t + "[scatter]\nquantile = 1.5\n", "quantile"),
        (lambda t: t.replace('objective = "mass"', 'objective = "cost"'), "objective"),
        (lambda t: t.replace("[requirements]", "[requirement]"), "requirement"),
    ],
)
def test_bad_requirement_files_are_one_line_and_exit_2(capsys, tmp_path, edit, match):
    path = _requirements(tmp_path)
    path.write_text(edit(path.read_text()))
    rc, out, err = run(capsys, "design", "--requirements", path, "--out", tmp_path / "out")
    assert_one_line_error(rc, out, err, match)
    assert not (tmp_path / "out").exists()  # refused before anything is written


def test_bad_options_and_files_are_one_line(capsys, tmp_path):
    path = _requirements(tmp_path)
    assert_one_line_error(*run(capsys, "design", "--requirements", tmp_path / "nope.toml"), "nope.toml")
    assert_one_line_error(*run(capsys, "design", "--requirements", path, "--steps", "-1"), "--steps")
    assert_one_line_error(*run(capsys, "design", "--requirements", path, "--samples", "1"), "--samples")
    bad = tmp_path / "p.toml"
    bad.write_text("[clutch]\nradius_outer_m = -1\n")
    assert_one_line_error(*run(capsys, "design", "--requirements", path, "--params", bad), "radius_outer_m")
    # an annulus the bounds cannot leave open
    narrow = _requirements(tmp_path, bounds="radius_inner_m = [0.05, 0.06]\nradius_outer_m = [0.055, 0.1]\nn_pairs = [2]\n")
    assert_one_line_error(*run(capsys, "design", "--requirements", narrow, "--out", tmp_path / "o2"), "radius_outer_m")


SMALL = ["--steps", "4", "--rounds", "1", "--front", "1", "--n-radial", "11", "--n-axial", "5", "--json"]


@pytest.mark.slow
def test_a_verified_design_meets_every_requirement_when_cycle_reruns_it(capsys, tmp_path):
    path = _requirements(tmp_path)
    rc, out, err = run(capsys, "design", "--requirements", path, "--out", tmp_path / "d", *SMALL)
    assert rc == 0, err
    s = json.loads(out)
    for key in ("design", "mass_kg", "inertia_kg_m2", "peak_temperature_C", "engagements_to_wear_limit", "engagement_time_s", "margins", "verified"):
        assert key in s, key
    for key in ("params_file", "schedule_file", "front_file"):
        assert (tmp_path / "d" / s[key].rsplit("/", 1)[-1]).is_file(), key
    assert set(s["design"]) == {"radius_inner_m", "radius_outer_m", "thickness_m", "n_pairs", "pressure_max_Pa"}
    assert s["verified"] is True and all(v >= 0 for v in s["margins"].values()), s["margins"]
    assert s["mass_kg"] < s["start"]["mass_kg"]  # the thickness bound lets it shed mass
    # the files it wrote, through clutchjax cycle on the same grid
    rc, out, err = run(capsys, "cycle", "--params", s["params_file"], "--schedule", s["schedule_file"], "--n-radial", "11", "--n-axial", "5", "--json")
    assert rc == 0, err
    c = json.loads(out)
    assert c["peak_temperature_C"] <= 250.0
    assert c["engagements_to_wear_limit"] >= 1500
    assert all(e["engagement_time_s"] <= 1.25 for e in c["engagements"])
    assert math.isclose(c["peak_temperature_C"], s["peak_temperature_C"], rel_tol=1e-9)
    # holding: μ_s·N·P_max·(2π/3)(r2³ − r1³) against 1.5 x the fan's load at 6000 r/min, by hand
    d, p = s["design"], default_params()
    cap = p.clutch.mu_static * d["n_pairs"] * d["pressure_max_Pa"] * 2 * math.pi / 3 * (d["radius_outer_m"] ** 3 - d["radius_inner_m"] ** 3)
    x = 6000.0 / p.fan.reference_speed_rpm
    load = p.fan.load_scale_Nm * math.exp(x / p.fan.load_rate) - p.fan.load_offset_Nm
    assert cap >= 1.5 * load
    # an impossible life: reported, never a design that silently violates it
    path = _requirements(tmp_path, life=1e6)
    rc, out, err = run(capsys, "design", "--requirements", path, "--out", tmp_path / "e", *SMALL)
    assert rc == 0, err
    s = json.loads(out)
    assert s["verified"] is False and s["binding"] == "wear_life" and s["margins"]["wear_life"] < 0, s


def test_design_is_a_command_with_its_options():
    parser = cli.build_parser()
    args = parser.parse_args(["design", "--requirements", "r.toml"])
    assert (args.steps, args.rounds, args.front, args.samples, args.restart, args.json) == (40, 3, 3, None, False, False)
