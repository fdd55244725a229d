"""Batched runs, sharding, resumable chunks, elasticities and Sobol' indices."""

import json
import math
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

import clutchjax as cj
from clutchjax.io.batch import CHUNK_KIND, balanced_chunk_length, chunk_files, run_batch, set_leaf
from clutchjax.model.pressure import as_profile
from clutchjax.studies.sensitivity import elasticities, ishigami, ishigami_indices, saltelli_design, sobol_indices
from clutchjax.io.store import identity, save_record

DRIVELINE = cj.SimConfig(thermal=False, t_end_s=1.5, save_dt_s=1e-2)
SMALL = cj.SimConfig(t_end_s=1.3, n_radial=41, n_axial=9, save_dt_s=1e-2, snapshot_times_s=())


def test_batched_equals_looped_over_parameters_and_profile(params):
    samples = {
        "engine.speed_rpm": np.array([3000.0, 4500.0, 6000.0]),
        "clutch.mu_static": np.array([0.28, 0.31, 0.33]),
        "profile.rate_per_s": np.array([8.0, 10.0, 12.0]),
        "thermal.conductivity_W_m_K": np.array([30.0, 45.0, 55.0]),
    }
    res = run_batch(params, "sigmoid", SMALL, samples, chunk_size=2)  # two chunks of 2, the last padded by one
    plan = cj.thermal_plan(params, SMALL)
    assert res.metrics["friction_work_J"].shape == (3,)
    assert (res.chunks, res.chunk_length, res.padding) == (2, 2, 1)
    for i in range(3):
        p, q = params, cj.Sigmoid()
        for path, v in samples.items():
            p, q = set_leaf(p, q, path, float(v[i]))
        single = cj.rollout(p, q, SMALL, plan)
        assert res.metrics["friction_work_J"][i] == pytest.approx(float(single.metrics.friction_work_J), rel=1e-10)
        assert res.metrics["peak_temperature_C"][i] == pytest.approx(float(single.thermal.metrics.peak_temperature_C), rel=1e-10)
    assert res.units["peak_temperature_C"] == "°C" and res.units["friction_work_J"] == "J" and res.units["locked"] == "-"


def test_bad_samples_are_rejected_before_running(params):
    with pytest.raises(cj.ParameterError, match="names no parameter"):
        run_batch(params, "linear", DRIVELINE, {"clutch.colour": np.array([1.0])})
    with pytest.raises(cj.ParameterError, match="same length"):
        run_batch(params, "linear", DRIVELINE, {"engine.speed_rpm": np.array([1e3, 2e3]), "clutch.mu_static": np.array([0.3])})
    with pytest.raises(cj.ParameterError, match="clutch.mu_static = -0.1 is outside"):
        run_batch(params, "linear", DRIVELINE, {"clutch.mu_static": np.array([0.3, -0.1])})
    with pytest.raises(cj.ParameterError, match="non-finite"):
        run_batch(params, "linear", DRIVELINE, {"engine.speed_rpm": np.array([np.nan])})
    with pytest.raises(cj.ParameterError, match="chunk_size"):
        run_batch(params, "linear", DRIVELINE, {"engine.speed_rpm": np.array([1e3])}, chunk_size=0)
    with pytest.raises(cj.ParameterError, match="does not resolve the shortest shaft period"):
        run_batch(params, "linear", DRIVELINE, {"shafts.output_stiffness_Nm_rad": np.array([1e4, 1e9])})


@pytest.mark.parametrize(
    "n,chunk_size,n_dev,length,chunks",
    [
        (20, 16, 1, 10, 2),  # was 16 + 16 (12 padded runs)
        (21, 16, 1, 11, 2),  # 11 + 10
        (3, 16, 1, 3, 1),  # never more than the batch
        (3, 2, 1, 2, 2),
        (5, 2, 1, 2, 3),
        (100, 32, 1, 25, 4),  # was 4 × 32 (28 padded)
        (64, 32, 1, 32, 2),
        (1, 8, 1, 1, 1),
        (20, 16, 2, 10, 2),
        (21, 16, 2, 12, 2),  # 11 rounded up to a whole number per device
        (5, 4, 2, 4, 2),
        (3, 32, 2, 4, 1),  # device rounding alone
        (7, 1, 4, 4, 2),  # a chunk smaller than the device count is rounded up
    ],
)
def test_chunks_are_balanced(n, chunk_size, n_dev, length, chunks):
    got = balanced_chunk_length(chunk_size, n, n_dev)
    assert (got, math.ceil(n / got)) == (length, chunks)


def test_padding_is_at_most_chunks_minus_one_plus_the_device_rounding():
    for n_dev in (1, 2, 3, 8):
        for n in range(1, 130):
            for chunk_size in range(1, 70):
                length = balanced_chunk_length(chunk_size, n, n_dev)
                chunks = math.ceil(n / length)
                want = math.ceil(n / min(chunk_size, n))
                assert length % n_dev == 0 and chunks <= want
                assert length <= max(math.ceil(min(chunk_size, n) / n_dev) * n_dev, n_dev)  # never larger than asked (and the batch), up to the device rounding
                assert chunks * length - n <= want - 1 + chunks * (n_dev - 1), (n, chunk_size, n_dev)
                if n_dev == 1:
                    assert chunks == want and chunks * length - n <= chunks - 1


def _old_layout_chunk(params, config, samples, chunk, lo, hi, folder):
    """A chunk file as run_batch wrote it before the chunks were balanced (the last padded up
    to the requested size, no layout in the identity), with this code's identity otherwise
    and values no run gives, so that reading it would show."""
    matrix = np.stack([samples[p] for p in samples], axis=1)
    run_id = identity(params=params, profile=as_profile("linear"), config=config, plan=None, paths=list(samples), chunk=chunk, samples=matrix)
    ident = identity(run=run_id, index=lo // chunk, lo=lo, hi=hi, samples=matrix[lo:hi])
    names = cj.io.batch._metric_names(config)
    save_record(folder / f"chunk-{run_id[:16]}-{lo // chunk:05d}.npz", CHUNK_KIND, ident, **{k: np.full(hi - lo, -1.0) for k in names})


def test_twenty_speeds_at_chunk_16_run_as_two_chunks_of_ten_and_ignore_the_old_layout(params, tmp_path):
    speeds = {"engine.speed_rpm": np.linspace(1500.0, 6000.0, 20)}
    folder = tmp_path / "chunks"
    folder.mkdir()
    _old_layout_chunk(params, DRIVELINE, speeds, 16, 0, 16, folder)  # the old 16 + 4 (padded to 16)
    _old_layout_chunk(params, DRIVELINE, speeds, 16, 16, 20, folder)
    lines = []
    res = run_batch(params, "linear", DRIVELINE, speeds, chunk_size=16, out=folder, progress=lines.append)
    assert (res.chunks, res.chunk_length, res.padding) == (2, 10, 0)
    assert lines[0] == "20 sample(s) in 2 chunk(s) of 10 (one compilation); 0 padded run(s)"
    assert any("2 chunk file(s) of other runs there are left alone" in m for m in lines)
    done = [m.split(" in ")[0] for m in lines if m.startswith("chunk ")]
    assert done == ["chunk 1/2: samples 0-9 (10 + 0 padding)", "chunk 2/2: samples 10-19 (10 + 0 padding)"]
    assert np.all(res.metrics["friction_work_J"] > 0) and not any("already done" in m for m in lines)
    assert len(chunk_files(folder)) == 4  # the old two untouched, the new two beside them
    lines = []
    again = run_batch(params, "linear", DRIVELINE, speeds, chunk_size=16, out=folder, progress=lines.append)
    assert sum("already done" in m for m in lines) == 2 and again.padding == 0
    np.testing.assert_array_equal(again.metrics["friction_work_J"], res.metrics["friction_work_J"])
    # a chunk size that balances to the same layout is the same run: 20 at 11..19 is 2 × 10 too
    lines = []
    run_batch(params, "linear", DRIVELINE, speeds, chunk_size=12, out=folder, progress=lines.append)
    assert sum("already done" in m for m in lines) == 2


def test_interrupted_sweep_resumes_from_its_chunks(params, tmp_path):
    speeds = {"engine.speed_rpm": np.array([2000.0, 3000.0, 4000.0, 5000.0, 6000.0])}
    lines = []
    full = run_batch(params, "linear", DRIVELINE, speeds, chunk_size=2, out=tmp_path / "a", progress=lines.append)
    assert any(m.startswith("chunk 3/3: samples 4-4 (1 + 1 padding) in ") for m in lines)
    assert (full.chunks, full.chunk_length, full.padding) == (3, 2, 1)
    chunks = sorted(p.name for p in (tmp_path / "a").iterdir())
    assert len(chunks) == 3 and not any(n.endswith(cj.io.files.TMP_SUFFIX) for n in chunks)
    os.unlink(tmp_path / "a" / chunks[1])  # as if interrupted before the second chunk was written
    lines = []
    again = run_batch(params, "linear", DRIVELINE, speeds, chunk_size=2, out=tmp_path / "a", progress=lines.append)
    assert sum("already done" in m for m in lines) == 2
    assert lines[0] == "5 sample(s) in 3 chunk(s) of 2 (one compilation); 1 padded run(s) in the last chunk"
    assert any(m.startswith("chunk 2/3: samples 2-3 (2 + 0 padding) in ") for m in lines)
    for k in ("friction_work_J", "engagement_time_s"):
        assert np.array_equal(again.metrics[k], full.metrics[k])


SHARDED = textwrap.dedent("""
    import json, jax, numpy as np
    jax.config.update("jax_enable_x64", True)
    import clutchjax as cj
    from clutchjax.io.batch import run_batch
    cfg = cj.SimConfig(thermal=False, t_end_s=1.5, save_dt_s=1e-2)
    speeds = {"engine.speed_rpm": np.array([2000.0, 3000.0, 4000.0, 5000.0, 6000.0])}
    assert len(jax.devices()) == 2, jax.devices()
    two = run_batch(cj.default_params(), "linear", cfg, speeds, chunk_size=4)
    one = run_batch(cj.default_params(), "linear", cfg, speeds, chunk_size=4, devices=jax.devices()[:1])
    print(json.dumps({k: [two.metrics[k].tolist(), one.metrics[k].tolist()] for k in ("friction_work_J", "peak_jerk_rad_s3")}))
""")


def test_sharded_over_two_cpu_devices_equals_unsharded():
    env = {**os.environ, "XLA_FLAGS": "--xla_force_host_platform_device_count=2", "JAX_PLATFORMS": "cpu"}
    proc = subprocess.run([sys.executable, "-c", SHARDED], capture_output=True, text=True, env=env, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    data = json.loads(proc.stdout.strip().splitlines()[-1])
    for two, one in data.values():
        assert np.allclose(two, one, rtol=1e-10, atol=0)  # float reassociation: 2 samples per device (2 × 4) vs 3 (2 × 3)


@pytest.mark.slow
def test_elasticities_match_finite_differences(params):
    cfg = cj.SimConfig(t_end_s=1.3, n_radial=41, n_axial=9, save_dt_s=1e-2, snapshot_times_s=())
    table = elasticities(params, "sigmoid", cfg, metrics=("friction_work_J", "peak_temperature_C"))
    plan = cj.thermal_plan(params, cfg)

    def metric(path, value, name):
        p, q = set_leaf(params, cj.Sigmoid(), path, value)
        r = cj.rollout(p, q, cfg, plan)
        return float(getattr(r.metrics, name) if hasattr(r.metrics, name) else getattr(r.thermal.metrics, name))

    for name, path in (
        ("friction_work_J", "fan.inertia_kg_m2"),
        ("friction_work_J", "engine.speed_rpm"),
        ("peak_temperature_C", "thermal.heat_partition"),
        ("peak_temperature_C", "thermal.conductivity_W_m_K"),
    ):
        p0 = float(cj.io.batch.get_leaf(params, None, path))
        h = 1e-6 * p0
        m0 = metric(path, p0, name)
        fd = (metric(path, p0 + h, name) - metric(path, p0 - h, name)) / (2 * h) * p0 / m0
        assert table[name][path] == pytest.approx(fd, rel=1e-4, abs=1e-8), (name, path)
    # physics: W_f ∝ ω² (kinetic energy ½Jω²) dominates its speed elasticity; more partition, hotter
    assert 1.8 < table["friction_work_J"]["engine.speed_rpm"] < 3.0
    assert table["peak_temperature_C"]["thermal.heat_partition"] > 0


def test_sobol_indices_do_not_depend_on_the_output_offset():
    """Sobol' indices are shift-invariant; the estimator must be too. (Regression: without
    centring, Ishigami + 1000 gave first-order errors of about 23 from 256 samples, where
    Ishigami itself gave 0.1, and the engagement metrics, whose means dwarf their spread,
    gave indices of -3.7.)"""
    ranges = {f"x{i}": (-np.pi, np.pi, "") for i in range(3)}
    a, b, ab = saltelli_design(ranges, 256, seed=3)
    f = lambda x: np.asarray(ishigami(x))  # noqa: E731
    base = sobol_indices(f(a), f(b), np.stack([f(ab[i]) for i in range(3)]))
    shifted = sobol_indices(f(a) + 1e3, f(b) + 1e3, np.stack([f(ab[i]) + 1e3 for i in range(3)]))
    for x, y in zip(base, shifted):
        assert np.allclose(x, y, atol=1e-9), (x, y)
    assert np.abs(base[0] - ishigami_indices()[0]).max() < 0.3


def test_sobol_estimator_on_ishigami():
    ranges = {f"x{i}": (-np.pi, np.pi, "") for i in range(3)}
    n = 2**14
    a, b, ab = saltelli_design(ranges, n, seed=1)
    f = lambda x: np.asarray(ishigami(x))  # noqa: E731
    first, total = sobol_indices(f(a), f(b), np.stack([f(ab[i]) for i in range(3)]))
    exact_first, exact_total = ishigami_indices()
    assert np.allclose(first, exact_first, atol=0.03), (first, exact_first)
    assert np.allclose(total, exact_total, atol=0.03), (total, exact_total)
    # and it converges: a quarter of the samples is further off
    q = n // 4
    f4, t4 = sobol_indices(f(a[:q]), f(b[:q]), np.stack([f(ab[i][:q]) for i in range(3)]))
    assert (
        np.sum(np.abs(first - exact_first)) + np.sum(np.abs(total - exact_total)) < np.sum(np.abs(f4 - exact_first)) + np.sum(np.abs(t4 - exact_total)) + 0.01
    )


def test_sweep_cli(tmp_path, capsys):
    from clutchjax import cli

    out = tmp_path / "sw"
    assert cli.main(["sweep", "--speed-rpm", "2000:6000:2000", "--no-thermal", "--json", "--out", str(out)]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert [r["speed_rpm"] for r in rows] == [2000.0, 4000.0, 6000.0]
    simulate_keys = {"engagement_time_s", "friction_work_J", "peak_torque_Nm", "peak_jerk_rad_s3", "locked", "compile_time_s", "run_time_s"}
    assert simulate_keys <= set(rows[0])
    assert (out / "sweep.csv").stat().st_size > 0 and (out / "sweep.png").stat().st_size > 10_000
    assert all(r["locked"] for r in rows)
    w = [r["friction_work_J"] for r in rows]
    assert w[0] < w[1] < w[2]  # friction work grows with speed
    assert cli.main(["sweep", "--speed-rpm", "2000:6000:2000", "--no-thermal", "--out", str(out)]) == 2
    assert "already exists" in capsys.readouterr().err


@pytest.mark.parametrize(
    "rng,match",
    [
        ("1:2", "START:STOP:STEP"),
        ("6000:1500:500", "reversed"),
        ("1500:6000:-5", "STEP must be"),
        ("0:100:50", "valid range"),
        ("1:3e5:1", "valid range"),
        ("a:b:c", "START:STOP:STEP"),
    ],
)
def test_sweep_bad_ranges(capsys, rng, match):
    from clutchjax import cli

    assert cli.main(["sweep", "--speed-rpm", rng]) == 2
    err = capsys.readouterr().err
    assert match in err and err.count("\n") == 1


def _small_result():
    from clutchjax.io.batch import BatchResult

    return BatchResult({"engine.speed_rpm": np.array([3000.0, 4500.0])}, {"friction_work_J": np.array([1.0, 2.0]), "locked": np.array([True, False])}, {"friction_work_J": "J"}, 0.0, 0.0)


def test_to_pandas_gives_one_row_per_sample(monkeypatch):
    """pandas is not a dependency: a stand-in module receives the rows (the real one, when
    installed, is checked below), and without pandas the message says what to install."""
    import sys
    import types

    fake = types.ModuleType("pandas")
    fake.DataFrame = lambda rows: ("frame", rows)
    monkeypatch.setitem(sys.modules, "pandas", fake)
    res = _small_result()
    kind, rows = res.to_pandas()
    assert kind == "frame" and rows == [{"engine.speed_rpm": 3000.0, "friction_work_J": 1.0, "locked": True}, {"engine.speed_rpm": 4500.0, "friction_work_J": 2.0, "locked": False}]
    monkeypatch.setitem(sys.modules, "pandas", None)  # import pandas now raises ImportError
    with pytest.raises(ImportError, match="needs pandas, which clutchjax does not install: pip install pandas"):
        res.to_pandas()


def test_to_pandas_with_pandas():
    pd = pytest.importorskip("pandas")
    frame = _small_result().to_pandas()
    assert isinstance(frame, pd.DataFrame) and list(frame.columns) == ["engine.speed_rpm", "friction_work_J", "locked"] and frame.shape == (2, 3)
