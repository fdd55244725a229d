"""Nothing lost: calibrate, optimise and sweep run in a subprocess, are sent SIGINT mid-run,
resumed, sent SIGKILL mid-run, resumed again to the end; the result equals an uninterrupted
run's, bit for bit, and no temporary or half-written file is left.

The sweep goes through the command line (``clutchjax sweep --out``, chunk files); optimise
and calibrate through their library entry points (clutchjax.studies.profile_optimization.optimise,
clutchjax.studies.calibration.calibrate) on tiny grids (the command line runs them on the full
grids, minutes per step), which hold the same checkpoint code (clutchjax.io.checkpoint).
"""

import csv
import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

import clutchjax as cj

ROOT = Path(__file__).resolve().parents[1]

OPTIMISE = textwrap.dedent("""
    import json, signal, sys, time
    import jax
    jax.config.update("jax_enable_x64", True)
    import clutchjax as cj
    from clutchjax.studies import profile_optimization as P
    tiny = cj.SimConfig(n_radial=5, n_axial=11, t_end_s=1.0, save_dt_s=1e-2, snapshot_times_s=())
    settings = P.Settings(knots=4, steps=int(sys.argv[2]), lr=0.002, checkpoint_every=1)
    try:
        best, _, hist = P.optimise(cj.default_params(), settings, sys.argv[1], log=lambda m: (print(m, file=sys.stderr, flush=True), time.sleep(0.4)), config=tiny)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        sys.exit(130)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # done: a SIGINT now, while it prints and exits, finds it finished
    print(json.dumps({"best": best.tolist(), "history": hist.tolist()}))
""")

CALIBRATE = textwrap.dedent("""
    import json, signal, sys, time
    import jax
    jax.config.update("jax_enable_x64", True)
    import clutchjax as cj
    from clutchjax.studies import calibration as cal
    cfg = cj.SimConfig(dt_s=2e-4, save_dt_s=2e-3, n_radial=11, n_axial=5, snapshot_times_s=())  # 37 steps per shaft period
    try:
        r = cal.calibrate(sys.argv[1], steps=int(sys.argv[2]), lr=0.05, checkpoint_every=1, config=cfg, write_report=False,
                          log=lambda m: (print(m, file=sys.stderr, flush=True), time.sleep(0.4)), patience=100, cases=("sigmoid",))
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        sys.exit(130)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # done: a SIGINT now, while it prints and exits, finds it finished
    print(json.dumps({"u": r["u"].tolist(), "last_u": r["last_u"].tolist(), "loss": r["loss"], "steps": r["steps"]}))
""")


SENSITIVITY = textwrap.dedent("""
    import json, signal, sys, time
    import jax
    jax.config.update("jax_enable_x64", True)
    import clutchjax as cj
    from clutchjax.studies.sensitivity import sobol_study
    config = cj.SimConfig(thermal=False, t_end_s=1.5, save_dt_s=1e-2, snapshot_times_s=())
    ranges = {"engine.speed_rpm": (4500.0, 6500.0, ""), "clutch.mu_static": (0.28, 0.34, ""), "fan.inertia_kg_m2": (0.55, 0.67, "")}
    try:
        study = sobol_study(cj.default_params(), "sigmoid", config, n=16, ranges=ranges, metrics=("friction_work_J", "engagement_time_s"),
                            chunk_size=4, out=sys.argv[1], progress=lambda m: (print(m, file=sys.stderr, flush=True), time.sleep(0.05)))
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        sys.exit(130)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # done: a SIGINT now, while it prints and exits, finds it finished
    print(json.dumps(study["metrics"]))
""")


# Each script sleeps a little after every progress line (0.4 s a step, 0.05 s a chunk): with
# the session's compilation cache warm, a step takes milliseconds, and a run could finish
# between reaching its kill point and the signal (both runs ending with status 0).
# Kill points are drawn at random (seeded, so that a failure can be rerun): after how many
# stored results the first and second kill come, and a delay after that, so that a kill
# can land while a file is being written.
def _kill_points(total, max_delay=0.3):
    """After how many of ``total`` stored results to send the SIGINT and the SIGKILL, and a
    delay after each (at most ``max_delay`` s: less than a few results take, so that the
    run is still going)."""
    # one generator per test, so that a test's draw does not depend on which others ran
    test = os.environ.get("PYTEST_CURRENT_TEST", "").split(" ")[0]
    rng = np.random.default_rng([int(os.environ.get("CLUTCHJAX_KILL_SEED", "20261215")), *test.encode()])
    first = int(rng.integers(1, max(2, total // 2)))
    second = int(rng.integers(first + 1, max(first + 2, (3 * total) // 4)))
    return first, second, float(rng.uniform(0.0, max_delay))


def _start(argv):
    # The session's persistent compilation cache (tests/conftest.py) for every run: the resumed
    # runs compile the same programs as the first, and so do the in-process checkpoint tests of
    # test_reliability; the cache makes them start in seconds (results are bit-identical).
    cache = os.environ["CLUTCHJAX_CACHE_DIR"]
    env = {**os.environ, "PYTHONUNBUFFERED": "1", "JAX_COMPILATION_CACHE_DIR": cache, "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS": "0"}
    return subprocess.Popen(argv, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)


def _run(argv, timeout=900):
    proc = _start(argv)
    out, err = proc.communicate(timeout=timeout)
    assert proc.returncode == 0, err[-3000:]
    return out, err


def _interrupt(argv, ready, sig, timeout=600, delay=0.0):
    """Start ``argv``; once ``ready()`` is true (and ``delay`` seconds later) send ``sig``
    (SIGINT: wait for a clean exit, status 130; SIGKILL: at once). Returns the exit status
    and stderr."""
    proc = _start(argv)
    t0 = time.monotonic()
    while not ready():
        if proc.poll() is not None:  # it ended first (finished, or failed: the caller checks the status)
            _, err = proc.communicate()
            return proc.returncode, err
        assert time.monotonic() - t0 < timeout, "the run made no progress"
        time.sleep(0.02)
    time.sleep(delay)
    if proc.poll() is not None:  # it finished within the delay: nothing left to interrupt
        _, err = proc.communicate()
        return proc.returncode, err
    proc.send_signal(sig)
    try:
        _, err = proc.communicate(timeout=120)
    except subprocess.TimeoutExpired:  # SIGINT not honoured within 2 min: that is a failure, but clean up
        proc.kill()
        proc.communicate()
        raise AssertionError(f"{argv[:4]} did not stop within 2 minutes of {sig!r}") from None
    return proc.returncode, err


def _no_temporaries(folder):
    return [str(p) for p in Path(folder).rglob(f"*{cj.io.files.TMP_SUFFIX}")]


def _checkpoint_step(path):
    try:
        with np.load(path, allow_pickle=False) as data:
            return int(data["step"])
    except (OSError, KeyError, ValueError, EOFError):  # not there yet (it is never half-written: see below)
        return 0


def _kill_twice_and_resume(argv, folder, progress, first, second, result_of, delay=0.0):
    """The SIGINT, then SIGKILL, then resume sequence; returns the resumed result."""
    rc1, err = _interrupt(argv, lambda: progress() >= first, signal.SIGINT, delay=delay)
    assert rc1 in (130, 0), err[-2000:]
    if rc1 == 130:
        assert "Traceback" not in err and "interrupted" in err, err[-2000:]
    assert _no_temporaries(folder) == []
    done = progress()
    rc2, err = _interrupt(argv, lambda: progress() >= max(second, done + 1), signal.SIGKILL, delay=delay)
    assert rc2 in (-signal.SIGKILL, 0), err[-2000:]
    assert (rc1, rc2) != (0, 0), "neither run was interrupted: the kill points came too late"
    out, err = _run(argv)
    assert _no_temporaries(folder) == []
    return result_of(out, err)


def test_sweep_killed_twice_resumes_to_the_uninterrupted_result(tmp_path):
    base = [sys.executable, "-m", "clutchjax.cli", "sweep", "--strategy", "linear", "--speed-rpm", "1500:6000:250", "--no-thermal", "--chunk", "2"]
    _run(base + ["--out", str(tmp_path / "straight")])
    folder = tmp_path / "cut"
    chunks = folder / "chunks"

    def progress():
        return len(list(chunks.glob("chunk-*.npz"))) if chunks.is_dir() else 0

    def table(out, err):
        assert "already done" in err and "verified" in err  # the resumed run reused the chunks on disk
        with open(folder / "sweep.csv") as fh:
            return [{k: v for k, v in row.items() if not k.endswith("time_s") or k in ("engagement_time_s", "response_time_s")} for row in csv.DictReader(fh)]

    # --resume: the folder exists after the first interruption; rerunning continues there
    first, second, delay = _kill_points(10, max_delay=0.01)  # a chunk takes about 0.03 s
    print(f"kill points: after {first} and {second} of 10 chunks, +{delay:.3f} s")
    resumed = _kill_twice_and_resume(base + ["--out", str(folder), "--resume"], folder, progress, first, second, table, delay)
    with open(tmp_path / "straight" / "sweep.csv") as fh:
        straight = [{k: v for k, v in row.items() if k in resumed[0]} for row in csv.DictReader(fh)]
    assert len(resumed) == 19 and resumed == straight
    for p in chunks.iterdir():  # every chunk on disk is whole
        with np.load(p) as data:
            assert data.files


@pytest.mark.slow  # five processes (about 30 s); the sweep above covers the chunk code by default
def test_sensitivity_killed_twice_resumes_to_the_uninterrupted_result(tmp_path):
    straight, _ = _run([sys.executable, "-c", SENSITIVITY, str(tmp_path / "straight")])
    folder = tmp_path / "cut"
    first, second, delay = _kill_points(20, max_delay=0.005)  # 16 x (3 + 2) runs in chunks of 4, about 0.02 s each
    print(f"kill points: after {first} and {second} of 20 chunks, +{delay:.3f} s")
    out, err = _kill_twice_and_resume(
        [sys.executable, "-c", SENSITIVITY, str(folder)],
        folder,
        lambda: len(list(folder.glob("chunk-*.npz"))) if folder.is_dir() else 0,
        first,
        second,
        lambda out, err: (out, err),
        delay,
    )
    assert "verified" in err
    assert json.loads(out) == json.loads(straight)


def _checkpointed_run_killed_twice_resumes(script, steps, tmp_path):
    """A checkpointing script (optimise, calibrate) killed twice at random steps resumes to
    the uninterrupted result; returns its folder."""
    straight, _ = _run([sys.executable, "-c", script, str(tmp_path / "straight"), str(steps)])
    folder = tmp_path / "cut"
    first, second, delay = _kill_points(steps)
    print(f"kill points: after step {first} and {second} of {steps}, +{delay:.3f} s")
    out, err = _kill_twice_and_resume(
        [sys.executable, "-c", script, str(folder), str(steps)],
        folder,
        lambda: _checkpoint_step(folder / "checkpoint.npz"),
        first,
        second,
        lambda out, err: (out, err),
        delay,
    )
    assert "resuming from" in err
    assert json.loads(out) == json.loads(straight)
    return folder


@pytest.mark.slow
def test_optimise_killed_twice_resumes_to_the_uninterrupted_result(tmp_path):
    _checkpointed_run_killed_twice_resumes(OPTIMISE, 6, tmp_path)


@pytest.mark.slow  # about 2 minutes: the first process compiles the loss (65 s), the others read the compilation cache
def test_calibrate_killed_twice_resumes_to_the_uninterrupted_result(tmp_path):
    """On one paper case (sigmoid) of the calibration's loss: the checkpoint code is the same
    for all four, and four cases take four times as long to compile."""
    folder = _checkpointed_run_killed_twice_resumes(CALIBRATE, 4, tmp_path)
    assert sorted(p.name for p in folder.iterdir()) == ["checkpoint.npz"]
