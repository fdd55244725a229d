"""Benchmark for a GPU machine: the coupled paper case and a batched coupled sweep, timed
after compilation, in float64 and float32, on the first accelerator JAX sees.

    python benchmarks/gpu_speed.py                 # refuses to run without a GPU
    python benchmarks/gpu_speed.py --allow-cpu --quick   # a smoke run of the script itself

Writes ``benchmarks/results/gpu_speed.json`` (``gpu_speed_cpu.json`` with ``--allow-cpu``):
per dtype the paper case's first call (with compilation) and best-of-3 later calls, its ns per
thermal node update, the peak temperature and W_f (to compare with the CPU's float64 numbers),
and the sweep's samples per second after compilation. The tests never need a GPU; this
script is run by hand (or through the project's device tool) when one is lent.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import jax
import numpy as np

jax.config.update("jax_enable_x64", True)
sys.path.insert(0, str(Path(__file__).resolve().parent))

import jax.numpy as jnp  # noqa: E402
from _common import write_result  # noqa: E402

import clutchjax as cj  # noqa: E402


def _best(fn, repeats=3):
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fn())
        times.append(time.perf_counter() - t0)
    return min(times)


def paper_case(dtype, config):
    params = jax.tree_util.tree_map(lambda x: jnp.asarray(x, dtype), cj.default_params())
    plan = cj.thermal_plan(cj.default_params(), config)
    run = jax.jit(lambda p: cj.rollout(p, cj.Sigmoid(), config, plan))
    t0 = time.perf_counter()
    res = jax.block_until_ready(run(params))
    first = time.perf_counter() - t0
    best = _best(lambda: run(params))
    steps = config.n_steps // plan.every * plan.substeps
    nodes = steps * config.n_radial * config.n_axial
    return {
        "first_call_s": first,
        "best_call_s": best,
        "thermal_node_updates": nodes,
        "ns_per_node_update": best / nodes * 1e9,
        "peak_temperature_C": float(res.thermal.metrics.peak_temperature_C),
        "friction_work_J": float(res.metrics.friction_work_J),
    }


def sweep(dtype, config, n):
    params = jax.tree_util.tree_map(lambda x: jnp.asarray(x, dtype), cj.default_params())
    speeds = {"engine.speed_rpm": np.linspace(1500.0, 6000.0, n)}
    first = cj.run_batch(params, "linear", config, speeds, chunk_size=n)
    again = cj.run_batch(params, "linear", config, speeds, chunk_size=n)
    return {"samples": n, "compile_s": first.compile_time_s, "run_s": again.run_time_s, "samples_per_s": n / again.run_time_s}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--allow-cpu", action="store_true", help="run on the CPU too (a check of the script, not a GPU number)")
    ap.add_argument("--quick", action="store_true", help="a 0.3 s case on a 41 x 9 grid and 8 speeds (for the smoke run)")
    a = ap.parse_args(argv)
    device = jax.devices()[0]
    if device.platform == "cpu" and not a.allow_cpu:
        print("gpu_speed.py: error: no GPU visible to JAX (jax.devices() is CPU only); --allow-cpu runs it anyway", file=sys.stderr)
        return 2
    if a.quick:
        config = cj.SimConfig(t_end_s=0.3, n_radial=41, n_axial=9, snapshot_times_s=())
        sweep_config, n = config, 8
    else:
        config = cj.SimConfig(snapshot_times_s=())
        sweep_config, n = cj.SimConfig(t_end_s=1.5, snapshot_times_s=()), 64
    out = {"device": str(device), "device_kind": getattr(device, "device_kind", ""), "config": repr(config), "sweep_config": repr(sweep_config)}
    for name, dtype in (("float64", jnp.float64), ("float32", jnp.float32)):
        out[name] = {"paper_case": paper_case(dtype, config), "sweep": sweep(dtype, sweep_config, n)}
        pc, sw = out[name]["paper_case"], out[name]["sweep"]
        print(
            f"{name}: paper case {pc['best_call_s']:.3f} s ({pc['ns_per_node_update']:.3f} ns/node, first call {pc['first_call_s']:.1f} s), "
            f"T_peak {pc['peak_temperature_C']:.4f} C; sweep of {n}: {sw['samples_per_s']:.1f} samples/s",
            flush=True,
        )
    print(f"wrote {write_result('gpu_speed' if device.platform != 'cpu' else 'gpu_speed_cpu', out)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
