"""Benchmark: what the loop unrolling of the simulation's scans costs in compilation, and
gains at run time, before and after the bound of ``simulate._unroll`` (at most 10 driveline
steps per loop iteration, where it was 10 macro steps per iteration of however many
driveline steps each).

    python benchmarks/unroll_compile.py [--timeout S]   # writes benchmarks/results/unroll_compile.json

Cases (each forward and the gradient of W_f/1.4e5 + smooth peak T/130 with respect to the
sigmoid profile's coefficients, reverse mode):

- ``paper``: the paper case at the defaults (401 x 61, one driveline step per macro step: the
  bound changes nothing there, and the numbers say so);
- ``coarse_thermal_step``: 11 x 6, dt 1e-4 s, thermal step 1e-3 s (10 driveline steps per
  macro step), saved every 1e-2 s (10 macro steps per saved block), 0.8 s: the configuration
  of tests/test_properties.py's gradient test, whose vmapped gradient took 170 s to compile;
- ``robust_mc``: the robust Monte Carlo's grid (21 x 61, saved every 1e-2 s, 3 s).

Each (case, variant) runs in a fresh process (no compilation cache, no shared memory), the
"before" variant with the old rule patched in; a compilation that passes ``--timeout`` is
recorded as such. Reported: compile and best-of-3 run times, and W_f and the gradient's norm
(the unrolling changes no result: both variants must agree to round-off).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import write_result  # noqa: E402

CASE = """
import json, sys, time
import jax
jax.config.update("jax_enable_x64", True)
import numpy as np
import clutchjax as cj
import clutchjax.sim.simulate as S
case, variant = sys.argv[1], sys.argv[2]
if variant == "before":  # the rule before the bound: up to 10 iterations, whatever they hold
    S._unroll = lambda n, per=1: max(d for d in range(1, 11) if n % d == 0 and (d < n or n == 1))
configs = {
    "paper": cj.SimConfig(),
    "coarse_thermal_step": cj.SimConfig(dt_s=1e-4, t_end_s=0.8, save_dt_s=1e-2, n_radial=11, n_axial=6, snapshot_times_s=(), thermal_dt_s=1e-3),
    "robust_mc": cj.SimConfig(n_radial=21, n_axial=61, save_dt_s=1e-2, snapshot_times_s=()),
}
sim = cj.Simulation(cj.default_params(), configs[case])
profile = cj.strategy("sigmoid")
out = {}
t0 = time.perf_counter(); run = sim.compile(profile); out["forward_compile_s"] = time.perf_counter() - t0
times = []
for _ in range(3):
    t0 = time.perf_counter(); r = run(profile); jax.block_until_ready(r.metrics.friction_work_J); times.append(time.perf_counter() - t0)
out["forward_s"] = min(times)
out["friction_work_J"] = float(r.metrics.friction_work_J)
def loss(q):
    r = sim(q)
    return r.metrics.friction_work_J / 1.4e5 + r.thermal.metrics.peak_temperature_smooth_C / 130
t0 = time.perf_counter(); grad = jax.jit(jax.grad(loss)).lower(profile).compile(); out["gradient_compile_s"] = time.perf_counter() - t0
times = []
for _ in range(3):
    t0 = time.perf_counter(); g = jax.block_until_ready(grad(profile)); times.append(time.perf_counter() - t0)
out["gradient_s"] = min(times)
out["gradient_norm"] = float(np.sqrt(sum(float(np.sum(np.asarray(x) ** 2)) for x in jax.tree_util.tree_leaves(g))))
print(json.dumps(out))
"""


def one(case, variant, timeout):
    try:
        proc = subprocess.run([sys.executable, "-c", CASE, case, variant], capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return {"timed_out_after_s": timeout}
    if proc.returncode != 0:
        raise SystemExit(f"{case} {variant} failed: {proc.stderr[-2000:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--timeout", type=float, default=300.0, help="seconds per (case, variant) process (default 300)")
    args = ap.parse_args(argv)
    results = {}
    for case in ("paper", "coarse_thermal_step", "robust_mc"):
        results[case] = {}
        for variant in ("before", "after"):
            results[case][variant] = r = one(case, variant, args.timeout)
            print(case, variant, r, flush=True)
        b, a = results[case]["before"], results[case]["after"]
        if "forward_s" in b and "forward_s" in a:
            results[case]["same_result"] = abs(a["friction_work_J"] - b["friction_work_J"]) <= 1e-9 * abs(b["friction_work_J"]) and abs(
                a["gradient_norm"] - b["gradient_norm"]
            ) <= 1e-9 * abs(b["gradient_norm"])
    path = write_result("unroll_compile", {"timeout_s": args.timeout, "cases": results})
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
