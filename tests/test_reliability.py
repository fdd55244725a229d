"""Never a silently wrong result: stored chunks and checkpoints are reused only by the run
they belong to, damaged ones are detected and recomputed, sizes are bounded before any
work, the driveline step suits the parameter set, and signals end a command cleanly.

Each case of the reliability issue is a test here (the file-content and library-boundary
cases: tests/test_file_contents.py and tests/test_boundary.py; killing runs at random
points: tests/test_resume.py).
"""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from cli_helpers import assert_one_line_error, run

import clutchjax as cj
from clutchjax.sim import limits
from clutchjax.io.batch import chunk_files, run_batch
from clutchjax.io.store import RecordError, identity, load_record, save_record

ROOT = Path(__file__).resolve().parents[1]


def sweep_json(capsys, *argv):
    rc, out, err = run(capsys, "sweep", "--no-thermal", *argv, "--json")
    assert rc == 0, err
    return {r["speed_rpm"]: r["friction_work_J"] for r in json.loads(out)}, err


# ---- resume identity ------------------------------------------------------------------------


def test_a_sweep_into_another_runs_folder_never_reuses_its_chunks(capsys, tmp_path):
    """The issue's case: a 1000-2000 r/min sweep, then 5000-6000 r/min into the same folder
    used to report the first sweep's friction work for the second's speeds."""
    folder = tmp_path / "e1"
    first, _ = sweep_json(capsys, "--speed-rpm", "1000:2000:500", "--chunk", "2", "--out", folder)
    fresh, _ = sweep_json(capsys, "--speed-rpm", "5000:6000:500", "--chunk", "2")
    assert all(fresh[s] > 9e4 for s in fresh)  # 97 kJ and up: nothing like the 3.4-13.9 kJ at low speed
    for flag in ("--resume", "--force"):
        again, err = sweep_json(capsys, "--speed-rpm", "5000:6000:500", "--chunk", "2", "--out", folder, flag)
        assert again == fresh, flag
        assert "already done" not in err
    # --force discarded the first run's chunks; --resume had left them alone
    assert len(chunk_files(folder / "chunks")) == 2
    # the same run resumed reuses its own, verified
    again, err = sweep_json(capsys, "--speed-rpm", "5000:6000:500", "--chunk", "2", "--out", folder, "--resume")
    assert again == fresh and err.count("verified") == 2
    assert first[1000.0] < 4e3


def test_force_and_resume_are_exclusive_and_need_out(capsys, tmp_path):
    assert_one_line_error(*run(capsys, "sweep", "--speed-rpm", "1500:2000:500", "--force", "--resume", "--out", tmp_path / "x"), "not allowed with argument")
    assert_one_line_error(*run(capsys, "sweep", "--speed-rpm", "1500:2000:500", "--resume"), "--resume needs --out")
    folder = tmp_path / "there"
    folder.mkdir()
    assert_one_line_error(*run(capsys, "sweep", "--speed-rpm", "1500:2000:500", "--out", folder), "use --resume to continue")


THERMAL = cj.SimConfig(n_radial=11, n_axial=5, t_end_s=1.5, save_dt_s=1e-2, snapshot_times_s=())


@pytest.mark.slow  # three compilations of the coupled batch (15 s); the driveline case above runs by default
def test_a_thermal_batch_into_a_folder_of_a_finer_speed_grid_gives_its_own_results(params, tmp_path):
    """5000:6000:500 into a folder from 5000:6000:100 (the thermal case of the issue)."""
    out = tmp_path / "chunks"
    run_batch(params, "linear", THERMAL, {"engine.speed_rpm": np.arange(5000.0, 6001.0, 100.0)}, 4, out=out)
    coarse = np.array([5000.0, 5500.0, 6000.0])
    lines = []
    got = run_batch(params, "linear", THERMAL, {"engine.speed_rpm": coarse}, 4, out=out, progress=lines.append)
    fresh = run_batch(params, "linear", THERMAL, {"engine.speed_rpm": coarse}, 4)
    for k in ("friction_work_J", "peak_temperature_C", "engagement_time_s"):
        np.testing.assert_array_equal(got.metrics[k], fresh.metrics[k])
    assert not any("already done" in m for m in lines) and any("other runs" in m for m in lines)


@pytest.mark.filterwarnings("ignore::clutchjax.studies.sensitivity.SobolAccuracyWarning")  # N = 8 is too few on purpose
def test_a_sobol_study_into_a_folder_of_fewer_samples_gives_its_own_indices(params, tmp_path):
    """--samples 16 into a --samples 8 folder: reused chunks and then a reshape traceback."""
    from clutchjax.studies.sensitivity import sobol_study

    config = cj.SimConfig(thermal=False, t_end_s=1.5, save_dt_s=1e-2, snapshot_times_s=())
    ranges = {"engine.speed_rpm": (4500.0, 6500.0, ""), "clutch.mu_static": (0.28, 0.34, ""), "fan.inertia_kg_m2": (0.55, 0.67, "")}
    kw = dict(config=config, ranges=ranges, metrics=("friction_work_J", "engagement_time_s"), chunk_size=8)
    sobol_study(params, "sigmoid", n=8, out=tmp_path / "chunks", **kw)
    resumed = sobol_study(params, "sigmoid", n=16, out=tmp_path / "chunks", **kw)
    fresh = sobol_study(params, "sigmoid", n=16, **kw)
    assert resumed["metrics"] == fresh["metrics"]


# ---- integrity of stored files --------------------------------------------------------------


def _damage(path, how, other=None):
    if how == "truncated":
        os.truncate(path, 3000)
    elif how == "random bytes":
        path.write_bytes(np.random.default_rng(0).bytes(5000))
    elif how == "empty":
        path.write_bytes(b"")
    elif how == "swapped":
        path.write_bytes(other.read_bytes())
    elif how == "one byte flipped":
        data = bytearray(path.read_bytes())
        data[len(data) // 2] ^= 0xFF
        path.write_bytes(bytes(data))


@pytest.mark.parametrize("how", ["truncated", "random bytes", "empty", "swapped", "one byte flipped"])
def test_a_damaged_or_swapped_chunk_is_reported_and_recomputed(capsys, tmp_path, how):
    folder = tmp_path / "sw"
    fresh, _ = sweep_json(capsys, "--speed-rpm", "5000:6000:500", "--chunk", "1", "--out", folder)
    chunks = chunk_files(folder / "chunks")
    assert len(chunks) == 3
    _damage(chunks[2], how, other=chunks[0])
    again, err = sweep_json(capsys, "--speed-rpm", "5000:6000:500", "--chunk", "1", "--out", folder, "--resume")
    assert again == fresh
    assert "Traceback" not in err
    complaint = [line for line in err.splitlines() if "recomputing" in line]
    assert len(complaint) == 1 and chunks[2].name in complaint[0], err
    assert err.count("verified") == 2


def test_records_hold_format_kind_identity_and_checksum(tmp_path):
    path = tmp_path / "r.npz"
    ident = identity(samples=np.array([1.0, 2.0]), note="x")
    save_record(path, "batch-chunk", ident, a=np.arange(3.0))
    np.testing.assert_array_equal(load_record(path, "batch-chunk", ident)["a"], np.arange(3.0))
    with pytest.raises(RecordError, match="expected") as e:
        load_record(path, "optimize-checkpoint", ident)
    assert not e.value.foreign
    with pytest.raises(RecordError, match="other inputs") as e:
        load_record(path, "batch-chunk", identity(samples=np.array([1.0, 2.0 + 1e-15]), note="x"))
    assert e.value.foreign
    # a record rewritten with other contents but the old header fails its checksum
    with np.load(path) as data:
        arrays = {k: data[k] for k in data.files}
    arrays["a"] = arrays["a"] + 1
    np.savez(path, **arrays)
    with pytest.raises(RecordError, match="checksum"):
        load_record(path, "batch-chunk", ident)
    # a plain npz without the header is not taken for a record
    np.savez(path, a=np.arange(3.0))
    with pytest.raises(RecordError, match="not a clutchjax record"):
        load_record(path, "batch-chunk", ident)


def test_a_damaged_zip_header_is_a_damaged_record(tmp_path):
    """A flipped flag in the zip directory makes zipfile raise RuntimeError ("encrypted")
    or NotImplementedError, not BadZipFile: still a damaged record, not a traceback."""
    path = tmp_path / "r.npz"
    ident = identity(x=1.0)
    save_record(path, "batch-chunk", ident, a=np.arange(3.0))
    data = bytearray(path.read_bytes())
    at = data.index(b"PK\x01\x02")
    flagged = bytearray(data)
    flagged[at + 8] |= 0x01  # general purpose flag: encrypted
    path.write_bytes(bytes(flagged))
    with pytest.raises(RecordError, match="unreadable"):
        load_record(path, "batch-chunk", ident)
    data[at + 10] = 0x63  # compression method: unknown
    path.write_bytes(bytes(data))
    with pytest.raises(RecordError, match="unreadable"):
        load_record(path, "batch-chunk", ident)


def test_a_function_profile_is_never_resumed_from_disk(params, tmp_path):
    """Every lambda of one factory has the same name: a name is no identity."""
    make = lambda rate: cj.FunctionProfile(lambda t: rate * t)  # noqa: E731
    config = cj.SimConfig(thermal=False, t_end_s=0.2, save_dt_s=1e-2, snapshot_times_s=())
    with pytest.raises(cj.ParameterError, match="cannot be stored and resumed"):
        run_batch(params, make(2e5), config, {"engine.speed_rpm": np.array([6000.0])}, 1, out=tmp_path / "c")
    with pytest.raises(TypeError):
        identity(profile=make(2e5))


def test_another_strategy_or_parameter_file_into_the_same_folder_is_recomputed(capsys, tmp_path):
    folder = tmp_path / "sw"
    sweep_json(capsys, "--speed-rpm", "5000:6000:1000", "--strategy", "linear", "--out", folder)
    fresh, _ = sweep_json(capsys, "--speed-rpm", "5000:6000:1000", "--strategy", "sigmoid")
    again, err = sweep_json(capsys, "--speed-rpm", "5000:6000:1000", "--strategy", "sigmoid", "--out", folder, "--resume")
    assert again == fresh and "already done" not in err
    light = tmp_path / "light.toml"
    light.write_text("[fan]\ninertia_kg_m2 = 0.5\n")
    fresh, _ = sweep_json(capsys, "--speed-rpm", "5000:6000:1000", "--params", light)
    again, err = sweep_json(capsys, "--speed-rpm", "5000:6000:1000", "--params", light, "--out", folder, "--resume")
    assert again == fresh and "already done" not in err


def test_a_refused_overwrite_deletes_nothing(capsys, tmp_path, monkeypatch):
    folder = tmp_path / "sw"
    sweep_json(capsys, "--speed-rpm", "5000:6000:500", "--chunk", "1", "--out", folder)
    before = sorted(p.name for p in folder.rglob("*"))
    monkeypatch.setenv("CLUTCHJAX_MEMORY_BYTES", str(2e6))
    rc, out, err = run(capsys, "sweep", "--no-thermal", "--speed-rpm", "5000:6000:500", "--chunk", "3", "--out", folder, "--force")
    assert_one_line_error(rc, out, err, "--chunk = 3 needs about")
    assert sorted(p.name for p in folder.rglob("*")) == before


def test_the_package_imports_lazily_and_keeps_its_names():
    code = (
        "import sys, clutchjax as cj\n"
        "assert 'jax' not in sys.modules, 'import clutchjax imported jax'\n"
        "import clutchjax.io.batch, clutchjax.sim.simulate, clutchjax.sim.objectives\n"
        "assert callable(cj.simulate) and callable(cj.objectives) and cj.simulate.__module__ == 'clutchjax.sim.simulate'\n"
        "from clutchjax import simulate, SimConfig\n"
        "assert simulate is cj.simulate and SimConfig is cj.model.config.SimConfig\n"
        "assert set(cj.__all__) <= set(dir(cj)) and cj.io.files.TMP_SUFFIX\n"
        "import pickle; assert pickle.loads(pickle.dumps(cj.SimConfig(dt_s=5e-5))) == cj.SimConfig(dt_s=5e-5)\n"
        "try:\n    cj.no_such_name\nexcept AttributeError:\n    pass\nelse:\n    raise SystemExit('no AttributeError')\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]


def test_identity_tells_apart_what_repr_would_not():
    assert identity(x=0.1 + 0.2) != identity(x=0.3)
    big = np.zeros(5000)
    other = big.copy()
    other[2500] = 1e-300  # numpy's repr summarises this away
    assert identity(x=big) != identity(x=other)
    assert identity(x=cj.Sigmoid(10.0, 0.5)) != identity(x=cj.Sigmoid(10.0, 0.5000000001))
    assert identity(x=cj.Sigmoid(10.0, 0.5)) == identity(x=cj.Sigmoid(10.0, 0.5))


TINY = cj.SimConfig(n_radial=5, n_axial=11, t_end_s=1.0, save_dt_s=1e-2, snapshot_times_s=())


@pytest.mark.slow  # two optimiser compilations (40 s); the chunk cases above run by default
@pytest.mark.parametrize("how", ["random bytes", "truncated"])
def test_a_damaged_optimiser_checkpoint_is_reported_and_the_run_starts_afresh(params, tmp_path, how):
    from clutchjax.studies import profile_optimization as P

    settings = P.Settings(knots=4, steps=2, lr=0.002, checkpoint_every=1)
    fresh, _, hist_fresh = P.optimise(params, settings, tmp_path / "fresh", log=lambda m: None, config=TINY)
    folder = tmp_path / "cut"
    P.optimise(params, settings, folder, log=lambda m: None, config=TINY)
    _damage(folder / "checkpoint.npz", how)
    messages = []
    again, _, hist = P.optimise(params, settings, folder, log=messages.append, config=TINY)
    assert "checkpoint.npz" in messages[0] and "starting afresh" in messages[0] and "unreadable" in messages[0]
    np.testing.assert_array_equal(again, fresh)
    np.testing.assert_array_equal(hist, hist_fresh)


@pytest.mark.slow  # the calibration's loss takes a minute to compile, even on one paper case
def test_a_damaged_calibration_checkpoint_is_reported_and_the_run_starts_afresh(tmp_path):
    from clutchjax.studies import calibration as cal

    cfg = cj.SimConfig(dt_s=2e-4, save_dt_s=2e-3, n_radial=11, n_axial=5, snapshot_times_s=())
    kw = dict(steps=1, lr=0.05, checkpoint_every=1, config=cfg, write_report=False, log=lambda m: None, cases=("sigmoid",))
    fresh = cal.calibrate(tmp_path / "fresh", **kw)
    (tmp_path / "cut").mkdir()
    (tmp_path / "cut" / "checkpoint.npz").write_bytes(np.random.default_rng(1).bytes(4000))
    messages = []
    again = cal.calibrate(tmp_path / "cut", **{**kw, "log": messages.append})
    assert "unreadable" in messages[0] and "starting afresh" in messages[0]
    np.testing.assert_array_equal(again["u"], fresh["u"])


# ---- bounds before work ---------------------------------------------------------------------


def test_the_chunk_is_capped_at_the_number_of_samples(capsys):
    t0 = time.perf_counter()
    got, err = sweep_json(capsys, "--speed-rpm", "5000:5500:500", "--chunk", "1000000")
    assert time.perf_counter() - t0 < 120
    assert set(got) == {5000.0, 5500.0} and "chunk 1/1: samples 0-1" in err


def test_a_chunk_larger_than_this_machines_memory_is_refused_with_the_largest_that_fits(capsys, monkeypatch):
    monkeypatch.setenv("CLUTCHJAX_MEMORY_BYTES", str(200e6))
    per_run = limits.run_bytes(cj.SimConfig(snapshot_times_s=()))
    fits = int(0.75 * 200e6 // per_run)
    assert 1 <= fits < 10
    rc, out, err = run(capsys, "sweep", "--speed-rpm", "1500:6000:500", "--chunk", "10")
    assert_one_line_error(rc, out, err, "--chunk = 10 needs about")
    assert f"at most {fits} fits" in err


@pytest.mark.parametrize(
    "argv,match",
    [
        (["sweep", "--speed-rpm", "1:12000:1e-6"], "at most 10000"),
        (["sensitivity", "--samples", "1000000000"], "at most"),
        (["simulate", "--n-radial", "20001", "--n-axial", "20001"], "--n-radial = 20001"),
        (["simulate", "--thermal-dt", "1e-12", "--thermal-solver", "explicit"], "--thermal-dt = 1e-12 s means"),
        (["simulate", "--thermal-dt", "1e-12"], "thermal_dt_s = 1e-12 s is below dt_s = 0.0001 s: the modal solver is exact for any step"),
        (["simulate", "--no-thermal", "--t-end", "3600", "--dt", "1e-4"], None),
    ],
)
def test_sizes_are_bounded_before_any_work(capsys, argv, match, monkeypatch):
    if match is None:  # 3.6e7 steps fit the step limit, and their histories this machine's memory...
        monkeypatch.setenv("CLUTCHJAX_MEMORY_BYTES", str(5e8))  # ...but not a 0.5 GB one
        match = "--t-end = 3600 s saves"
    t0 = time.perf_counter()
    assert_one_line_error(*run(capsys, *argv), match)
    assert time.perf_counter() - t0 < 30  # refused up front: no compilation, no run


def test_the_sensitivity_budget_names_the_largest_sample_count():
    from clutchjax.studies.sensitivity import SOBOL_RANGES

    config = cj.SimConfig(n_radial=101, n_axial=16, snapshot_times_s=())
    plan = cj.thermal_plan(cj.default_params(), config)
    per_run = limits.run_seconds(config, plan)
    d = len(SOBOL_RANGES) + 2
    largest = int(limits.MAX_ESTIMATED_S // per_run) // d
    with pytest.raises(cj.ParameterError, match=f"at most {largest} samples fit"):
        limits.check_budget(config, plan, runs=(largest + 1) * d, runs_option="--samples", runs_per_unit=d)
    limits.check_budget(config, plan, runs=largest * d, runs_option="--samples", runs_per_unit=d)


def test_the_memory_estimate_bounds_what_xla_reserves(params):
    """run_bytes is an upper bound of the compiled batch's temporaries, per sample."""
    import jax

    from clutchjax.io.batch import set_leaf

    for config in (cj.SimConfig(thermal=False, snapshot_times_s=()), cj.SimConfig(n_radial=41, n_axial=11, snapshot_times_s=())):
        plan = cj.thermal_plan(params, config)

        def one(s, config=config, plan=plan):
            p, _ = set_leaf(params, None, "engine.speed_rpm", s)
            r = cj.rollout(p, cj.strategy("linear"), config, plan)
            return r.metrics.friction_work_J, r.metrics.finite

        compiled = jax.jit(jax.vmap(one)).lower(np.full(4, 6000.0)).compile()
        used = compiled.memory_analysis().temp_size_in_bytes / 4
        assert used < limits.run_bytes(config) < 4 * used + 2e5, (config, used, limits.run_bytes(config))


# ---- the driveline step ---------------------------------------------------------------------


def test_a_stiff_parameter_set_gets_a_step_that_resolves_it_and_says_so(capsys, tmp_path):
    stiff = tmp_path / "stiff.toml"
    stiff.write_text("[shafts]\noutput_stiffness_Nm_rad = 1e8\n")
    with pytest.raises(cj.ParameterError):  # the default step does not resolve it
        cj.check_step(cj.load_params(stiff), 1e-4)
    rc, out, err = run(capsys, "sweep", "--speed-rpm", "6000:6000:1", "--no-thermal", "--params", stiff, "--json")
    assert rc == 0, err
    note = [line for line in err.splitlines() if "note:" in line]
    assert len(note) == 1 and "chosen for this parameter set" in note[0]
    row = json.loads(out)[0]
    assert row["dt_s"] < 1e-4 and row["locked"]
    cj.check_step(cj.load_params(stiff), row["dt_s"])  # and it is one the set accepts
    # an explicit --dt the set cannot take is refused, naming the valid range
    assert_one_line_error(*run(capsys, "sweep", "--speed-rpm", "6000:6000:1", "--params", stiff, "--dt", "1e-4"), "valid: dt_s <=")


@pytest.mark.parametrize("command", [["simulate"], ["sweep", "--speed-rpm", "6000:6000:1"], ["reproduce"], ["sensitivity"], ["optimize"], ["calibrate"]])
def test_every_command_that_runs_a_set_takes_dt_and_names_its_range(capsys, command):
    rc, out, err = run(capsys, *command, "--dt", "6e-4")
    assert rc == 2 and err.count("\n") == 1 and "Traceback" not in err, err
    assert "--dt" in err and "5e-4" in err.replace("0.0005", "5e-4") and "jerk_filter" not in err


def test_choose_step_keeps_the_default_for_the_default_set(params):
    assert cj.choose_step(params) == (1e-4, "")
    assert cj.choose_step(params, 5e-5) == (5e-5, "")
    for bad in (float("nan"), 0.0, -1e-4, True, "1e-4", 1e-3):
        with pytest.raises(cj.ParameterError, match="--dt"):
            cj.choose_step(params, bad)


# ---- signals --------------------------------------------------------------------------------


def _cli(*argv, **kw):
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    return subprocess.Popen(
        [sys.executable, "-m", "clutchjax.cli", *argv], cwd=kw.pop("cwd", ROOT), stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env, **kw
    )


@pytest.mark.parametrize("after_s", [0.5, 2.5, 4.5])
def test_ctrl_c_at_any_moment_exits_130_with_one_line(after_s, tmp_path):
    """Importing JAX (0.5 s), compilation and running: the issue saw exit 139 (a crash) in
    5 of 5 tries between 4 and 5.5 s. Either the run finished first (exit 0, whole output) or
    it was interrupted: status 130, one line, nothing on stdout. (The first ~50 ms are the
    Python interpreter's own start-up, before any of our code runs: a SIGINT there is
    Python's, with its traceback.)"""
    proc = _cli("simulate", "--t-end", "3", "--json", cwd=tmp_path)
    time.sleep(after_s)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=120)
    err = err.decode()
    if proc.returncode == 0:
        assert json.loads(out)["locked"]
        return
    assert proc.returncode == 130, (proc.returncode, err)
    lines = err.strip().splitlines()
    assert lines[-1] == "clutchjax: interrupted" and all(line.startswith("clutchjax simulate: compil") for line in lines[:-1]) and out == b"", err


@pytest.mark.slow  # 38 s of repeated interrupted runs; .ci/run runs it with the slow tests
def test_ctrl_c_while_writing_leaves_no_partial_output(tmp_path):
    """reproduce writes into a hidden sibling folder renamed into place at the end: a
    SIGINT while it writes its tables and figures leaves nothing behind."""
    proc = _cli("reproduce", "--out", str(tmp_path / "r"), cwd=tmp_path)
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline and not list(tmp_path.glob(".r.*/table2.md")):  # the cases are done: writing
        assert proc.poll() is None, proc.stderr.read()[-2000:]
        time.sleep(0.02)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=120)
    err = err.decode()
    assert proc.returncode == 130, err[-2000:]
    assert err.strip().splitlines()[-1] == "clutchjax: interrupted" and "Traceback" not in err  # after its progress lines
    assert list(tmp_path.iterdir()) == []


def test_a_closed_stdout_ends_quietly():
    proc = _cli("params")
    proc.stdout.close()  # before it writes: its write then meets a closed pipe
    _, err = proc.communicate(timeout=60)
    assert err == b""
    assert proc.returncode in (0, -signal.SIGPIPE)
