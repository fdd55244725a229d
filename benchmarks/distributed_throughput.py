"""Benchmark: throughput of a batched coupled sweep, 1 process against 2 processes joined by
``jax.distributed.initialize`` (coordinator on localhost, gloo CPU collectives), on this
machine's CPU cores.

The sweeps (input speeds 1500-6000 r/min, linear loading, coupled model, run by
:func:`clutchjax.run_batch`, one compilation and several timed calls each):

- ``paper_grid``: the paper's 401 × 61 thermal grid, ``t_end_s`` reduced to 0.15 s (the start
  of the slipping phase, where the field is heated; about half a second of computing per run
  here), 32 speeds in 4 chunks of 8;
- ``grid_41x9``: the 41 × 9 grid of ``batch_speed.py``, the full 1.5 s engagement, 2048
  speeds in 4 chunks of 512 (a run costs about a millisecond: the chunks must be large for the
  calls to be timed).

Throughput is samples per second of the compiled calls after compilation
(``BatchResult.run_time_s``; with 2 processes the slower process's, since the sweep is done
when both are), so the one-off compilation and the per-sample checks are left out; both are
reported too, and each call's time (from the progress lines). Pinning, with
``os.sched_setaffinity`` before JAX starts (XLA sizes its thread pools from the affinity mask):

- ``1_process``: cores {0, 1}, one CPU device, as JAX runs by default (the fair baseline);
- ``2_processes``: process 0 on core {0}, process 1 on core {1}, one CPU device each;
- ``1_process_2_devices`` (context): cores {0, 1} with
  ``XLA_FLAGS=--xla_force_host_platform_device_count=2``, the in-process alternative;
- ``1_process_1_core`` (context): core {0}, what each of the 2 processes has, so that
  ``2_processes / 1_process_1_core`` is the scale-out's own efficiency, and
  ``1_process / 1_process_1_core`` how far one process already uses the second core (XLA's CPU
  runtime runs large operations, such as the paper grid's field updates, on several threads).

The modes alternate for ``--repeats`` rounds (default 2) so that the machine's load drifts
over all of them alike; the load average before and after each is recorded. Every mode's
metrics are checked to equal the first's (rtol 1e-10).

    python benchmarks/distributed_throughput.py   # writes benchmarks/results/distributed_throughput.json
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
MODES = {
    "1_process": {"processes": 1, "cores": [[0, 1]], "devices": 1},
    "2_processes": {"processes": 2, "cores": [[0], [1]], "devices": 1},
    "1_process_2_devices": {"processes": 1, "cores": [[0, 1]], "devices": 2},
    "1_process_1_core": {"processes": 1, "cores": [[0]], "devices": 1},
}
WORKLOADS = {
    "paper_grid": {"n_radial": 401, "n_axial": 61, "t_end_s": 0.15, "n": 32, "chunk": 8},
    "grid_41x9": {"n_radial": 41, "n_axial": 9, "t_end_s": 1.5, "n": 2048, "chunk": 512},
}


def worker(args):
    """One process of a mode: pin, start JAX (distributed with 2 processes), run the sweep, print JSON."""
    os.sched_setaffinity(0, set(args.cores))
    import jax

    jax.config.update("jax_enable_x64", True)
    if args.processes > 1:
        jax.config.update("jax_cpu_collectives_implementation", "gloo")
        jax.distributed.initialize(coordinator_address=f"localhost:{args.port}", num_processes=args.processes, process_id=args.pid)
    import clutchjax as cj

    w = WORKLOADS[args.workload]
    config = cj.SimConfig(t_end_s=w["t_end_s"], n_radial=w["n_radial"], n_axial=w["n_axial"], save_dt_s=1e-2, snapshot_times_s=())
    speeds = {"engine.speed_rpm": np.linspace(1500.0, 6000.0, w["n"])}
    lines = []
    t0 = time.perf_counter()
    res = cj.run_batch(cj.default_params(), "linear", config, speeds, w["chunk"], progress=lines.append)
    wall = time.perf_counter() - t0
    out = {
        "pid": jax.process_index(),
        "cores": sorted(os.sched_getaffinity(0)),
        "devices": [str(d) for d in jax.devices()],
        "run_s": res.run_time_s,
        "compile_s": res.compile_time_s,
        "wall_s": wall,
        "layout": [res.chunks, res.chunk_length, res.padding],
        "lines": lines,
        "friction_work_J": res.metrics["friction_work_J"].tolist(),
        "peak_temperature_C": res.metrics["peak_temperature_C"].tolist(),
        "config": repr(config),
    }
    print("RESULT " + json.dumps(out), flush=True)
    if args.processes > 1:
        jax.distributed.shutdown()


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("localhost", 0))
        return s.getsockname()[1]


def run_mode(name, workload) -> dict:
    """Start the processes of one mode on one workload; their results and the throughput."""
    mode = MODES[name]
    env = {k: v for k, v in os.environ.items() if k not in ("XLA_FLAGS", "JAX_NUM_CPU_DEVICES")}
    env["JAX_PLATFORMS"] = "cpu"
    if mode["devices"] > 1:
        env["XLA_FLAGS"] = f"--xla_force_host_platform_device_count={mode['devices']}"
    port = str(_free_port())
    load_before = os.getloadavg()
    procs, logs = [], []
    for pid, cores in enumerate(mode["cores"]):
        cmd = [sys.executable, __file__, "--worker", "--workload", workload, "--pid", str(pid), "--port", port, "--processes", str(mode["processes"])]
        # to files, not pipes: a process blocked on a full pipe would stall the other at its barrier
        logs.append((tempfile.TemporaryFile("w+"), tempfile.TemporaryFile("w+")))
        procs.append(subprocess.Popen([*cmd, "--cores", *map(str, cores)], env=env, stdout=logs[-1][0], stderr=logs[-1][1], text=True))
    results = []
    try:
        for p, (out, err) in zip(procs, logs):
            p.wait(timeout=1800)
            out.seek(0)
            err.seek(0)
            if p.returncode != 0:
                raise RuntimeError(f"{name}: a process exited with {p.returncode}:\n{err.read()[-3000:]}")
            results.append(json.loads(next(line[7:] for line in out.read().splitlines() if line.startswith("RESULT "))))
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.wait()
        for out, err in logs:
            out.close()
            err.close()
    run_s = max(r["run_s"] for r in results)
    n = len(results[0]["friction_work_J"])
    return {
        "samples_per_s": n / run_s,
        "run_s": run_s,
        "call_times_s_process_0": [float(m.rsplit(" in ", 1)[1].split()[0]) for m in results[0]["lines"] if m.startswith("chunk ")],
        "compile_s": max(r["compile_s"] for r in results),
        "wall_s_incl_compile_and_checks": max(r["wall_s"] for r in results),
        "load_average_1min_before_after": [load_before[0], os.getloadavg()[0]],
        "processes": results,
    }


def summarise(rounds: dict) -> dict:
    """Median throughput per mode and the ratios between modes."""
    med = {name: float(np.median([r["samples_per_s"] for r in rs])) for name, rs in rounds.items()}
    out = {name: {"samples_per_s": [r["samples_per_s"] for r in rs], "median_samples_per_s": med[name]} for name, rs in rounds.items()}
    pairs = {
        "2_processes_over_1_process": ("2_processes", "1_process"),
        "1_process_2_devices_over_1_process": ("1_process_2_devices", "1_process"),
        "2_processes_over_1_process_1_core": ("2_processes", "1_process_1_core"),
        "1_process_over_1_process_1_core": ("1_process", "1_process_1_core"),
    }
    out["ratios_of_medians"] = {k: med[a] / med[b] for k, (a, b) in pairs.items() if a in med and b in med}
    if "2_processes" in rounds and "1_process" in rounds:
        out["2_processes_over_1_process_per_round"] = [b["samples_per_s"] / a["samples_per_s"] for a, b in zip(rounds["1_process"], rounds["2_processes"])]
    out["target_2_processes_over_1_process"] = 1.7
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--worker", action="store_true")
    ap.add_argument("--workload", default="paper_grid", choices=list(WORKLOADS))
    ap.add_argument("--pid", type=int, default=0)
    ap.add_argument("--port", default="0")
    ap.add_argument("--processes", type=int, default=1)
    ap.add_argument("--cores", type=int, nargs="+", default=[0, 1])
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--modes", nargs="+", default=list(MODES), choices=list(MODES))
    ap.add_argument("--workloads", nargs="+", default=list(WORKLOADS), choices=list(WORKLOADS))
    args = ap.parse_args()
    if args.worker:
        return worker(args)
    if os.cpu_count() < 2:
        sys.exit("needs at least 2 CPU cores")

    sys.path.insert(0, str(HERE))
    from _common import write_result

    results = {}
    for workload in args.workloads:
        rounds = {name: [] for name in args.modes}
        for r in range(args.repeats):
            for name in args.modes:
                res = run_mode(name, workload)
                rounds[name].append(res)
                load = res["load_average_1min_before_after"]
                print(
                    f"{workload}, round {r + 1}: {name:>20}: {res['samples_per_s']:7.2f} samples/s "
                    f"(calls {', '.join(f'{t:.2f}' for t in res['call_times_s_process_0'])} s after a {res['compile_s']:.1f} s compile; "
                    f"load {load[0]:.2f} -> {load[1]:.2f})",
                    flush=True,
                )
        first = rounds[args.modes[0]][0]["processes"][0]
        for name, rs in rounds.items():  # the same numbers however the sweep was split
            for res in rs:
                for p in res["processes"]:
                    for k in ("friction_work_J", "peak_temperature_C"):
                        np.testing.assert_allclose(p[k], first[k], rtol=1e-10, atol=0, err_msg=f"{workload} {name} {k}")
        summary = summarise(rounds)
        for k, v in summary["ratios_of_medians"].items():
            print(f"{workload}: {k}: {v:.2f}")
        w = WORKLOADS[workload]
        sweep = f"{w['n']} speeds 1500-6000 r/min, linear, coupled on {w['n_radial']} x {w['n_axial']}, t_end_s = {w['t_end_s']}, chunk_size = {w['chunk']}"
        results[workload] = {"sweep": sweep, "config": first["config"], "summary": summary, "rounds": rounds}
    setup = {
        "pinning": {name: MODES[name] for name in args.modes},
        "throughput": "n / run_time_s of the compiled calls after compilation; with 2 processes the slower process's",
    }
    print(f"wrote {write_result('distributed_throughput', {'setup': setup, 'workloads': results})}")


if __name__ == "__main__":
    main()
