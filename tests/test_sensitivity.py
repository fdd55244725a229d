"""Sensitivity studies on the user's set: relative and file ranges, one-pass elasticities,
scrambled Sobol' designs, bootstrap intervals and their warnings, and the study's outputs.

The estimators are checked against the Ishigami function's closed-form indices (written out
here, independently of the library's), the elasticities against per-metric ``jax.grad``
passes written here; the outputs by reading the files back."""

import dataclasses
import json
import math
import warnings

import numpy as np
import pytest

import clutchjax as cj
from clutchjax.studies import sensitivity as sens
from clutchjax.io.batch import BatchResult
from clutchjax.studies.sensitivity import SOBOL_RANGES, SobolAccuracyWarning, load_ranges, relative_ranges, saltelli_design, sobol_estimates
from clutchjax.report.sensitivity_outputs import OUTPUT_FILES, run_sensitivity

CUBE = {f"x{i}": (-math.pi, math.pi, "") for i in range(3)}


def ishigami_np(x, a=7.0, b=0.1):
    return np.sin(x[:, 0]) + a * np.sin(x[:, 1]) ** 2 + b * x[:, 2] ** 4 * np.sin(x[:, 0])


def exact_ishigami(a=7.0, b=0.1):
    """(S1, S2, S3, ST1, ST2, ST3) in closed form (Ishigami & Homma 1990; Sobol' & Levitan 1999)."""
    v1 = 0.5 * (1 + b * math.pi**4 / 5) ** 2
    v2 = a**2 / 8
    v13 = b**2 * math.pi**8 * (1 / 18 - 1 / 50)
    v = v1 + v2 + v13
    return np.array([v1 / v, v2 / v, 0.0, (v1 + v13) / v, v2 / v, v13 / v])


def ishigami_outputs(n, seed, sampling="sobol"):
    a, b, ab = saltelli_design(CUBE, n, seed, sampling=sampling)
    return ishigami_np(np.concatenate([a, b, ab.reshape(-1, 3)]))


def with_speed(params, rpm):
    return dataclasses.replace(params, engine=dataclasses.replace(params.engine, speed_rpm=rpm))


# ---- ranges -------------------------------------------------------------------------------


def test_relative_ranges_are_spread_around_the_given_set_and_clipped(params):
    p = with_speed(params, 4000.0)
    p = dataclasses.replace(p, thermal=dataclasses.replace(p.thermal, heat_partition=0.95))
    r = relative_ranges(p, spread=0.1)
    assert list(r) == list(SOBOL_RANGES)  # the same inputs as the fixed ranges
    assert r["engine.speed_rpm"][:2] == pytest.approx((3600.0, 4400.0), rel=1e-15)
    assert r["clutch.mu_static"][:2] == pytest.approx((0.9 * 0.308, 1.1 * 0.308), rel=1e-12)
    lo, hi, why = r["thermal.heat_partition"]
    assert (lo, hi) == pytest.approx((0.855, 1.0)) and "clipped" in why and "[0" not in why  # (0, 1]: open at 0
    assert "±10 % of 4000 r/min" == r["engine.speed_rpm"][2]
    assert relative_ranges(params, 0.25, paths=("fan.inertia_kg_m2",)) == {"fan.inertia_kg_m2": pytest.approx((0.4575, 0.7625, "±25 % of 0.61 kg·m²"))}


def test_ranges_whose_box_holds_a_corner_that_is_no_clutch_are_refused(params):
    """r1 in (0.05, 0.09) and r2 in (0.06, 0.1) are each valid alone, but the samples fill the
    box and its corner r1 = 0.09, r2 = 0.06 is no clutch: refused before any run (it was
    found among the runs, after the elasticities, in six lines)."""
    r = {"clutch.radius_inner_m": (0.05, 0.09), "clutch.radius_outer_m": (0.06, 0.1)}
    with pytest.raises(cj.ParameterError, match="at its corner clutch.radius_inner_m = 0.09, clutch.radius_outer_m = 0.06: clutch.radius_outer_m = 0.06 must be greater"):
        sens.check_ranges(params, r)
    ok = {"clutch.radius_inner_m": (0.05, 0.06), "clutch.radius_outer_m": (0.07, 0.1)}
    assert sens.check_ranges(params, ok) == {k: (lo, hi, "") for k, (lo, hi) in ok.items()}


@pytest.mark.parametrize("spread", [0, 1, -0.1, 1.5, float("nan"), True, "0.1"])
def test_relative_ranges_refuse_a_bad_spread(params, spread):
    with pytest.raises(cj.ParameterError, match=r"spread = .* must be a relative spread in \(0, 1\)"):
        relative_ranges(params, spread)


@pytest.mark.parametrize(
    "paths,match",
    [
        (("clutch.nope",), "'clutch.nope' names no parameter"),
        (("thermal.heat_partition", "thermal.n_radial"), "thermal.n_radial"),
        ("engine.speed_rpm", "paths"),
    ],
)
def test_relative_ranges_refuse_bad_paths(params, paths, match):
    with pytest.raises(cj.ParameterError, match=match):
        relative_ranges(params, 0.1, paths)


def test_load_ranges_reads_relative_spreads_and_bounds(params, tmp_path):
    f = tmp_path / "ranges.toml"
    f.write_text('[ranges]\n"clutch.mu_static" = { rel = 0.15 }\n"engine.speed_rpm" = { lo = 4000, hi = 6500, why = "the test bench" }\n')
    r = load_ranges(f, with_speed(params, 5000.0))
    assert list(r) == ["clutch.mu_static", "engine.speed_rpm"]
    assert r["clutch.mu_static"][:2] == pytest.approx((0.85 * 0.308, 1.15 * 0.308), rel=1e-12)
    assert r["engine.speed_rpm"] == (4000.0, 6500.0, "the test bench")


@pytest.mark.parametrize(
    "text,match",
    [
        ('[ranges]\n"clutch.mu_statik" = { rel = 0.1 }\n', r'ranges\."clutch.mu_statik".*names no parameter'),
        ('[ranges]\n"engine.speed_rpm" = { lo = 6500, hi = 4000 }\n', r'ranges\."engine.speed_rpm": lo = 6500 must be below hi = 4000'),
        ('[ranges]\n"engine.speed_rpm" = { lo = 4000, hi = 20000 }\n', r'ranges\."engine.speed_rpm"\.hi = 20000 is outside the valid range \(0, 12000\]'),
        ('[ranges]\n"clutch.mu_static" = { rel = 0.1, lo = 0.2 }\n', r'ranges\."clutch.mu_static" has keys \[\'lo\', \'rel\'\]'),
        ('[ranges]\n"clutch.mu_static" = { spread = 0.1 }\n', r'ranges\."clutch.mu_static" has keys'),
        ('[ranges]\n"clutch.mu_static" = { rel = 1.5 }\n', r'ranges\."clutch.mu_static"\.rel = 1.5 must be a relative spread'),
        ('[ranges]\n"clutch.mu_static" = { lo = "a", hi = 0.3 }\n', r'ranges\."clutch.mu_static"\.lo = \'a\' must be a finite number'),
        ('[ranges]\n"clutch.mu_static" = 0.1\n', r'ranges\."clutch.mu_static" = 0.1 must be a table'),
        ('[ranges]\n"thermal.n_radial" = { rel = 0.1 }\n', r"thermal.n_radial"),
        ('[rangez]\n"clutch.mu_static" = { rel = 0.1 }\n', "unknown table or key 'rangez'"),
        ("[ranges]\n", r"no \[ranges\] table"),
        ("[ranges\n", "malformed"),
    ],
)
def test_load_ranges_names_the_bad_entry(params, tmp_path, text, match):
    f = tmp_path / "bad.toml"
    f.write_text(text)
    with pytest.raises(cj.ParameterError, match=match) as e:
        load_ranges(f, params)
    assert str(f) in str(e.value) and "\n" not in str(e.value)


def test_load_ranges_refuses_a_missing_file_or_another_format(params, tmp_path):
    with pytest.raises(cj.ParameterError, match="does not exist"):
        load_ranges(tmp_path / "none.toml", params)
    (tmp_path / "r.json").write_text("{}")
    with pytest.raises(cj.ParameterError, match="use .toml"):
        load_ranges(tmp_path / "r.json", params)


# ---- design, estimator, intervals, warnings -------------------------------------------------


def test_the_sobol_design_is_in_the_ranges_balanced_and_a_prefix_of_the_next_power_of_two():
    ranges = {"a": (1.0, 3.0, ""), "b": (-5.0, -4.0, "")}
    a, b, ab = saltelli_design(ranges, 64, seed=7)
    for m in (a, b):
        assert m.shape == (64, 2) and np.all(m[:, 0] >= 1) and np.all(m[:, 0] <= 3) and np.all(m[:, 1] >= -5) and np.all(m[:, 1] <= -4)
        # a (0, m, s)-net in base 2: every one of 8 equal slices of each axis holds 8 points
        for j, (lo, hi) in enumerate(((1.0, 3.0), (-5.0, -4.0))):
            assert np.all(np.bincount(((m[:, j] - lo) / (hi - lo) * 8).astype(int), minlength=8) == 8)
    assert np.array_equal(ab[0][:, 0], b[:, 0]) and np.array_equal(ab[0][:, 1], a[:, 1])
    assert np.array_equal(ab[1][:, 1], b[:, 1]) and np.array_equal(ab[1][:, 0], a[:, 0])
    a100, _, _ = saltelli_design(ranges, 100, seed=7)  # not a power of two: no scipy warning (errors here), the first 100 of 128
    a128, _, _ = saltelli_design(ranges, 128, seed=7)
    assert np.array_equal(a100, a128[:100])
    assert sens.sample_count_note(100) and "64 or 128" in sens.sample_count_note(100)[0] and sens.sample_count_note(128) == []
    assert not np.array_equal(saltelli_design(ranges, 64, seed=8)[0], a)  # scrambled: the seed matters


def test_scrambled_sobol_samples_converge_faster_than_pseudo_random_ones_on_ishigami():
    exact = exact_ishigami()
    errors = {}
    for sampling in ("sobol", "random"):
        e = []
        for seed in range(6):
            y = ishigami_outputs(256, seed, sampling)
            first, total = sens.sobol_indices(y[:256], y[256:512], y[512:].reshape(3, 256))
            e.append(np.abs(np.r_[first, total] - exact).mean())
        errors[sampling] = np.mean(e)
    assert errors["sobol"] < 0.75 * errors["random"], errors  # measured: 0.020 vs 0.042 mean |error|
    assert errors["sobol"] < 0.04


def test_bootstrap_intervals_cover_the_exact_indices_in_most_seeds():
    exact = exact_ishigami()
    covered = []
    for seed in range(8):
        entry, _ = sobol_estimates(ishigami_outputs(256, seed), list(CUBE), 256, seed=seed, resamples=400)
        ci = np.array(entry["first_ci"] + entry["total_ci"])
        covered.append(int(np.sum((ci[:, 0] <= exact) & (exact <= ci[:, 1]))))
    assert sum(covered) >= 0.85 * 6 * 8, covered
    assert sum(c == 6 for c in covered) >= 6, covered


def test_the_warning_fires_at_n_8_and_not_when_n_is_enough():
    entry, notes = sobol_estimates(ishigami_outputs(8, 0), list(CUBE), 8, metric="ishigami")
    assert len(notes) == 1 and notes[0].startswith("ishigami: ") and "N = 8" in notes[0] and "wider than the index" in notes[0]
    assert sorted(entry["convergence"]) == [4, 8]  # more than one point per series on the convergence plot
    _, notes = sobol_estimates(ishigami_outputs(2048, 0), list(CUBE), 2048, resamples=200)
    assert notes == []


def test_an_index_outside_0_1_beyond_its_interval_is_flagged():
    first, total = np.array([1.5, 0.2]), np.array([1.6, 0.3])
    notes = sens.accuracy_warnings("m", ["p", "q"], 64, first, [[1.4, 1.6], [0.18, 0.22]], total, [[1.55, 1.65], [0.28, 0.32]], 0.95)
    assert len(notes) == 1 and "2 outside [0, 1] beyond the interval" in notes[0] and "wider" not in notes[0]
    assert sens.accuracy_warnings("m", ["p"], 64, np.array([0.01]), [[-0.03, 0.04]], np.array([0.02]), [[0.0, 0.05]], 0.95) == []


def _fake_run_batch(seen):
    """A stand-in for run_batch: the Ishigami function of the samples mapped from their ranges onto [-π, π]³."""

    def run_batch(params, profile, config, samples, chunk_size=32, **kw):
        seen["samples"] = samples
        lo_hi = seen["ranges"]
        x = np.stack([(np.asarray(v) - lo_hi[p][0]) / (lo_hi[p][1] - lo_hi[p][0]) * 2 * math.pi - math.pi for p, v in samples.items()], axis=1)
        n = x.shape[0]
        return BatchResult(samples, {"friction_work_J": ishigami_np(x) + 1e5}, {}, 0.0, 0.0, n, 1, 0)

    return run_batch


def test_a_study_warns_at_small_n_and_finds_the_exact_indices_at_large_n(params, monkeypatch):
    ranges = {"engine.speed_rpm": (5000.0, 6000.0, ""), "clutch.mu_static": (0.28, 0.34, ""), "fan.inertia_kg_m2": (0.55, 0.67, "")}
    seen = {"ranges": ranges}
    monkeypatch.setattr(sens, "run_batch", _fake_run_batch(seen))
    kw = dict(ranges=ranges, metrics=("friction_work_J",), config=cj.SimConfig(thermal=False, snapshot_times_s=()))
    with pytest.warns(SobolAccuracyWarning, match="friction_work_J: .* at N = 8 base samples"):
        small = sens.sobol_study(params, "sigmoid", n=8, **kw)
    assert small["warnings"] and small["n"] == 8 and small["runs"] == 8 * 5 and small["sampling"] == "sobol"
    assert small["ranges"] == {k: list(v) for k, v in ranges.items()}
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        big = sens.sobol_study(params, "sigmoid", n=4096, resamples=100, **kw)
    s = big["metrics"]["friction_work_J"]
    assert np.allclose(np.r_[s["first"], s["total"]], exact_ishigami(), atol=0.03)
    assert big["warnings"] == [] and sorted(s["convergence"]) == [256, 512, 1024, 2048, 4096]


def test_a_study_defaults_to_ranges_around_the_set_it_is_given(params, monkeypatch):
    p = with_speed(params, 3000.0)
    seen = {"ranges": relative_ranges(p, 0.2)}
    monkeypatch.setattr(sens, "run_batch", _fake_run_batch(seen))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SobolAccuracyWarning)
        study = sens.sobol_study(p, "sigmoid", cj.SimConfig(thermal=False, snapshot_times_s=()), n=16, metrics=("friction_work_J",), spread=0.2)
    speeds = seen["samples"]["engine.speed_rpm"]
    assert speeds.min() >= 2400 and speeds.max() <= 3600 and speeds.max() - speeds.min() > 1000  # not the built-in 4500-6500
    assert study["ranges"]["engine.speed_rpm"][:2] == pytest.approx([2400.0, 3600.0])


# ---- elasticities in one pass ---------------------------------------------------------------


@pytest.mark.slow  # two compilations of the reverse pass (about 1 min on 2 cores)
def test_one_reverse_pass_equals_the_per_metric_passes(params):
    import jax

    cfg = cj.SimConfig(thermal=False, t_end_s=1.3, save_dt_s=1e-2, snapshot_times_s=())
    metrics = ("friction_work_J", "engagement_time_s")
    lines = []
    table = cj.studies.sensitivity.elasticities(params, "sigmoid", cfg, metrics=metrics, progress=lines.append)
    assert lines[0] == "elasticities: compiling one reverse pass over 2 metrics" and "compilation" in lines[1]
    profile = cj.Sigmoid()
    plan = cj.thermal_plan(params, cfg)
    for name in metrics:
        value, grads = jax.value_and_grad(lambda p, name=name: getattr(cj.rollout(p, profile, cfg, plan).metrics, name))(params)
        for path, e in table[name].items():
            x = float(cj.io.batch.get_leaf(params, profile, path))
            want = float(cj.io.batch.get_leaf(grads, profile, path)) * x / float(value)
            assert e == pytest.approx(want, rel=1e-10, abs=1e-12), (name, path)


@pytest.mark.slow  # one reverse pass on a small grid (about 40 s on 2 cores)
def test_the_default_sobol_inputs_hold_each_metrics_largest_elasticities(params):
    """The default Sobol' inputs hold, for each main metric, the three continuous parameters
    of largest |elasticity| on the built-in case (r2 and P_max had been left out, though r2
    has the largest for the jerk and the lock-up time; r2 while a batch varying it with the
    thickness hung). A small grid, to keep it quick: the
    driveline metrics do not depend on it, and the peak temperature's third and fourth
    largest (the heat partition's 0.77, the fan inertia's 0.48) lie far apart."""
    from clutchjax.model.params import parameter_ranges

    ranges = parameter_ranges()
    config = cj.SimConfig(snapshot_times_s=(), n_radial=41, n_axial=9)
    e = cj.elasticities(params, "sigmoid", config, sens.MAIN_METRICS)
    for metric, by_path in e.items():
        continuous = {p: abs(v) for p, v in by_path.items() if not ranges.get(p, {}).get("whole", False)}
        top = sorted(continuous, key=continuous.get, reverse=True)[:3]
        assert set(top) <= set(sens.DEFAULT_SOBOL_PATHS), (metric, top, {p: round(continuous[p], 3) for p in top})
    assert {"clutch.pressure_max_Pa", "clutch.radius_outer_m"} <= set(sens.DEFAULT_SOBOL_PATHS)


@pytest.mark.slow  # a fresh process: about 20 s on 2 cores
def test_a_batch_varying_r2_and_the_thickness_together_finishes():
    """A Sobol' batch varying r2 and the disc thickness together on the modal solver (32 runs
    in one chunk, 101 × 16) once hung for good: two batched ``eigh`` kernels, the radial and
    the axial operator's, each waited in one of the two pool threads for work queued on that
    pool. It runs in a fresh process with a time limit, so that a hang fails instead of
    stalling the suite; and its first-order indices are finite."""
    import subprocess
    import sys

    code = (
        "import jax, numpy as np; jax.config.update('jax_enable_x64', True)\n"
        "import clutchjax as cj\n"
        "from clutchjax.studies import sensitivity as s\n"
        "p = cj.default_params()\n"
        "cfg = cj.SimConfig(snapshot_times_s=(), n_radial=101, n_axial=16)\n"
        "r = s.relative_ranges(p, 0.1, ('clutch.radius_outer_m', 'thermal.thickness_m'))\n"
        "res = cj.sobol_study(p, 'sigmoid', cfg, n=8, ranges=r, chunk_size=200)\n"
        "first = np.concatenate([np.ravel(m['first']) for m in res['metrics'].values()])\n"
        "print('ok', res['runs'], bool(np.all(np.isfinite(first))))\n"
    )
    done = subprocess.run([sys.executable, "-W", "ignore", "-c", code], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.split()[-3:] == ["ok", "32", "True"], done.stdout


def test_elasticities_refuse_an_unknown_or_unavailable_metric(params):
    with pytest.raises(cj.ParameterError, match="metric 'friction_work' is not one of"):
        cj.studies.sensitivity.elasticities(params, metrics=("friction_work",))
    with pytest.raises(cj.ParameterError, match="needs the thermal field"):
        cj.studies.sensitivity.elasticities(params, config=cj.SimConfig(thermal=False, snapshot_times_s=()), metrics=("peak_temperature_C",))


# ---- the study's outputs --------------------------------------------------------------------

DRIVELINE = cj.SimConfig(thermal=False, t_end_s=1.3, save_dt_s=1e-2, snapshot_times_s=())
METRICS = ("friction_work_J", "engagement_time_s")


@pytest.mark.parametrize(
    "kw,match",
    [
        (dict(samples=10**9), "samples = 1000000000.*at most"),
        (dict(samples=1), "samples = 1 must be a whole number"),
        (dict(samples=8, spread=1.2), "spread = 1.2"),
        (dict(samples=8, ranges={"engine.speed_rpm": (5000.0, 4000.0, "")}), "lo < hi"),
        (dict(samples=8, ranges={"engine.speed_rpm": (0.0, 4000.0, "")}), r"ranges\['engine.speed_rpm'\].*at 0"),
        (dict(samples=8, metrics=("nope",)), "metric 'nope'"),
        (dict(samples=8, force=True, resume=True), "exclude each other"),
        (dict(samples=8, case=object()), "case = "),
    ],
)
def test_run_sensitivity_checks_everything_before_any_work(params, tmp_path, kw, match):
    out = tmp_path / "s"
    with pytest.raises(cj.ParameterError, match=match):
        run_sensitivity(params, "sigmoid", DRIVELINE, out, **{"metrics": METRICS, **kw})
    assert not out.exists()  # nothing created, nothing computed


@pytest.mark.slow  # one reverse-pass and one batch compilation (about 45 s on 2 cores)
def test_run_sensitivity_writes_its_case_and_resumes_and_forces(params, tmp_path, monkeypatch):
    from clutchjax.report import sensitivity_outputs as so

    p = with_speed(params, 4000.0)
    out = tmp_path / "s"
    case = {"strategy": "sigmoid", "params_file": "bench.toml"}
    kw = dict(samples=4, metrics=METRICS, case=case)
    lines = []
    with pytest.warns(SobolAccuracyWarning):
        summary = run_sensitivity(p, "sigmoid", DRIVELINE, out, progress=lines.append, **kw)
    assert set(OUTPUT_FILES) <= {f.name for f in out.iterdir()} and all((out / f).stat().st_size > 200 for f in OUTPUT_FILES)
    assert "elasticities: compiling one reverse pass over 2 metrics" in lines
    for name in ("elasticities.md", "sobol.md"):
        text = (out / name).read_text()
        assert "sigmoid loading, 4000 r/min input speed, parameters from bench.toml, dt 0.0001 s" in text and "6000 r/min" not in text
    assert "| `engine.speed_rpm` | 3600 | 4400 |" in (out / "sobol.md").read_text() and "[" in (out / "sobol.md").read_text()
    stored = json.loads((out / "sobol.json").read_text())
    assert stored["case"] == case and stored["n"] == 4 and stored["ranges"]["engine.speed_rpm"][:2] == [3600.0, 4400.0] and stored["warnings"]
    assert json.loads((out / "elasticities.json").read_text())["elasticities"] == summary["elasticities"]
    json.dumps(summary)  # JSON-ready
    assert summary["warnings"] == stored["warnings"] and not summary["elasticities_reused"]
    fw = summary["elasticities"]["friction_work_J"]
    assert 1.5 < fw["engine.speed_rpm"] < 3.0 and 0.5 < fw["fan.inertia_kg_m2"] < 1.2  # W_f ~ ½ I ω², plus the load's work
    assert summary["sobol"]["metrics"]["friction_work_J"]["engine.speed_rpm"]["total_ci"][1] > 0

    def no_recompute(*a, **k):
        raise AssertionError("the stored elasticities of this run were recomputed")

    monkeypatch.setattr(so, "elasticity_pass", no_recompute)
    lines.clear()
    with pytest.warns(SobolAccuracyWarning):
        again = run_sensitivity(p, "sigmoid", DRIVELINE, out, resume=True, progress=lines.append, **kw)
    assert again["elasticities_reused"] and again["elasticities"] == summary["elasticities"] and again["sobol"] == summary["sobol"]
    assert any("reused elasticities.npz (verified" in m for m in lines) and sum("already done" in m for m in lines) == 2
    with pytest.raises(AssertionError, match="recomputed"):  # another set's record is never reused...
        run_sensitivity(with_speed(p, 4100.0), "sigmoid", DRIVELINE, out, resume=True, **kw)
    with pytest.raises(AssertionError, match="recomputed"):  # ...and force recomputes
        run_sensitivity(p, "sigmoid", DRIVELINE, out, force=True, **kw)


def test_the_case_text_names_what_was_run_not_the_built_in_case(params):
    from clutchjax.report.sensitivity_outputs import case_text

    p = with_speed(params, 4500.0)
    cfg = cj.SimConfig(n_radial=61, n_axial=12, dt_s=5e-5, t_end_s=2.0, snapshot_times_s=())
    cli_case = {"strategy": None, "profile_file": "ramp.json", "speed_rpm": 4500.0, "params_file": "bench.toml", "engine_model": "constant"}
    cli_case |= {"dt_s": 5e-5, "t_end_s": 2.0, "n_radial": 61, "n_axial": 12}
    text = case_text(cli_case, p, cj.Sigmoid(), cfg)
    want = "pressure profile ramp.json, 4500 r/min input speed, parameters from bench.toml, engine model constant"
    assert text == want + ", dt 5e-05 s, 2 s simulated, thermal grid 61 x 12"
    assert case_text(None, params, cj.Linear(), cj.SimConfig(thermal=False)).startswith("linear loading, 6000 r/min input speed, built-in parameters")
