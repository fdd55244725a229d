"""Benchmark: simulations per second against batch size, driveline only and coupled (thermal
grid 41 × 9, stated), on this CPU; 1 against 2 CPU devices (a subprocess with
XLA_FLAGS=--xla_force_host_platform_device_count=2); and the batched call against a Python
loop of single runs in the same process; and the balanced chunks of a sweep that does not
fill them (3 and 20 speeds at the command line's default ``--chunk 16``, driveline, 41 × 9 and
20 speeds on the paper's 401 × 61 grid for 0.15 s: the chunk layout, the padded runs, and the
time of the compiled calls, median of 2-3 after a first).

    python benchmarks/batch_speed.py               # writes benchmarks/results/batch_speed.json
    python benchmarks/batch_speed.py padding       # the sweep part alone (batch_speed_padding.json)
    python benchmarks/batch_speed.py padding TREE  # the same through another source tree, e.g. a
                                                   # checkout before the chunks were balanced
                                                   # (batch_speed_padding_other_tree.json)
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
OTHER_TREE = sys.argv[2] if len(sys.argv) == 3 and sys.argv[1] == "padding" else None
if OTHER_TREE:
    sys.path.insert(0, str(Path(OTHER_TREE).resolve()))

from _common import write_result  # noqa: E402

import clutchjax as cj  # noqa: E402
from clutchjax.io.batch import run_batch, set_leaf  # noqa: E402

CONFIGS = {
    "driveline": cj.SimConfig(thermal=False, t_end_s=1.5, save_dt_s=1e-2),
    "coupled_41x9": cj.SimConfig(t_end_s=1.5, n_radial=41, n_axial=9, save_dt_s=1e-2, snapshot_times_s=()),
}
# the sweeps of padding(): (config, speed counts, timed repeats after a first)
PADDING_CASES = {
    "driveline": (CONFIGS["driveline"], (3, 20), 3),
    "coupled_41x9": (CONFIGS["coupled_41x9"], (3, 20), 3),
    "coupled_401x61_0.15s": (cj.SimConfig(t_end_s=0.15, save_dt_s=1e-2, snapshot_times_s=()), (20,), 2),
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


def _layout(res, chunk_size, n):
    """(chunks, chunk length, padding) of a result; computed as the tree before balanced chunks did when the result does not say."""
    if hasattr(res, "chunks"):
        return res.chunks, res.chunk_length, res.padding
    length = min(chunk_size, n)  # one device: the requested size capped at the batch, the last chunk padded up to it
    chunks = -(-n // length)
    return chunks, length, chunks * length - n


def padding(chunk_size=16):
    """The layout and run time of the sweeps of :data:`PADDING_CASES` at ``chunk_size`` (median after a first call)."""
    out = {}
    for name, (cfg, counts, repeats) in PADDING_CASES.items():
        for n in counts:
            speeds = {"engine.speed_rpm": np.linspace(1500.0, 6000.0, n)}
            times = []
            for _ in range(repeats + 1):
                res = run_batch(cj.default_params(), "linear", cfg, speeds, chunk_size=chunk_size)
                times.append(res.run_time_s)
            chunks, length, pad = _layout(res, chunk_size, n)
            row = {
                "chunks": chunks,
                "chunk_length": length,
                "padding": pad,
                "runs_computed": chunks * length,
                "run_s": times[1:],
                "median_run_s": float(np.median(times[1:])),
                "compile_s": res.compile_time_s,
            }
            out[f"{name}_{n}_speeds_chunk_{chunk_size}"] = row
            print(
                f"{name}: {n} speeds at chunk {chunk_size}: {chunks} x {length} ({pad} padded), "
                f"{row['median_run_s']:.3f} s (median of {repeats}; compile {res.compile_time_s:.1f} s)",
                flush=True,
            )
    return out


def main():
    if sys.argv[1:2] == ["padding"]:
        assert OTHER_TREE is None or Path(cj.__file__).resolve().is_relative_to(Path(OTHER_TREE).resolve()), cj.__file__
        configs = {k: repr(v[0]) for k, v in PADDING_CASES.items()}
        data = {"tree": str(Path(cj.__file__).resolve().parent.parent), "configs": configs, "sweeps": padding()}
        print(f"wrote {write_result('batch_speed_padding' + ('_other_tree' if OTHER_TREE else ''), data)}")
        return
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
    out["sweep_padding"] = padding()
    env = {**os.environ, "XLA_FLAGS": "--xla_force_host_platform_device_count=2", "JAX_PLATFORMS": "cpu"}
    proc = subprocess.run([sys.executable, "-c", TWO.format(here=str(Path(__file__).resolve().parent))], capture_output=True, text=True, env=env, check=True)
    out["devices"] = json.loads(proc.stdout.strip().splitlines()[-1])
    for name, d in out["devices"].items():
        print(f"{name}: batch 32 on 1 CPU device {d['1_device']:.1f}/s, on 2 CPU devices {d['2_devices']:.1f}/s (2 cores)")
    print(f"wrote {write_result('batch_speed', out)}")


if __name__ == "__main__":
    main()
