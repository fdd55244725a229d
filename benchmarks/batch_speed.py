"""Benchmark: simulations per second against batch size, driveline only and coupled (thermal
grid 41 × 9, stated), on this CPU; 1 against 2 CPU devices (a subprocess with
XLA_FLAGS=--xla_force_host_platform_device_count=2); and the batched call against a Python
loop of single runs in the same process.

    python benchmarks/batch_speed.py      # writes benchmarks/results/batch_speed.json
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import jax
import numpy as np

jax.config.update("jax_enable_x64", True)
sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import write_result  # noqa: E402

import clutchjax as cj  # noqa: E402
from clutchjax.batch import run_batch, set_leaf  # noqa: E402

CONFIGS = {
    "driveline": cj.SimConfig(thermal=False, t_end_s=1.5, save_dt_s=1e-2),
    "coupled_41x9": cj.SimConfig(t_end_s=1.5, n_radial=41, n_axial=9, save_dt_s=1e-2, snapshot_times_s=()),
}


def throughput(config, batch, devices=None):
    speeds = {"engine.speed_rpm": np.linspace(3000.0, 6000.0, batch)}
    res = run_batch(cj.default_params(), "linear", config, speeds, chunk_size=batch, devices=devices)
    res = run_batch(cj.default_params(), "linear", config, speeds, chunk_size=batch, devices=devices)  # compiled again; time the run only
    return batch / res.run_time_s, res


def loop(config, n):
    params = cj.default_params()
    plan = cj.thermal_plan(params, config)
    runs = [set_leaf(params, cj.Linear(), "engine.speed_rpm", s)[0] for s in np.linspace(3000.0, 6000.0, n)]
    jax.block_until_ready(cj.rollout(runs[0], cj.Linear(), config, plan))
    t0 = time.perf_counter()
    for p in runs:
        jax.block_until_ready(cj.rollout(p, cj.Linear(), config, plan))
    return n / (time.perf_counter() - t0)


TWO = """
import json, sys, jax
jax.config.update("jax_enable_x64", True)
sys.path.insert(0, {here!r})
from batch_speed import CONFIGS, throughput
out = {{}}
for name, cfg in CONFIGS.items():
    out[name] = {{"1_device": throughput(cfg, 32, jax.devices()[:1])[0], "2_devices": throughput(cfg, 32)[0]}}
print(json.dumps(out))
"""


def main():
    out = {"configs": {k: repr(v) for k, v in CONFIGS.items()}, "per_batch_size": {}, "loop": {}}
    for name, cfg in CONFIGS.items():
        out["per_batch_size"][name] = {}
        for batch in (1, 4, 16, 64):
            sps, _ = throughput(cfg, batch)
            out["per_batch_size"][name][batch] = sps
            print(f"{name}: batch {batch:3d}: {sps:8.1f} simulations/s")
        out["loop"][name] = loop(cfg, 16)
        out["batched_over_loop_at_64"] = out.get("batched_over_loop_at_64", {}) | {name: out["per_batch_size"][name][64] / out["loop"][name]}
        print(f"{name}: python loop of single runs: {out['loop'][name]:.1f} simulations/s; batched (64) / loop = {out['batched_over_loop_at_64'][name]:.1f}")
    env = {**os.environ, "XLA_FLAGS": "--xla_force_host_platform_device_count=2", "JAX_PLATFORMS": "cpu"}
    proc = subprocess.run([sys.executable, "-c", TWO.format(here=str(Path(__file__).resolve().parent))], capture_output=True, text=True, env=env, check=True)
    out["devices"] = json.loads(proc.stdout.strip().splitlines()[-1])
    for name, d in out["devices"].items():
        print(f"{name}: batch 32 on 1 CPU device {d['1_device']:.1f}/s, on 2 CPU devices {d['2_devices']:.1f}/s (2 cores)")
    print(f"wrote {write_result('batch_speed', out)}")


if __name__ == "__main__":
    main()
