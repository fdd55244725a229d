"""Benchmark: the memory and time estimates of ``clutchjax.sim.limits`` (which bound every size
before work) against what a batched run really takes, in the same run.

Memory: XLA's temporaries of the compiled, vmapped rollout (``compiled.memory_analysis()``),
per sample, against ``limits.run_bytes``. Time: the run time per sample (batch of 4, after
compilation) against ``limits.run_seconds``. The estimates must bound memory from above
(they refuse what might not fit) and be within a small factor of both.

    python benchmarks/limits_estimate.py   # writes benchmarks/results/limits_estimate.json
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import jax
import numpy as np

jax.config.update("jax_enable_x64", True)
sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import write_result  # noqa: E402

import clutchjax as cj  # noqa: E402
from clutchjax.sim import limits  # noqa: E402
from clutchjax.io.batch import set_leaf  # noqa: E402

CONFIGS = {
    "driveline_3s": cj.SimConfig(thermal=False, snapshot_times_s=()),
    "coupled_101x16_3s": cj.SimConfig(n_radial=101, n_axial=16, snapshot_times_s=()),
    "coupled_401x61_3s": cj.SimConfig(snapshot_times_s=()),
}
BATCH = 4


def measure(config):
    params = cj.default_params()
    plan = cj.thermal_plan(params, config)

    def one(s):
        p, _ = set_leaf(params, None, "engine.speed_rpm", s)
        r = cj.rollout(p, cj.strategy("linear"), config, plan)
        out = {"friction_work_J": r.metrics.friction_work_J, "finite": r.metrics.finite}
        if r.thermal is not None:
            out["peak_temperature_C"] = r.thermal.metrics.peak_temperature_C
        return out

    x = np.linspace(5000.0, 6000.0, BATCH)
    compiled = jax.jit(jax.vmap(one)).lower(x).compile()
    temp = compiled.memory_analysis().temp_size_in_bytes / BATCH
    jax.block_until_ready(compiled(x))
    t0 = time.perf_counter()
    jax.block_until_ready(compiled(x))
    seconds = (time.perf_counter() - t0) / BATCH
    est_bytes, est_s = limits.run_bytes(config), limits.run_seconds(config, plan)
    return {
        "measured_bytes_per_sample": temp,
        "estimated_bytes_per_sample": est_bytes,
        "bytes_estimate_over_measured": est_bytes / temp,
        "measured_seconds_per_sample": seconds,
        "estimated_seconds_per_sample": est_s,
        "seconds_estimate_over_measured": est_s / seconds,
        "thermal_node_updates": 0 if plan is None else config.n_steps / plan.every * plan.substeps * config.n_radial * config.n_axial,
    }


def main():
    out = {"batch": BATCH, "configs": {k: repr(v) for k, v in CONFIGS.items()}, "results": {}}
    for name, config in CONFIGS.items():
        r = measure(config)
        out["results"][name] = r
        print(
            f"{name}: memory {r['measured_bytes_per_sample'] / 1e6:.2f} MB measured, {r['estimated_bytes_per_sample'] / 1e6:.2f} MB estimated "
            f"({r['bytes_estimate_over_measured']:.2f}x); time {r['measured_seconds_per_sample']:.3f} s measured, "
            f"{r['estimated_seconds_per_sample']:.3f} s estimated ({r['seconds_estimate_over_measured']:.2f}x)"
        )
    out["memory_bounded_from_above"] = all(r["bytes_estimate_over_measured"] >= 1 for r in out["results"].values())
    print(f"memory estimate bounds the measurement in every case: {out['memory_bounded_from_above']}")
    print(f"wrote {write_result('limits_estimate', out)}")


if __name__ == "__main__":
    main()
