"""Scale-out for real: two processes on this machine, joined by ``jax.distributed.initialize``
(a coordinator on localhost, CPU collectives over gloo), one CPU device each, run a sweep and
a Sobol' study sharded across both; every number must equal the single-process run's.

Tolerance. Each sample's arithmetic is the same in both runs; what differs is the batch per
compiled call (a balanced chunk of 4 split 2 + 2 over the two processes' devices, against 3 on
one device), which may change XLA's vectorisation and fusion and so the order of a few
floating-point operations. Each such change moves a result by an ulp or so (1.1e-16
relative), and the runs are damped integrations of about 13 000 steps whose round-off adds up
at most linearly: 13 000 × 1.1e-16 ≈ 1.4e-12, so the metrics are compared at rtol = 1e-10
(where the sharded tests of tests/test_batch.py compare too); the runs here agreed bit for
bit. The Sobol' indices are ratios of means of products of centred outputs: a relative error
ε in the outputs moves them by about ε·(mean/std)² ≈ 1e-10 × 25, so atol = 1e-8.

The two processes write to different folders, as hosts without a shared filesystem would:
process 0 alone reads and writes chunk files, and the second run's stored chunks reach
process 1 by broadcast. Every test is slow (three processes compile the coupled and the
driveline batch; about a minute on 2 cores).
"""

import json
import os
import socket
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

import clutchjax as cj
from clutchjax.io.batch import chunk_files, run_batch
from clutchjax.studies.sensitivity import sobol_study

pytestmark = [pytest.mark.slow, pytest.mark.filterwarnings("ignore::clutchjax.studies.sensitivity.SobolAccuracyWarning")]  # N = 8 on purpose

# Shared by the workers and the single-process reference (the worker execs this text).
SETUP = textwrap.dedent("""
    import numpy as np
    import clutchjax as cj

    SWEEP_CONFIG = cj.SimConfig(t_end_s=1.3, n_radial=11, n_axial=5, save_dt_s=1e-2, snapshot_times_s=())
    SPEEDS = {"engine.speed_rpm": np.array([2000.0, 3000.0, 4000.0, 5000.0, 6000.0])}
    SWEEP_CHUNK = 4  # 5 samples: 2 chunks of 4 on two devices (3 padded), of 3 on one (1 padded)
    SOBOL_CONFIG = cj.SimConfig(thermal=False, t_end_s=1.3, save_dt_s=1e-2, snapshot_times_s=())
    SOBOL_RANGES = {"engine.speed_rpm": (4500.0, 6500.0, ""), "clutch.mu_static": (0.28, 0.34, ""), "fan.inertia_kg_m2": (0.55, 0.67, "")}
    SOBOL = dict(n=8, ranges=SOBOL_RANGES, metrics=("friction_work_J", "peak_jerk_rad_s3", "engagement_time_s"), seed=5, chunk_size=16)


    def monte_carlo():
        # the robust Monte Carlo of two bare open-loop controllers: 5 held-out clutches in chunks of 4
        # (on two devices 4 = 2 + 2, then 1 padded to 2), as optimize --controller --robust runs it
        from clutchjax.model import control
        from clutchjax.studies import robust
        from clutchjax.studies.uncertainty import default_uncertainty

        designs = {"linear": control.OpenLoop(cj.strategy("linear")), "sigmoid": control.OpenLoop(cj.strategy("sigmoid"))}
        samples, _, _ = robust.monte_carlo(cj.default_params(), default_uncertainty(), designs, robust.RobustSettings(mc_samples=5), chunk=4, log=lambda m: None)
        return {name: {k: np.asarray(v).tolist() for k, v in d.items()} for name, d in samples.items()}
""")

WORKER = textwrap.dedent("""
    import json, sys
    from pathlib import Path

    import jax

    pid, port, out, setup = int(sys.argv[1]), sys.argv[2], Path(sys.argv[3]), sys.argv[4]
    jax.config.update("jax_enable_x64", True)
    jax.config.update("jax_cpu_collectives_implementation", "gloo")
    jax.distributed.initialize(coordinator_address=f"localhost:{port}", num_processes=2, process_id=pid, initialization_timeout=120)
    assert jax.process_count() == 2 and len(jax.devices()) == 2 and len(jax.local_devices()) == 1, jax.devices()

    import clutchjax.io.batch as batch
    from clutchjax.studies.sensitivity import sobol_study

    exec(open(setup).read())
    calls = {"save": 0, "load": 0}
    save, load = batch.save_record, batch.load_record

    def counted_save(*a, **k):
        calls["save"] += 1
        return save(*a, **k)

    def counted_load(*a, **k):
        calls["load"] += 1
        return load(*a, **k)

    batch.save_record, batch.load_record = counted_save, counted_load
    folder = out / f"chunks-{pid}"  # each its own, as on hosts that share no filesystem
    params = cj.default_params()
    lines, again_lines = [], []
    sweep = cj.run_batch(params, "linear", SWEEP_CONFIG, SPEEDS, SWEEP_CHUNK, out=folder, progress=lines.append)
    again = cj.run_batch(params, "linear", SWEEP_CONFIG, SPEEDS, SWEEP_CHUNK, out=folder, progress=again_lines.append)
    study = sobol_study(params, "sigmoid", SOBOL_CONFIG, **SOBOL)
    result = {
        "process": jax.process_index(),
        "sweep": {k: v.tolist() for k, v in sweep.metrics.items()},
        "again": {k: v.tolist() for k, v in again.metrics.items()},
        "layout": [sweep.chunks, sweep.chunk_length, sweep.padding],
        "sweep_run_s": sweep.run_time_s,
        "lines": lines,
        "again_lines": again_lines,
        "calls": calls,
        "study": study["metrics"],
        "monte_carlo": monte_carlo(),
    }
    (out / f"result-{pid}.json").write_text(json.dumps(result))
    jax.distributed.shutdown()
""")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("localhost", 0))
        return s.getsockname()[1]


def _start_workers(tmp):
    (tmp / "worker.py").write_text(WORKER)
    (tmp / "setup.py").write_text(SETUP)
    env = {k: v for k, v in os.environ.items() if k not in ("XLA_FLAGS", "JAX_NUM_CPU_DEVICES")}
    env["JAX_PLATFORMS"] = "cpu"
    port = str(_free_port())
    procs = []
    for i in range(2):
        # output to files, not pipes: a process blocked on a full pipe would stall the other in a collective
        cmd = [sys.executable, str(tmp / "worker.py"), str(i), port, str(tmp), str(tmp / "setup.py")]
        with open(tmp / f"log-{i}.txt", "w") as log:
            procs.append(subprocess.Popen(cmd, env=env, stdout=log, stderr=log))
    return procs


def _wait(procs, tmp, timeout_s=900):
    deadline = time.monotonic() + timeout_s
    try:
        for p in procs:
            p.wait(timeout=max(1.0, deadline - time.monotonic()))
    finally:
        for p in procs:  # one failed: the other waits on it in a collective
            if p.poll() is None:
                p.kill()
                p.wait()
    for i, p in enumerate(procs):
        assert p.returncode == 0, f"process {i} exited with {p.returncode}:\n{(tmp / f'log-{i}.txt').read_text()[-3000:]}"


@pytest.fixture(scope="module")
def two_processes(tmp_path_factory):
    """Run the two workers and, while they run, the same sweep and study in this one process."""
    tmp = tmp_path_factory.mktemp("distributed")
    t0 = time.perf_counter()
    procs = _start_workers(tmp)
    setup = {}
    exec(SETUP, setup)
    try:
        params = cj.default_params()
        lines = []
        single = run_batch(params, "linear", setup["SWEEP_CONFIG"], setup["SPEEDS"], setup["SWEEP_CHUNK"], progress=lines.append)
        study = sobol_study(params, "sigmoid", setup["SOBOL_CONFIG"], **setup["SOBOL"])
        mc = setup["monte_carlo"]()
    finally:
        _wait(procs, tmp)
    results = [json.loads((tmp / f"result-{i}.json").read_text()) for i in range(2)]
    return {"tmp": tmp, "workers": results, "single": single, "single_lines": lines, "study": study, "monte_carlo": mc, "wall_s": time.perf_counter() - t0}


def _assert_equal_metrics(got: dict, want: dict):
    assert set(got) == set(want)
    for k, w in want.items():
        g = np.asarray(got[k])
        w = np.asarray(w)
        if w.dtype == bool:
            np.testing.assert_array_equal(g, w, err_msg=k)
        else:
            np.testing.assert_allclose(g, w, rtol=1e-10, atol=0, err_msg=k)


def test_a_sweep_sharded_over_two_processes_equals_the_single_process_run(two_processes):
    single = two_processes["single"]
    first, second = two_processes["workers"]
    assert (single.chunks, single.chunk_length, single.padding) == (2, 3, 1)
    for w in (first, second):
        assert w["layout"] == [2, 4, 3]  # a whole number per device: 2 × (2 + 2)
        _assert_equal_metrics(w["sweep"], single.metrics)
        _assert_equal_metrics(w["again"], single.metrics)
    assert all(single.metrics["locked"]) and np.all(np.diff(single.metrics["friction_work_J"]) > 0)
    # process 0 alone wrote, read and reported; process 1 got the stored chunks by broadcast
    tmp = two_processes["tmp"]
    assert len(chunk_files(tmp / "chunks-0")) == 2 and not (tmp / "chunks-1").exists()
    assert first["calls"] == {"save": 2, "load": 4} and second["calls"] == {"save": 0, "load": 0}
    assert first["lines"][0] == "5 sample(s) in 2 chunk(s) of 4 (one compilation); 3 padded run(s) in the last chunk"
    assert sum("already done" in m for m in first["again_lines"]) == 2
    assert second["lines"] == [] and second["again_lines"] == []


def test_a_sobol_study_sharded_over_two_processes_equals_the_single_process_one(two_processes):
    want = two_processes["study"]["metrics"]
    for w in two_processes["workers"]:
        got = w["study"]
        assert set(got) == set(want)
        for name, m in want.items():
            for kind in ("first", "total"):
                np.testing.assert_allclose(got[name][kind], m[kind], rtol=0, atol=1e-8, err_msg=f"{name} {kind}")
    # the estimates say something: W_f is driven by the input speed (kinetic energy ∝ ω²)
    s = two_processes["study"]["metrics"]["friction_work_J"]["total"]
    assert s[0] == max(s)


def test_the_robust_monte_carlo_sharded_over_two_processes_equals_the_single_process_one(two_processes):
    want = two_processes["monte_carlo"]
    for w in two_processes["workers"]:
        assert set(w["monte_carlo"]) == set(want) == {"linear", "sigmoid"}
        for name in want:
            _assert_equal_metrics(w["monte_carlo"][name], want[name])
    # five different clutches, and the two profiles tell apart (the runs are not copies of one sample)
    for name in want:
        assert len(set(want[name]["friction_work_J"])) == 5
    assert want["linear"]["friction_work_J"] != want["sigmoid"]["friction_work_J"]


SWEEP_ARGS = ["sweep", "--strategy", "linear", "--speed-rpm", "2000:6000:1000", "--t-end", "1.3", "--n-radial", "11", "--n-axial", "5", "--chunk", "4"]


def _read_csv(path):
    import csv

    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_a_two_process_sweep_from_the_command_line_writes_the_one_process_csv(tmp_path):
    """``clutchjax sweep --coordinator ... --num-processes 2 --process-id I`` run as two
    processes: process 0 alone writes ``--out`` and prints the table, and its sweep.csv holds
    the numbers of the one-process command (the timing columns aside), to the tolerance of
    the module docstring."""
    env = {k: v for k, v in os.environ.items() if k not in ("XLA_FLAGS", "JAX_NUM_CPU_DEVICES")}
    env["JAX_PLATFORMS"] = "cpu"
    port = _free_port()
    procs = []
    for i in range(2):
        argv = [sys.executable, "-m", "clutchjax", *SWEEP_ARGS, "--out", str(tmp_path / "two"), "--no-cache"]
        argv += ["--coordinator", f"localhost:{port}", "--num-processes", "2", "--process-id", str(i)]
        with open(tmp_path / f"log-{i}.txt", "w") as log, open(tmp_path / f"out-{i}.txt", "w") as out:
            procs.append(subprocess.Popen(argv, env=env, stdout=out, stderr=log))
    one = subprocess.run([sys.executable, "-m", "clutchjax", *SWEEP_ARGS, "--out", str(tmp_path / "one")], env=env, capture_output=True, text=True, timeout=600)
    assert one.returncode == 0, one.stderr
    _wait(procs, tmp_path)
    two, single = _read_csv(tmp_path / "two" / "sweep.csv"), _read_csv(tmp_path / "one" / "sweep.csv")
    assert len(single) == 5 and len(two) == 5 and list(two[0]) == list(single[0])
    timing = {"compile_time_s", "run_time_s"}
    for a, b in zip(two, single):
        for key in set(b) - timing:
            try:
                want = float(b[key])
            except ValueError:
                assert a[key] == b[key], key
                continue
            assert float(a[key]) == pytest.approx(want, rel=1e-10, abs=0), key
    # process 0 printed the table; process 1 printed nothing and kept no folder of its own there
    assert (tmp_path / "out-0.txt").read_text().startswith("clutchjax sweep: strategy linear, 5 speeds")
    assert (tmp_path / "out-1.txt").read_text() == ""
    assert sorted(p.name for p in tmp_path.iterdir() if p.is_dir()) == ["one", "two"]
    assert "chunk" not in (tmp_path / "log-1.txt").read_text()
