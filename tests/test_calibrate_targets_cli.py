"""``clutchjax calibrate --targets FILE --free ...`` and ``clutchjax sweep --posterior FILE``
through the command line: every bad targets file and option ends with exit status 2 and one
line naming the target before anything is computed (and nothing is written); one slow end
to end run checks the --json keys the issue names, that the fitted set and the posterior
load back, and that a sweep with bands runs from them."""

import json

import numpy as np
import pytest
from cli_helpers import assert_one_line_error, run

import clutchjax as cj

GOOD_CASE = """
[[case]]
strategy = "sigmoid"
speed_rpm = 5000
[case.targets]
friction_work_J = { value = 110000.0, sigma = 1500.0 }
engagement_time_s = { value = 0.98, rel_sigma = 0.01 }
"""

BAD_TARGETS = [
    (GOOD_CASE.replace("friction_work_J", "friction_wrk_J"), "target friction_wrk_J: unknown metric"),
    (GOOD_CASE.replace("friction_work_J = {", "locked = {"), "target locked: a flag, not a measured number"),
    (GOOD_CASE.replace("sigma = 1500.0", "note = 'x'"), "target friction_work_J: give exactly one of sigma"),
    (GOOD_CASE.replace("sigma = 1500.0", "sigma = 0.0"), "target friction_work_J: sigma = 0 is outside the valid range (0, inf)"),
    (GOOD_CASE.replace("sigma = 1500.0", "sigma = -3.0"), "target friction_work_J: sigma = -3 is outside the valid range (0, inf)"),
    (GOOD_CASE.replace("rel_sigma = 0.01", "rel_sigma = nan"), "target engagement_time_s: rel_sigma = nan must be a finite number"),
    (GOOD_CASE.replace('strategy = "sigmoid"', 'strategy = "cubic"'), "case 1: strategy = 'cubic' is not one of"),
    (GOOD_CASE.replace('strategy = "sigmoid"', 'profile = "missing.json"'), "case 1: profile file"),
    (GOOD_CASE.replace("speed_rpm = 5000", "speed_rpm = 50000"), "this case cannot run: engine.speed_rpm = 50000 is outside the valid range"),
    (GOOD_CASE.replace("[case.targets]", '[case.params]\n"clutch.mu_statc" = 0.3\n[case.targets]'), "params: unknown parameter 'clutch.mu_statc'"),
    (GOOD_CASE.replace('strategy = "sigmoid"', 'strategy = ["sigmoid"]'), "case 1: strategy = ['sigmoid'] is not one of"),
    # a stiffer shaft than the step resolves: refused before anything is compiled
    (
        GOOD_CASE.replace("[case.targets]", '[case.params]\n"shafts.input_stiffness_Nm_rad" = 1e9\n[case.targets]'),
        "cannot run at this step: dt_s = 0.0001 s does not resolve the shortest shaft period",
    ),
    ("[[case]]\nstrategy = 'sigmoid'\n", "case 1 (sigmoid @ 6000 r/min): no targets"),
    ("title = 'x'\n", "unknown key 'title'"),
    ("", "is empty"),
    ("about = 'a rig'\n", "no cases"),
]


def _write(tmp_path, text, name="targets.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.mark.parametrize("text, match", BAD_TARGETS)
def test_bad_targets_file_exits_2_naming_the_target(capsys, tmp_path, text, match):
    path = _write(tmp_path, text)
    out = tmp_path / "out"
    rc, stdout, err = run(capsys, "calibrate", "--targets", path, "--free", "clutch.mu_coulomb", "--out", out)
    assert_one_line_error(rc, stdout, err, match)
    assert str(path) in err  # the message names the file
    assert not out.exists() or not any(out.iterdir())  # nothing computed, nothing written


@pytest.mark.parametrize(
    "free, match",
    [
        ("clutch.mu_statik", "free parameter clutch.mu_statik: unknown parameter"),
        ("clutch.n_pairs", "free parameter clutch.n_pairs: a count, not a continuous number"),
        ("thermal.fade_factors", "free parameter thermal.fade_factors: a table"),
        ("engine.model", "free parameter engine.model: a choice"),
        ("clutch.mu_coulomb,clutch.mu_coulomb", "free parameter clutch.mu_coulomb: named twice"),
        (",", "--free = ',' names no parameter"),
    ],
)
def test_bad_free_parameters_exit_2(capsys, tmp_path, free, match):
    path = _write(tmp_path, GOOD_CASE)
    rc, out, err = run(capsys, "calibrate", "--targets", path, "--free", free, "--out", tmp_path / "out")
    assert_one_line_error(rc, out, err, match)


@pytest.mark.parametrize(
    "free_table, match",
    [
        ('[[free]]\nname = "clutch.mu_coulomb"\nlower = 0.3\nupper = 0.2\n', "bounds [0.3, 0.2] must be increasing"),
        ('[[free]]\nname = "clutch.mu_coulomb"\nlower = 0.01\n', "within the valid range [0.05, 1]"),
        ('[[free]]\nname = "clutch.mu_coulomb"\nlower = 0.3\nupper = 0.5\n', "the starting value 0.2449 - must lie strictly inside the bounds [0.3, 0.5]"),
        ('[[free]]\nname = "clutch.mu_coulomb"\nprior_mean = 0.3\n', "give both prior_mean and prior_sigma"),
        ('[[free]]\nname = "clutch.mu_coulomb"\nprior_mean = 0.3\nprior_sigma = 0\n', "prior_sigma = 0 is outside the valid range (0, inf)"),
        ('[[free]]\nname = "clutch.mu_coulomb"\nmean = 0.3\n', "free clutch.mu_coulomb: unknown key 'mean'"),
        ('[[free]]\nname = "clutch.mu_coulomb"\n[[free]]\nname = "clutch.mu_coulomb"\nupper = 0.5\n', "free clutch.mu_coulomb: two [[free]] entries"),
        ('[[free]]\nname = "engine.speed_rpm"\n', "case 'sigmoid @ 5000 r/min' sets engine.speed_rpm, which is also free"),
        ('[[free]]\nname = "clutch.mu_coulomb"\n[[free]]\nname = "clutch.mu_statc"\n', "free clutch.mu_statc: unknown parameter"),
        ('[[free]]\nname = "clutch.mu_coulomb"\nprior_mean = 0.9\nprior_sigma = 0.1\nupper = 0.6\n', "prior_mean = 0.9 is outside the bounds [0.05, 0.6]"),
    ],
)
def test_bad_bounds_and_priors_exit_2(capsys, tmp_path, free_table, match):
    path = _write(tmp_path, GOOD_CASE + "\n" + free_table)
    rc, out, err = run(capsys, "calibrate", "--targets", path, "--out", tmp_path / "out")
    assert_one_line_error(rc, out, err, match)


def test_option_errors(capsys, tmp_path):
    path = _write(tmp_path, GOOD_CASE)
    rc, out, err = run(capsys, "calibrate", "--targets", path, "--out", tmp_path / "out")
    assert_one_line_error(rc, out, err, "has no [[free]] entries: name the parameters to fit with --free")
    rc, out, err = run(capsys, "calibrate", "--free", "clutch.mu_coulomb", "--out", tmp_path / "out")
    assert_one_line_error(rc, out, err, "--free needs --targets FILE")
    rc, out, err = run(capsys, "calibrate", "--targets", path, "--free", "clutch.mu_coulomb", "--steps", "0", "--lm", "0", "--out", tmp_path / "o")
    assert_one_line_error(rc, out, err, "fits nothing")
    rc, out, err = run(capsys, "calibrate", "--targets", tmp_path / "nope.toml", "--free", "clutch.mu_coulomb", "--out", tmp_path / "o")
    assert_one_line_error(rc, out, err, "does not exist or is not a file")
    rc, out, err = run(capsys, "calibrate", "--targets", _write(tmp_path, GOOD_CASE, "t.yaml"), "--free", "clutch.mu_coulomb", "--out", tmp_path / "o")
    assert_one_line_error(rc, out, err, "unknown extension '.yaml'")


def test_sweep_posterior_refusals(capsys, tmp_path):
    rc, out, err = run(capsys, "sweep", "--speed-rpm", "3000:6000:1500", "--posterior", tmp_path / "none.json")
    assert_one_line_error(rc, out, err, "does not exist or is not a file")
    bad = tmp_path / "p.json"
    bad.write_text(json.dumps({"kind": "something-else"}))
    rc, out, err = run(capsys, "sweep", "--speed-rpm", "3000:6000:1500", "--posterior", bad)
    assert_one_line_error(rc, out, err, "is not a clutchjax posterior")
    rc, out, err = run(capsys, "sweep", "--speed-rpm", "3000:6000:1500", "--seed", "3")
    assert_one_line_error(rc, out, err, "--seed needs --posterior FILE")


@pytest.mark.slow
def test_calibrate_targets_json_then_sweep_with_bands(capsys, tmp_path):
    """End to end, driveline only: noise-free targets made at a known set are fitted back,
    the --json has the keys the issue names, the files load back, and a sweep from the
    posterior has bands that the linearised and the sampled estimates agree on."""
    truth = cj.set_param(cj.set_param(cj.default_params(), "clutch.mu_coulomb", 0.28), "clutch.inertia_driven_kg_m2", 0.06)
    cfg = cj.SimConfig(thermal=False, snapshot_times_s=())
    cases = [("sigmoid", 5000.0), ("linear", 4000.0)]
    text = ""
    for name, speed in cases:
        m = cj.simulate(cj.set_param(truth, "engine.speed_rpm", speed), name, cfg).metrics
        text += (
            f'[[case]]\nstrategy = "{name}"\nspeed_rpm = {speed}\n[case.targets]\n'
            f"friction_work_J = {{ value = {float(m.friction_work_J)!r}, rel_sigma = 0.01 }}\n"
            f"engagement_time_s = {{ value = {float(m.engagement_time_s)!r}, rel_sigma = 0.01 }}\n"
        )
    path = _write(tmp_path, text)
    out = tmp_path / "fit"
    free = "clutch.mu_coulomb,clutch.inertia_driven_kg_m2"
    rc, stdout, err = run(capsys, "calibrate", "--targets", path, "--free", free, "--steps", "20", "--out", out, "--json")
    assert rc == 0, err
    rep = json.loads(stdout)
    for key in ("params_file", "chi2", "dof", "free", "correlation", "singular_values", "residuals"):
        assert key in rep
    assert rep["dof"] == 2
    assert rep["free"]["clutch.mu_coulomb"]["value"] == pytest.approx(0.28, rel=1e-4)
    assert rep["free"]["clutch.inertia_driven_kg_m2"]["value"] == pytest.approx(0.06, rel=1e-3)
    assert rep["chi2"] < 1e-4
    assert set(rep["free"]["clutch.mu_coulomb"]) >= {"value", "std", "at_bound"}
    assert rep["correlation"]["clutch.mu_coulomb"]["clutch.mu_coulomb"] == pytest.approx(1.0)
    assert {"value", "model", "sigma", "normalised_residual"} <= set(rep["residuals"][0])
    fitted = cj.load_params(rep["params_file"])
    assert float(fitted.clutch.mu_coulomb) == rep["free"]["clutch.mu_coulomb"]["value"]
    post = cj.load_posterior(out / "posterior.json")
    assert np.allclose(post.std, [rep["free"][p]["std"] for p in post.paths])
    for name in ("report.md", "fit.png"):
        assert (out / name).stat().st_size > 0
    rc, stdout, err = run(capsys, "sweep", "--posterior", out / "posterior.json", "--speed-rpm", "4000:5000:1000", "--no-thermal", "--samples", "24", "--json")
    assert rc == 0, err
    rows = json.loads(stdout)
    for r in rows:
        lin, smp = r["friction_work_J_std_linear"], r["friction_work_J_std_sampled"]
        # σ of 1 % on 4 numbers: the posterior is narrow and the model near-linear across
        # it, so the two estimates agree to sampling error (24 draws: ±~30 % on a std)
        assert 0.5 < smp / lin < 1.6, (lin, smp)
        assert r["friction_work_J_p5"] < r["friction_work_J"] < r["friction_work_J_p95"]
