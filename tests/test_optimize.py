"""The profile optimiser (clutchjax.studies.profile_optimization) and its pieces (clutchjax.studies.optim,
clutchjax.io.checkpoint): settings validation, the reduced grid, the projection, the dominance
loss, the simplex weights, checkpoints, resume after interruption, the CLI."""

import subprocess
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

import clutchjax as cj
from clutchjax.studies import profile_optimization as P
from clutchjax.io.checkpoint import Checkpoint, run_identity
from clutchjax.cli import main
from clutchjax.studies.optim import cosine_adam, dominance_loss, non_dominated, percent_change, project, projected_adam, projected_step, simplex_weights

ROOT = Path(__file__).resolve().parents[1]

# Small enough for the default suite; the quartic problem does not lock within it, which
# the engagement-time continuation handles.
TINY = cj.SimConfig(n_radial=5, n_axial=11, t_end_s=1.0, save_dt_s=1e-2, snapshot_times_s=())


@pytest.mark.parametrize(
    "kw, message",
    [
        ({"family": "cubic"}, "family = 'cubic' must be one of"),
        ({"optimizer": "sgd"}, "optimizer = 'sgd'"),
        ({"knots": 1}, r"knots = 1 must be a whole number in \[2, 64\]"),
        ({"steps": 0}, r"steps = 0 must be a whole number"),
        ({"lr": -1.0}, r"lr = -1 is outside the valid range"),
        ({"temperature_limit_C": float("nan")}, "temperature_limit_C = nan"),
        ({"torque_cap_Nm": -5.0}, "torque_cap_Nm = -5 must be a number > 0"),
        ({"rate_limit_Pa_s": 0.0}, "rate_limit_Pa_s = 0 must be a number > 0"),
    ],
)
def test_bad_settings_are_clear_errors(kw, message):
    # the library names the setting (the command line passes its option names: tests/test_ranges.py)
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
    assert main(["optimize", "--out", str(tmp_path / "o"), *args]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and "\n" not in err and "Traceback" not in err


def test_cli_out_that_is_a_file_is_a_clear_error(capsys, tmp_path):
    f = tmp_path / "file"
    f.write_text("x")
    assert main(["optimize", "--out", str(f)]) == 2
    assert "is not a folder" in capsys.readouterr().err


@pytest.mark.slow  # 21 s: the default suite has no room (docs/TESTING.md)
def test_reduced_grid_reads_the_default_grid_numbers(params):
    """The optimisation grid (21 × 61, 2 s) against the default one (401 × 61, 3 s) on the
    sigmoid case: the claim in OPT_CONFIG's comment."""
    prof = cj.strategy("sigmoid")
    fine = cj.rollout(params, prof, P.FINAL_CONFIG, cj.thermal_plan(params, P.FINAL_CONFIG))
    coarse = cj.rollout(params, prof, P.OPT_CONFIG, cj.thermal_plan(params, P.OPT_CONFIG))
    assert float(coarse.thermal.metrics.peak_temperature_C) == pytest.approx(float(fine.thermal.metrics.peak_temperature_C), abs=0.05)
    # The driveline metrics do not depend on the thermal grid (one-way coupling); what the
    # shorter run must give is a lock-up inside it, with the slip over before the last 10 %.
    assert bool(coarse.metrics.locked) and float(coarse.metrics.engagement_time_s) < 0.9 * P.OPT_CONFIG.t_end_s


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
    assert not list((tmp_path / "cut").glob(f".*{cj.io.files.TMP_SUFFIX}"))  # no half-written files left
    other = []
    P.optimise(params, P.Settings(knots=4, steps=5, lr=0.002, checkpoint_every=1), tmp_path / "cut", log=other.append, config=TINY)
    assert "belongs to other settings" in other[0]


def test_dominates_needs_all_three_and_the_time():
    s = {"friction_work_J": 10.0, "peak_jerk_rad_s3": 10.0, "peak_temperature_C": 10.0, "engagement_time_s": 1.0, "locked": True}
    assert P.dominates({**s, "friction_work_J": 9.0, "peak_jerk_rad_s3": 9.0, "peak_temperature_C": 9.0}, s)
    assert not P.dominates({**s, "friction_work_J": 9.0, "peak_jerk_rad_s3": 9.0}, s)
    assert not P.dominates({**s, "friction_work_J": 9.0, "peak_jerk_rad_s3": 9.0, "peak_temperature_C": 9.0, "engagement_time_s": 1.1}, s)
    assert not P.dominates({**s, "friction_work_J": 9.0, "peak_jerk_rad_s3": 9.0, "peak_temperature_C": 9.0, "locked": False}, s)


def test_simplex_weights_and_the_non_dominated_filter():
    w = simplex_weights(3)
    assert w.shape == (10, 3) and np.allclose(w.sum(axis=1), 1.0) and np.all(w >= 0)
    assert w[0].tolist() == [0.0, 0.0, 1.0] and w[-1].tolist() == [1.0, 0.0, 0.0]  # lexicographic
    assert simplex_weights(2, n_objectives=2).tolist() == [[0.0, 1.0], [0.5, 0.5], [1.0, 0.0]]
    with pytest.raises(ValueError, match="levels"):
        simplex_weights(0)
    pts = [
        {"friction_work_J": 1.0, "peak_jerk_rad_s3": 5.0, "peak_temperature_C": 3.0},
        {"friction_work_J": 2.0, "peak_jerk_rad_s3": 1.0, "peak_temperature_C": 3.0},
        {"friction_work_J": 2.0, "peak_jerk_rad_s3": 5.0, "peak_temperature_C": 3.0},  # beaten by the first
        {"friction_work_J": 1.0, "peak_jerk_rad_s3": 5.0, "peak_temperature_C": 3.0},  # equal to the first: kept
    ]
    assert non_dominated(pts) == [0, 1, 3]


def test_dominance_loss_is_the_documented_formula():
    ref = jnp.array([100.0, 10.0, 50.0])
    values = jnp.array([99.0, 12.0, 50.0])  # d = -1 %, +20 %, 0 %
    d = np.array([-1.0, 20.0, 0.0])
    np.testing.assert_allclose(percent_change(values, ref), d, rtol=1e-12)
    hinge = np.maximum(d + 0.05, 0.0) ** 2
    assert float(dominance_loss(values, ref)) == pytest.approx(10.0 * hinge.sum() + 0.01 * d.sum(), rel=1e-12)
    w, s = np.array([1.0, 2.0, 0.5]), np.array([10.0, 0.2, 2.0])
    ds = s * d
    want = 3.0 * np.sum(w * np.maximum(ds + 0.1, 0.0) ** 2) + 0.5 * np.sum(w * ds)
    assert float(dominance_loss(values, ref, w, scale=s, margin_pct=0.1, dominance_weight=3.0, mean_weight=0.5)) == pytest.approx(want, rel=1e-12)
    # the plain weighted sum of the per-cent changes (the Pareto study's loss)
    assert float(dominance_loss(values, ref, w, dominance_weight=0.0, mean_weight=1.0)) == pytest.approx(np.sum(w * d), rel=1e-12)
    # dominating by more than the margin: only the (negative) linear term is left
    better = ref * 0.9
    assert float(dominance_loss(better, ref)) == pytest.approx(0.01 * 3 * -10.0, rel=1e-9)
    # batched over leading axes (one row per problem)
    batch = jnp.stack([values, better])
    np.testing.assert_allclose(dominance_loss(batch, ref), [dominance_loss(values, ref), dominance_loss(better, ref)], rtol=1e-12)


def test_projected_steps_stay_in_the_box():
    lower, upper = jnp.zeros(3), jnp.array([1.0, 0.5, 2.0])
    np.testing.assert_array_equal(project(jnp.array([-1.0, 0.7, 1.0]), lower, upper), [0.0, 0.5, 1.0])
    opt = cosine_adam(0.5, 10)
    theta = jnp.array([0.5, 0.25, 1.0])
    theta, state = projected_step(opt, jnp.array([-1.0, -1.0, 1.0]), opt.init(theta), theta, lower, upper)
    assert np.all(theta >= lower) and np.all(theta <= upper)
    # projected adam on a quadratic whose minimum lies outside the box ends on its boundary
    target = jnp.array([2.0, -1.0, 1.0])

    def loss(th):
        return jnp.sum((th - target) ** 2), None

    best, history = projected_adam(loss, jnp.array([0.5, 0.25, 0.5]), lower, upper, steps=200, learning_rate=0.1)
    np.testing.assert_allclose(best, [1.0, 0.0, 1.0], atol=1e-3)
    assert history.shape == (200,) and history[-1] < history[0]


def test_checkpoint_round_trip_and_what_it_refuses(tmp_path):
    opt = optax.adam(0.1)
    state = opt.init(jnp.zeros(3))
    ident = run_identity(settings={"lr": 0.1}, theta0=np.zeros(3))
    assert ident == run_identity(settings={"lr": 0.1}, theta0=np.zeros(3)) != run_identity(settings={"lr": 0.2}, theta0=np.zeros(3))
    ckpt = Checkpoint(tmp_path / "checkpoint.npz", "test-checkpoint", ident)
    messages = []
    assert ckpt.resume(state, {"theta": np.zeros(3)}, messages.append) is None and messages == []  # no file yet
    _, state = projected_step(opt, jnp.ones(3), state, jnp.zeros(3), -1.0, 1.0)
    ckpt.save(state, theta=np.arange(3.0), step=np.asarray(4))
    loaded, data = ckpt.resume(opt.init(jnp.zeros(3)), {"theta": np.zeros(3)}, messages.append)
    assert jax.tree_util.tree_structure(loaded) == jax.tree_util.tree_structure(state)
    for a, b in zip(jax.tree_util.tree_leaves(loaded), jax.tree_util.tree_leaves(state)):
        np.testing.assert_array_equal(a, b)
    assert int(data["step"]) == 4 and data["theta"].tolist() == [0.0, 1.0, 2.0]
    assert ckpt.resume(state, {"theta": np.zeros(3)}, messages.append, restart=True) is None and messages == []
    other = Checkpoint(ckpt.path, "test-checkpoint", run_identity(settings={"lr": 0.2}, theta0=np.zeros(3)), foreign="belongs to another run")
    assert other.load(state, {"theta": np.zeros(3)}, messages.append) is None
    assert messages[-1].endswith("belongs to another run; starting afresh")
    assert ckpt.load(state, {"theta": np.zeros(4)}, messages.append) is None
    assert "do not have this run's shapes" in messages[-1]
    ckpt.path.write_bytes(b"not a record")
    assert ckpt.load(state, {"theta": np.zeros(3)}, messages.append) is None and "unreadable" in messages[-1]


@pytest.mark.parametrize(
    "script, args, message",
    [
        ("optimize.profiles", ["--knots", "1"], "--knots = 1"),
        ("optimize.calibrate", ["--steps", "0"], "--steps = 0 must be at least 1"),
        ("optimize.pareto", ["--levels", "0"], "--levels = 0 must be in [1, 10]"),
        ("optimize.pareto", ["--bogus"], "unrecognized arguments: --bogus"),
    ],
)
def test_the_optimize_studies_run_from_the_repository_root(script, args, message):
    """``python -m optimize.<study>`` from the repository root: bad input is one line, exit 2."""
    proc = subprocess.run([sys.executable, "-m", script, *args], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2, proc.stderr[-2000:]
    assert proc.stderr.count("\n") == 1 and message in proc.stderr and "Traceback" not in proc.stderr, proc.stderr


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
