"""Nothing lost: calibrate, optimise and sweep run in a subprocess, are sent SIGINT mid-run,
resumed, sent SIGKILL mid-run, resumed again to the end; the result equals an uninterrupted
run's, bit for bit, and no temporary or half-written file is left.

The sweep goes through the command line (``clutchjax sweep --out``, chunk files); optimise
and calibrate through their library entry points on tiny grids (the command line runs them
on the full grids, minutes per step), which hold the same checkpoint code.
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
    import json, sys
    import jax
    jax.config.update("jax_enable_x64", True)
    import clutchjax as cj
    from optimize import profiles as P
    tiny = cj.SimConfig(n_radial=5, n_axial=11, t_end_s=1.0, save_dt_s=1e-2, snapshot_times_s=())
    settings = P.Settings(knots=4, steps=int(sys.argv[2]), lr=0.002, checkpoint_every=1)
    try:
        best, _, hist = P.optimise(cj.default_params(), settings, sys.argv[1], log=lambda m: print(m, file=sys.stderr, flush=True), config=tiny)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        sys.exit(130)
    print(json.dumps({"best": best.tolist(), "history": hist.tolist()}))
""")

CALIBRATE = textwrap.dedent("""
    import json, sys
    import jax
    jax.config.update("jax_enable_x64", True)
    import clutchjax as cj
    from optimize import calibrate as cal
    cfg = cj.SimConfig(dt_s=2e-4, save_dt_s=2e-3, n_radial=11, n_axial=5, snapshot_times_s=())  # 37 steps per shaft period
    try:
        r = cal.calibrate(sys.argv[1], steps=int(sys.argv[2]), lr=0.05, checkpoint_every=1, config=cfg, write_report=False,
                          log=lambda m: print(m, file=sys.stderr, flush=True), patience=100)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        sys.exit(130)
    print(json.dumps({"u": r["u"].tolist(), "last_u": r["last_u"].tolist(), "loss": r["loss"], "steps": r["steps"]}))
""")


CACHE = {}


def _start(argv):
    # One persistent compilation cache for the runs of a test: the resumed runs compile the
    # same programs, and the cache makes them start in seconds (results are bit-identical).
    env = {**os.environ, "PYTHONUNBUFFERED": "1", "JAX_COMPILATION_CACHE_DIR": CACHE["dir"], "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS": "0"}
    return subprocess.Popen(argv, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)


@pytest.fixture(autouse=True)
def _compilation_cache(tmp_path):
    CACHE["dir"] = str(tmp_path / "jax-cache")
    yield
    CACHE.clear()


def _run(argv, timeout=900):
    proc = _start(argv)
    out, err = proc.communicate(timeout=timeout)
    assert proc.returncode == 0, err[-3000:]
    return out, err


def _interrupt(argv, ready, sig, timeout=600):
    """Start ``argv``; once ``ready()`` is true send ``sig`` (SIGINT: wait for a clean exit,
    status 130; SIGKILL: at once). Returns the exit status and stderr."""
    proc = _start(argv)
    t0 = time.monotonic()
    while not ready():
        assert proc.poll() is None, "the run ended before it could be interrupted: " + proc.stderr.read()[-2000:]
        assert time.monotonic() - t0 < timeout, "the run made no progress"
        time.sleep(0.05)
    proc.send_signal(sig)
    try:
        _, err = proc.communicate(timeout=120)
    except subprocess.TimeoutExpired:  # SIGINT not honoured within 2 min: that is a failure, but clean up
        proc.kill()
        proc.communicate()
        raise AssertionError(f"{argv[:4]} did not stop within 2 minutes of {sig!r}") from None
    return proc.returncode, err


def _no_temporaries(folder):
    return [str(p) for p in Path(folder).rglob(f"*{cj.files.TMP_SUFFIX}")]


def _checkpoint_step(path):
    try:
        with np.load(path, allow_pickle=False) as data:
            return int(data["step"])
    except (OSError, KeyError, ValueError, EOFError):  # not there yet (it is never half-written: see below)
        return 0


def _kill_twice_and_resume(argv, folder, progress, first, second, result_of):
    """The SIGINT, then SIGKILL, then resume sequence; returns the resumed result."""
    rc, err = _interrupt(argv, lambda: progress() >= first, signal.SIGINT)
    assert rc == 130, err[-2000:]
    assert "Traceback" not in err and "interrupted" in err, err[-2000:]
    assert _no_temporaries(folder) == []
    done = progress()
    rc, err = _interrupt(argv, lambda: progress() >= max(second, done + 1), signal.SIGKILL)
    assert rc == -signal.SIGKILL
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
        assert "already done" in err  # the resumed run skipped the chunks on disk
        with open(folder / "sweep.csv") as fh:
            return [{k: v for k, v in row.items() if not k.endswith("time_s") or k in ("engagement_time_s", "response_time_s")} for row in csv.DictReader(fh)]

    # --resume: the folder exists after the first interruption; rerunning continues there
    resumed = _kill_twice_and_resume(base + ["--out", str(folder), "--resume"], folder, progress, 2, 5, table)
    with open(tmp_path / "straight" / "sweep.csv") as fh:
        straight = [{k: v for k, v in row.items() if k in resumed[0]} for row in csv.DictReader(fh)]
    assert len(resumed) == 19 and resumed == straight
    for p in chunks.iterdir():  # every chunk on disk is whole
        with np.load(p) as data:
            assert data.files


@pytest.mark.slow
def test_optimise_killed_twice_resumes_to_the_uninterrupted_result(tmp_path):
    steps = "6"
    straight, _ = _run([sys.executable, "-c", OPTIMISE, str(tmp_path / "straight"), steps])
    folder = tmp_path / "cut"
    resumed = _kill_twice_and_resume(
        [sys.executable, "-c", OPTIMISE, str(folder), steps],
        folder,
        lambda: _checkpoint_step(folder / "checkpoint.npz"),
        2,
        4,
        lambda out, err: (out, err),
    )
    out, err = resumed
    assert "resuming from" in err
    assert json.loads(out) == json.loads(straight)


@pytest.mark.deep  # about 12 minutes on 2 cores (four processes, each step fits all paper cases): pytest -m deep
def test_calibrate_killed_twice_resumes_to_the_uninterrupted_result(tmp_path):
    steps = "3"
    straight, _ = _run([sys.executable, "-c", CALIBRATE, str(tmp_path / "straight"), steps])
    folder = tmp_path / "cut"
    out, err = _kill_twice_and_resume(
        [sys.executable, "-c", CALIBRATE, str(folder), steps],
        folder,
        lambda: _checkpoint_step(folder / "checkpoint.npz"),
        1,
        2,
        lambda out, err: (out, err),
    )
    assert "resuming from" in err
    assert json.loads(out) == json.loads(straight)
    assert sorted(p.name for p in folder.iterdir()) == ["checkpoint.npz"]
