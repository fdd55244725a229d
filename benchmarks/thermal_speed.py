"""Benchmark: the thermal step's cost in ns per node update (float64 and float32), beside a
plain-NumPy implementation of the same stencil and two compiled C loops in the same run, and
the full coupled paper case (3 s, 401 × 61 grid) per node update against the tight C loop.

    python benchmarks/thermal_speed.py      # writes benchmarks/results/thermal_speed.json

The two C baselines (built here with the system compiler, ``cc -O3 -march=native`` and the
same with ``-mprefer-vector-width=512``, never ``-ffast-math``; each is timed in every build
and its best build reported, the per-build times are in the JSON):

- general (benchmarks/stencil.c): per-node coefficient arrays (conductances g_r, g_z and
  dt/capacity), as a code for arbitrary coefficients must read them;
- tight (benchmarks/stencil_tight.c): the practical limit on this structured grid. The
  capacity of node (j, k) is ρc·A_j·h_k, the radial conductance λ·2πr_{j+½}/Δr·h_k and the
  axial one λ·A_j/Δz, so dt·g/capacity is a function of j alone for radial flow and of k alone
  for axial flow (two values: interior and the face half cells), and the face heat and rim
  convection rates are per j and per rim. The loop reads only the field and these short
  vectors. The rates are derived here from make_grid's per-node arrays, and that they do
  separate is checked (``tight_rates_max_rel_spread``).

Every implementation advances the same field from the same start with the same step and
coefficients (the grid's own radii r1, r2), and the C results are compared with the JAX
step's (``*_max_rel_diff``, max |ΔT| / max |T| after the timed steps; agreement required:
1e-12 in float64, 1e-4 in float32), so the timings are of the same computation.

The paper case (``cj.simulate`` with the default ``SimConfig``: 3 s, coupled driveline and
field, float64) is timed in a fresh process: the first call (with compilation) and the best
of 3 further calls. Its thermal step count comes from ``thermal_plan`` and the config
(15 000 steps of 2e-4 s at the default 1e-4 s driveline step), and its time per node update
(the whole run, driveline included, over steps × nodes) is compared with the tight C loop
run for the same steps on the same grid in float64 (best of 15 runs).

Exit status 1 when a C result disagrees with the JAX step or the rates do not separate.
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
from clutchjax.model import thermal as th  # noqa: E402

NR, NZ, STEPS = 401, 61, 2000
DT = 2e-4
AMBIENT_C = 30.0
SPEED_RAD_S = 628.3
REPEATS = 7  # JAX runs (each ~0.1 s)
C_REPEATS = 15  # C runs are short: more of them find the quiet moments of a shared machine
BUILDS = {"O3-native": ["-O3", "-march=native"], "O3-native-512": ["-O3", "-march=native", "-mprefer-vector-width=512"]}
TOL = {"float64": 1e-12, "float32": 1e-4}
_LIBS: dict = {}


def _setup(dtype, nr=NR, nz=NZ):
    p = cj.default_params()
    grid = th.make_grid(p.clutch, p.thermal, nr, nz)
    grid = jax.tree_util.tree_map(lambda x: jnp.asarray(x, dtype), grid)
    rng = np.random.default_rng(0)
    field = jnp.asarray(30.0 + 50.0 * rng.random((nr, nz)), dtype)
    r1, r2 = float(p.clutch.radius_inner_m), float(p.clutch.radius_outer_m)
    h_in = float(th.convection_coefficient(p.thermal, SPEED_RAD_S, r1))
    h_out = float(th.convection_coefficient(p.thermal, SPEED_RAD_S, r2))
    return p, grid, field, 1500.0, h_in, h_out, r1, r2


def _timed(fn):
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def bench_jax(dtype):
    p, grid, field, q, h_in, h_out, r1, r2 = _setup(dtype)

    @jax.jit
    def run(f):
        def body(f, _):
            f, _, _ = th.step(grid, f, DT, q, h_in, h_out, r1, r2, AMBIENT_C)
            return f, None

        return jax.lax.scan(body, f, None, length=STEPS)[0]

    out = run(field).block_until_ready()
    best = min(_timed(lambda: run(field).block_until_ready()) for _ in range(REPEATS))
    return best, np.asarray(out)


def _arrays(dtype):
    """The general loop's per-node coefficients, from the grid (computed in float64, then cast)."""
    p, grid, field, q, h_in, h_out, r1, r2 = _setup(jnp.float64)
    a = {k: np.asarray(getattr(grid, k)) for k in ("g_r", "g_z", "capacity_J_K", "face_weight", "rim_area_m2")}
    return {
        "field": np.asarray(field, dtype),
        "g_r": a["g_r"].astype(dtype),
        "g_z": a["g_z"].astype(dtype),
        "dtc": (DT / a["capacity_J_K"]).astype(dtype),
        "q": (q * a["face_weight"]).astype(dtype),
        "hin": (h_in * r1 * a["rim_area_m2"]).astype(dtype),
        "hout": (h_out * r2 * a["rim_area_m2"]).astype(dtype),
    }


def tight_rates(dt, nr=NR, nz=NZ):
    """The tight loop's rates (float64), each pre-multiplied by ``dt``, from make_grid's
    per-node arrays, and the largest relative spread of each along the axis it must not
    depend on (the separability the loop relies on; round-off when it holds)."""
    p, grid, field, q, h_in, h_out, r1, r2 = _setup(jnp.float64, nr, nz)
    cap, g_r, g_z = (np.asarray(getattr(grid, k)) for k in ("capacity_J_K", "g_r", "g_z"))
    fw, rim = np.asarray(grid.face_weight), np.asarray(grid.rim_area_m2)
    spread = []

    def along(x, axis):  # one value per remaining index, and its relative spread along axis
        ref = np.take(x, x.shape[axis] // 2, axis=axis)
        spread.append(float(np.max(np.abs(x - np.expand_dims(ref, axis)) / np.abs(np.expand_dims(ref, axis)))))
        return ref

    au = np.zeros(nr)
    ad = np.zeros(nr)
    au[:-1] = along(dt * g_r / cap[:-1], 1)  # from j+1 into j
    ad[1:] = along(dt * g_r / cap[1:], 1)  # from j-1 into j
    up_z = along(dt * g_z / cap[:, :-1], 0)  # from k+1 into k, per k
    down_z = along(dt * g_z / cap[:, 1:], 0)  # from k-1 into k, per k
    axial = np.concatenate([up_z[1:], down_z[:-1]])  # interior nodes: one value
    az = float(along(axial[None, :], 1)[0])
    spread.append(float(max(abs(up_z[0] / (2 * az) - 1), abs(down_z[-1] / (2 * az) - 1))))  # half cells: 2·az
    qf0, qf1 = dt * q * fw / cap[:, 0], dt * q * fw / cap[:, -1]
    spread.append(float(np.max(np.abs(qf1 / qf0 - 1))))
    cin = float(along((dt * h_in * r1 * rim / cap[0])[None, :], 1)[0])
    cout = float(along((dt * h_out * r2 * rim / cap[-1])[None, :], 1)[0])
    return {"au": au, "ad": ad, "az": az, "qf": qf0, "cin": cin, "cout": cout}, max(spread)


def _lib(source, build):
    key = (source, build)
    if key not in _LIBS:
        so = Path(tempfile.mkdtemp()) / f"{Path(source).stem}.so"
        subprocess.run(["cc", *BUILDS[build], "-shared", "-fPIC", str(HERE / source), "-o", str(so)], check=True)
        _LIBS[key] = ctypes.CDLL(str(so))
    return _LIBS[key]


def _c_types(dtype):
    ctype = ctypes.c_double if dtype == np.float64 else ctypes.c_float
    return ctype, ctypes.POINTER(ctype)


def _general_runner(dtype, build):
    ctype, ptr_t = _c_types(dtype)
    fn = getattr(_lib("stencil.c", build), "stencil_f64" if dtype == np.float64 else "stencil_f32")
    fn.argtypes = [ctypes.c_int] * 3 + [ptr_t] * 8 + [ctype]
    fn.restype = None
    keep = {k: np.ascontiguousarray(v, dtype) for k, v in _arrays(dtype).items()}

    def run():
        t = keep["field"].copy()
        tmp = np.empty_like(t)
        fn(
            NR,
            NZ,
            STEPS,
            t.ctypes.data_as(ptr_t),
            tmp.ctypes.data_as(ptr_t),
            *(keep[k].ctypes.data_as(ptr_t) for k in ("g_r", "g_z", "dtc", "q", "hin", "hout")),
            AMBIENT_C,
        )
        return t if STEPS % 2 == 0 else tmp

    return run


def _tight_runner(dtype, build, field, steps, dt=DT):
    ctype, ptr_t = _c_types(dtype)
    fn = getattr(_lib("stencil_tight.c", build), "stencil_tight_f64" if dtype == np.float64 else "stencil_tight_f32")
    fn.argtypes = [ctypes.c_int] * 3 + [ptr_t] * 4 + [ctype, ptr_t] + [ctype] * 3
    fn.restype = None
    nr, nz = field.shape
    rates, _ = tight_rates(dt, nr, nz)
    vec = {k: np.ascontiguousarray(rates[k], dtype) for k in ("au", "ad", "qf")}
    start = np.ascontiguousarray(field, dtype)

    def run():
        t = start.copy()
        tmp = np.empty_like(t)
        p = {k: v.ctypes.data_as(ptr_t) for k, v in vec.items()}
        fn(nr, nz, steps, t.ctypes.data_as(ptr_t), tmp.ctypes.data_as(ptr_t), p["au"], p["ad"], rates["az"], p["qf"], rates["cin"], rates["cout"], AMBIENT_C)
        return t if steps % 2 == 0 else tmp

    return run


def bench_c(kind, dtype):
    """Best time per build of the general or tight C loop, and its result (all builds must agree)."""
    times, outs = {}, {}
    for build in BUILDS:
        run = _general_runner(dtype, build) if kind == "general" else _tight_runner(dtype, build, _arrays(dtype)["field"], STEPS)
        outs[build] = run()
        times[build] = min(_timed(run) for _ in range(C_REPEATS))
    return times, outs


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
        net[0] -= a["hin"] * (t[0] - AMBIENT_C)
        net[-1] -= a["hout"] * (t[-1] - AMBIENT_C)
        t = t + a["dtc"] * net
    return (time.perf_counter() - t0) * STEPS / steps, t, steps


def paper_thermal_steps(config):
    """Thermal steps of one ``cj.simulate`` run of ``config`` (as clutchjax.sim.simulate counts them)."""
    plan = th.thermal_plan(cj.default_params(), config)
    n_blocks = config.n_steps // config.save_every
    n_macro = n_blocks * (config.save_every // plan.every) + (config.n_steps - n_blocks * config.save_every) // plan.every
    return n_macro * plan.substeps, plan


def paper_case(calls=3):
    """Full coupled paper case in a fresh process: first call, best of ``calls`` further calls, peak RSS."""
    code = (
        "import time, resource, jax; jax.config.update('jax_enable_x64', True)\n"
        "import clutchjax as cj\n"
        "def call():\n"
        "    t0 = time.perf_counter(); r = cj.simulate(cj.default_params(), 'sigmoid', cj.SimConfig()); jax.block_until_ready(r)\n"
        "    return time.perf_counter() - t0, r\n"
        "first, r = call()\n"
        f"again = [call()[0] for _ in range({calls})]\n"
        "import json; print(json.dumps({'first_call_s': first, 'second_call_s': min(again), 'second_calls_s': again,"
        " 'peak_rss_MiB': resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,"
        " 'peak_temperature_C': float(r.thermal.metrics.peak_temperature_C)}))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def paper_vs_tight(build):
    """The paper case per node update, against the tight C loop for the same steps on its grid."""
    config = cj.SimConfig()
    steps, plan = paper_thermal_steps(config)
    nr, nz = config.n_radial, config.n_axial
    nodes = steps * nr * nz
    pc = paper_case()
    field = np.asarray(_setup(jnp.float64, nr, nz)[2])
    run = _tight_runner(np.float64, build, field, steps, plan.dt_s)
    run()
    t_c = min(_timed(run) for _ in range(C_REPEATS))
    pc.update(
        {
            "grid": [nr, nz],
            "thermal_steps": steps,
            "thermal_dt_s": plan.dt_s,
            "node_updates": nodes,
            "ns_per_node_update": pc["second_call_s"] / nodes * 1e9,
            "tight_c_build": build,
            "tight_c_s": t_c,
            "tight_c_ns_per_node": t_c / nodes * 1e9,
            "over_tight_c": pc["second_call_s"] / t_c,
        }
    )
    return pc


def main():
    nodes = NR * NZ * STEPS
    rates_spread = tight_rates(DT)[1]
    res = {
        "grid": [NR, NZ],
        "steps": STEPS,
        "node_updates": nodes,
        "c_builds": {k: " ".join(v) for k, v in BUILDS.items()},
        "tight_rates_max_rel_spread": rates_spread,
    }
    ok = rates_spread < 1e-12
    for name, dtype in (("float64", np.float64), ("float32", np.float32)):
        t_jax, f_jax = bench_jax(jnp.float64 if dtype == np.float64 else jnp.float32)
        t_np, f_np, np_steps = bench_numpy(dtype)
        row = {"jax_ns_per_node": t_jax / nodes * 1e9, "numpy_ns_per_node": t_np / nodes * 1e9, "numpy_steps_timed": np_steps, "numpy_over_jax": t_np / t_jax}
        scale = np.max(np.abs(f_jax))
        for kind in ("general", "tight"):
            times, outs = bench_c(kind, dtype)
            best = min(times, key=times.get)
            diff = max(float(np.max(np.abs(f_jax - o)) / scale) for o in outs.values())
            row[f"{kind}_c_ns_per_node"] = times[best] / nodes * 1e9
            row[f"{kind}_c_build"] = best
            row[f"{kind}_c_ns_per_node_by_build"] = {b: t / nodes * 1e9 for b, t in times.items()}
            row[f"jax_over_{kind}_c"] = t_jax / times[best]
            row[f"jax_vs_{kind}_c_max_rel_diff"] = diff
            ok &= diff < TOL[name]
        row["general_over_tight_c"] = row["general_c_ns_per_node"] / row["tight_c_ns_per_node"]
        row["same_result"] = row["jax_vs_general_c_max_rel_diff"] < TOL[name] and row["jax_vs_tight_c_max_rel_diff"] < TOL[name]
        res[name] = row
        print(
            f"{name}: ns/node jax {row['jax_ns_per_node']:.2f}, numpy {row['numpy_ns_per_node']:.2f}, "
            f"general C {row['general_c_ns_per_node']:.2f}, tight C {row['tight_c_ns_per_node']:.2f} ({row['tight_c_build']}); "
            f"jax/tight C = {row['jax_over_tight_c']:.2f}, jax/general C = {row['jax_over_general_c']:.2f}, general/tight = {row['general_over_tight_c']:.2f}; "
            f"max rel diff vs jax: general {row['jax_vs_general_c_max_rel_diff']:.1e}, tight {row['jax_vs_tight_c_max_rel_diff']:.1e}"
        )
    res["paper_case"] = pc = paper_vs_tight(res["float64"]["tight_c_build"])
    print(
        f"paper case (3 s coupled, {pc['grid'][0]}x{pc['grid'][1]}, float64, {pc['thermal_steps']} thermal steps): first call {pc['first_call_s']:.2f} s "
        f"(with compile), best further call {pc['second_call_s']:.2f} s = {pc['ns_per_node_update']:.2f} ns per node update; "
        f"tight C for the same node updates {pc['tight_c_s']:.3f} s ({pc['tight_c_ns_per_node']:.2f} ns/node), ratio {pc['over_tight_c']:.1f}; "
        f"peak RSS {pc['peak_rss_MiB']:.0f} MiB"
    )
    print(f"wrote {write_result('thermal_speed', res)}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
