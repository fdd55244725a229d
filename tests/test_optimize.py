"""The profile optimiser: settings validation, the reduced grid, resume after interruption,
the CLI."""

import numpy as np
import pytest

import clutchjax as cj
from clutchjax.cli import main
from optimize import profiles as P

# Small enough for the default suite; the quartic problem does not lock within it, which
# the engagement-time continuation handles.
TINY = cj.SimConfig(n_radial=5, n_axial=11, t_end_s=1.0, save_dt_s=1e-2, snapshot_times_s=())


@pytest.mark.parametrize(
    "kw, message",
    [
        ({"family": "cubic"}, "--family = 'cubic' must be one of"),
        ({"optimizer": "sgd"}, "--optimizer = 'sgd'"),
        ({"knots": 1}, r"--knots = 1 must be a whole number in \[2, 64\]"),
        ({"steps": 0}, r"--steps = 0 must be a whole number"),
        ({"lr": -1.0}, r"--lr = -1 is outside the valid range"),
        ({"temperature_limit_C": float("nan")}, "--temperature-limit"),
        ({"torque_cap_Nm": -5.0}, "--torque-cap = -5 must be a number > 0"),
        ({"rate_limit_Pa_s": 0.0}, "--rate-limit = 0 must be a number > 0"),
    ],
)
def test_bad_settings_are_clear_errors(kw, message):
    with pytest.raises(cj.ParameterError, match=message):
        P.validate_settings(P.Settings(**kw))


@pytest.mark.parametrize(
    "args, message",
    [
        (["--knots", "1"], "--knots = 1"),
        (["--family", "cubic"], "--family = 'cubic'"),
        (["--steps", "x"], "invalid int value"),
        (["--rate-limit", "abc"], "'abc' is not a number"),
    ],
)
def test_cli_bad_arguments_exit_2_with_one_line(capsys, tmp_path, args, message):
    with pytest.raises(SystemExit) as e:
        rc = main(["optimize", "--out", str(tmp_path / "o"), *args])
        raise SystemExit(rc)
    assert e.value.code == 2
    err = capsys.readouterr().err.strip()
    assert message in err and "\n" not in err and "Traceback" not in err


def test_cli_out_that_is_a_file_is_a_clear_error(capsys, tmp_path):
    f = tmp_path / "file"
    f.write_text("x")
    assert main(["optimize", "--out", str(f)]) == 2
    assert "is not a folder" in capsys.readouterr().err


def test_reduced_grid_reads_the_default_grid_numbers(params):
    """The optimisation grid (21 × 61, 2 s) against the default one (401 × 61, 3 s) on the
    sigmoid case: the claim in OPT_CONFIG's comment."""
    prof = cj.strategy("sigmoid")
    fine = cj.rollout(params, prof, P.FINAL_CONFIG, cj.thermal_plan(params, P.FINAL_CONFIG))
    coarse = cj.rollout(params, prof, P.OPT_CONFIG, cj.thermal_plan(params, P.OPT_CONFIG))
    assert float(coarse.thermal.metrics.peak_temperature_C) == pytest.approx(float(fine.thermal.metrics.peak_temperature_C), abs=0.05)
    assert float(coarse.metrics.friction_work_J) == pytest.approx(float(fine.metrics.friction_work_J), rel=1e-9)
    assert float(coarse.metrics.peak_jerk_rad_s3) == pytest.approx(float(fine.metrics.peak_jerk_rad_s3), rel=1e-9)


class _Stop(Exception):
    pass


@pytest.mark.slow  # tests/test_resume.py kills and resumes the same code in a subprocess
def test_interrupted_run_resumes_to_the_uninterrupted_result_and_improves(params, tmp_path):
    settings = P.Settings(knots=4, steps=4, lr=0.002, checkpoint_every=1)
    full, _, hist_full = P.optimise(params, settings, tmp_path / "full", log=lambda m: None, config=TINY)
    assert hist_full.shape == (4, 4, 4) and np.all(np.isfinite(hist_full))
    assert np.all(hist_full[:, :, 0].min(axis=0) < hist_full[0, :, 0])  # every problem improved

    def log(message):
        if message.startswith("step    2/"):
            raise _Stop

    with pytest.raises(_Stop):
        P.optimise(params, settings, tmp_path / "cut", log=log, config=TINY)
    messages = []
    resumed, _, hist = P.optimise(params, settings, tmp_path / "cut", log=messages.append, config=TINY)
    # killed while logging step 2, before its checkpoint: the run resumes after step 1
    assert messages[0].startswith("resuming from") and "at step 1" in messages[0]
    np.testing.assert_array_equal(resumed, full)
    np.testing.assert_array_equal(hist, hist_full)
    assert not list((tmp_path / "cut").glob(f".*{cj.files.TMP_SUFFIX}"))  # no half-written files left
    other = []
    P.optimise(params, P.Settings(knots=4, steps=5, lr=0.002, checkpoint_every=1), tmp_path / "cut", log=other.append, config=TINY)
    assert "belongs to other settings" in other[0]


def test_dominated_needs_all_three_and_the_time():
    s = {"friction_work_J": 10.0, "peak_jerk_rad_s3": 10.0, "peak_temperature_C": 10.0, "engagement_time_s": 1.0, "locked": True}
    assert P.dominated({**s, "friction_work_J": 9.0, "peak_jerk_rad_s3": 9.0, "peak_temperature_C": 9.0}, s)
    assert not P.dominated({**s, "friction_work_J": 9.0, "peak_jerk_rad_s3": 9.0}, s)
    assert not P.dominated({**s, "friction_work_J": 9.0, "peak_jerk_rad_s3": 9.0, "peak_temperature_C": 9.0, "engagement_time_s": 1.1}, s)
    assert not P.dominated({**s, "friction_work_J": 9.0, "peak_jerk_rad_s3": 9.0, "peak_temperature_C": 9.0, "locked": False}, s)


def test_simplex_weights_and_the_non_dominated_filter():
    from optimize.pareto import non_dominated, simplex

    w = simplex(3)
    assert w.shape == (10, 3) and np.allclose(w.sum(axis=1), 1.0) and np.all(w >= 0)
    pts = [
        {"friction_work_J": 1.0, "peak_jerk_rad_s3": 5.0, "peak_temperature_C": 3.0},
        {"friction_work_J": 2.0, "peak_jerk_rad_s3": 1.0, "peak_temperature_C": 3.0},
        {"friction_work_J": 2.0, "peak_jerk_rad_s3": 5.0, "peak_temperature_C": 3.0},  # beaten by the first
        {"friction_work_J": 1.0, "peak_jerk_rad_s3": 5.0, "peak_temperature_C": 3.0},  # equal to the first: kept
    ]
    assert non_dominated(pts) == [0, 1, 3]


@pytest.mark.parametrize("family", ["bernstein", "monotone"])
def test_cli_simulates_a_profile_file(capsys, tmp_path, family):
    """Regression: lowering the compiled rollout rebuilds the profile pytree with
    placeholder leaves, which the profile's validation must let through."""
    import json

    prof = cj.Bernstein(np.array([0.0, 0.5, 1.0, 1.0]), 0.6) if family == "bernstein" else cj.Monotone(np.full(4, 0.25), 0.6)
    path = cj.save_profile(prof, tmp_path / "p.json", 1e6)
    assert main(["simulate", "--profile", str(path), "--no-thermal", "--t-end", "0.3", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["profile_file"] == str(path) and out["strategy"] is None
    direct = cj.simulate(cj.default_params(), prof, cj.SimConfig(thermal=False, t_end_s=0.3)).metrics
    assert out["friction_work_J"] == pytest.approx(float(direct.friction_work_J), rel=1e-12)


def test_cli_bad_profile_file_exits_2(capsys, tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text('{"family": "bernstein", "coefficients": [], "t_span_s": 1}')
    assert main(["simulate", "--profile", str(bad)]) == 2
    err = capsys.readouterr().err.strip()
    assert "coefficients" in err and "\n" not in err
