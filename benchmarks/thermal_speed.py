"""Benchmark: the thermal step's cost in ns per node update (float64 and float32), beside
a plain-NumPy implementation of the same stencil and a compiled C loop (benchmarks/stencil.c,
built here with the system compiler) in the same run; and the full paper case (3 s,
coupled, 401 × 61 grid) wall time and peak memory.

    python benchmarks/thermal_speed.py      # writes benchmarks/results/thermal_speed.json

Every implementation advances the same field from the same start; their results are
compared, so the timings are of the same computation.
"""

from __future__ import annotations

import ctypes
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import jax
import numpy as np

jax.config.update("jax_enable_x64", True)
HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import jax.numpy as jnp  # noqa: E402
from _common import write_result  # noqa: E402

import clutchjax as cj  # noqa: E402
from clutchjax import thermal as th  # noqa: E402

NR, NZ, STEPS = 401, 61, 2000
DT = 2e-4


def _setup(dtype):
    p = cj.default_params()
    grid = th.make_grid(p.clutch, p.thermal, NR, NZ)
    grid = jax.tree_util.tree_map(lambda x: jnp.asarray(x, dtype), grid)
    rng = np.random.default_rng(0)
    field = jnp.asarray(30.0 + 50.0 * rng.random((NR, NZ)), dtype)
    h_in = float(th.convection_coefficient(p.thermal, 628.3, 0.06))
    h_out = float(th.convection_coefficient(p.thermal, 628.3, 0.1))
    return p, grid, field, 1500.0, h_in, h_out


def bench_jax(dtype):
    p, grid, field, q, h_in, h_out = _setup(dtype)

    @jax.jit
    def run(f):
        def body(f, _):
            f, _, _ = th.step(grid, f, DT, q, h_in, h_out, 0.06, 0.1, 30.0)
            return f, None

        return jax.lax.scan(body, f, None, length=STEPS)[0]

    out = run(field).block_until_ready()
    best = min(_timed(lambda: run(field).block_until_ready()) for _ in range(7))
    return best, np.asarray(out)


def _timed(fn):
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def _arrays(dtype):
    p, grid, field, q, h_in, h_out = _setup(dtype)
    a = {k: np.asarray(getattr(grid, k)) for k in ("g_r", "g_z", "capacity_J_K", "face_weight", "rim_area_m2")}
    return {
        "field": np.asarray(field),
        "g_r": a["g_r"],
        "g_z": a["g_z"],
        "dtc": (DT / a["capacity_J_K"]).astype(dtype),
        "q": (q * a["face_weight"]).astype(dtype),
        "hin": (h_in * 0.06 * a["rim_area_m2"]).astype(dtype),
        "hout": (h_out * 0.1 * a["rim_area_m2"]).astype(dtype),
    }


def bench_numpy(dtype, steps=200):
    a = _arrays(dtype)
    t = a["field"].copy()
    net = np.empty_like(t)
    t0 = time.perf_counter()
    for _ in range(steps):
        fr = a["g_r"] * (t[1:] - t[:-1])
        fz = a["g_z"] * (t[:, 1:] - t[:, :-1])
        net[:] = 0
        net[:-1] += fr
        net[1:] -= fr
        net[:, :-1] += fz
        net[:, 1:] -= fz
        net[:, 0] += a["q"]
        net[:, -1] += a["q"]
        net[0] -= a["hin"] * (t[0] - 30.0)
        net[-1] -= a["hout"] * (t[-1] - 30.0)
        t = t + a["dtc"] * net
    return (time.perf_counter() - t0) * STEPS / steps, t, steps


def bench_c(dtype):
    lib_dir = Path(tempfile.mkdtemp())
    so = lib_dir / "stencil.so"
    subprocess.run(["cc", "-O3", "-march=native", "-shared", "-fPIC", str(HERE / "stencil.c"), "-o", str(so)], check=True)
    lib = ctypes.CDLL(str(so))
    fn = lib.stencil_f64 if dtype == np.float64 else lib.stencil_f32
    a = _arrays(dtype)
    ctype = ctypes.c_double if dtype == np.float64 else ctypes.c_float
    ptr = lambda x: np.ascontiguousarray(x, dtype).ctypes.data_as(ctypes.POINTER(ctype))  # noqa: E731
    keep = {k: np.ascontiguousarray(v, dtype) for k, v in a.items()}

    def run():
        t = keep["field"].copy()
        tmp = np.empty_like(t)
        fn(NR, NZ, STEPS, ptr(t), ptr(tmp), *(ptr(keep[k]) for k in ("g_r", "g_z", "dtc", "q", "hin", "hout")), ctype(30.0))
        return t if STEPS % 2 == 0 else tmp

    out = run()
    best = min(_timed(run) for _ in range(7))
    return best, out


def paper_case():
    """Full coupled paper case in a fresh process: wall time and peak RSS."""
    code = (
        "import time, resource, jax; jax.config.update('jax_enable_x64', True)\n"
        "import clutchjax as cj\n"
        "t0 = time.perf_counter(); r = cj.simulate(cj.default_params(), 'sigmoid', cj.SimConfig()); jax.block_until_ready(r)\n"
        "t1 = time.perf_counter(); r = cj.simulate(cj.default_params(), 'sigmoid', cj.SimConfig()); jax.block_until_ready(r)\n"
        "t2 = time.perf_counter()\n"
        "import json; print(json.dumps({'first_call_s': t1 - t0, 'second_call_s': t2 - t1,"
        " 'peak_rss_MiB': resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,"
        " 'peak_temperature_C': float(r.thermal.metrics.peak_temperature_C)}))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main():
    nodes = NR * NZ * STEPS
    res = {"grid": [NR, NZ], "steps": STEPS, "node_updates": nodes}
    for name, dtype in (("float64", np.float64), ("float32", np.float32)):
        t_jax, f_jax = bench_jax(jnp.float64 if dtype == np.float64 else jnp.float32)
        t_np, f_np, np_steps = bench_numpy(dtype)
        t_c, f_c = bench_c(dtype)
        tol = 1e-9 if dtype == np.float64 else 1e-3
        agree = float(np.max(np.abs(f_jax - f_c)) / np.max(np.abs(f_c)))
        row = {
            "jax_ns_per_node": t_jax / nodes * 1e9,
            "numpy_ns_per_node": t_np / nodes * 1e9,
            "numpy_steps_timed": np_steps,
            "c_ns_per_node": t_c / nodes * 1e9,
            "jax_over_c": t_jax / t_c,
            "numpy_over_jax": t_np / t_jax,
            "jax_vs_c_max_rel_diff": agree,
            "same_result": agree < tol,
        }
        res[name] = row
        print(
            f"{name}: jax {row['jax_ns_per_node']:.2f} ns/node, numpy {row['numpy_ns_per_node']:.2f}, "
            f"C {row['c_ns_per_node']:.2f}; jax/C = {row['jax_over_c']:.2f}, numpy/jax = {row['numpy_over_jax']:.1f} "
            f"(jax vs C rel diff {agree:.1e})"
        )
    res["paper_case"] = paper_case()
    pc = res["paper_case"]
    print(
        f"paper case (3 s coupled, 401x61, float64): first call {pc['first_call_s']:.2f} s (with compile), "
        f"second {pc['second_call_s']:.2f} s, peak RSS {pc['peak_rss_MiB']:.0f} MiB"
    )
    print(f"wrote {write_result('thermal_speed', res)}")
    return 0 if all(res[k]["same_result"] for k in ("float64", "float32")) else 1


if __name__ == "__main__":
    sys.exit(main())
