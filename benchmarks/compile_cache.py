"""Benchmark: what the persistent compilation cache saves ``clutchjax simulate --strategy sigmoid
--json`` (the paper's default case: 3 s, thermal grid 401 x 61), each call in a fresh process.

    python benchmarks/compile_cache.py [--repeat N]   # writes benchmarks/results/compile_cache.json

Per repetition, with a fresh temporary cache folder each time: a call without the cache
(``--no-cache``), the first call with it (cold: compiles and stores), the second (warm: loads).
Reported per case: the wall time of the whole process and the ``compile_time_s`` the command
prints (``Simulation.compile``: tracing and lowering to StableHLO, then XLA's compilation or the
cache's load). A second set of fresh processes splits that compile time into
``Simulation.lower`` (tracing + lowering, which no cache saves) and ``Lowered.compile()`` (XLA,
or loading the stored executable), and times ``import clutchjax.cli, jax`` alone, the floor of
every call's wall time. The issue's target: the warm call compiles in under 1 s.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import write_result  # noqa: E402

COMMAND = ["simulate", "--strategy", "sigmoid", "--json"]
TARGET_WARM_COMPILE_S = 1.0

# In a fresh process: the CLI's inputs for COMMAND, then Simulation.lower and .compile timed
# apart (what clutchjax.cli.simulate.run times together as compile_time_s), with or without the cache.
SPLIT = """
import json, sys, time
t0 = time.perf_counter()
from clutchjax import cli
from clutchjax.io.compile_cache import cache_info, enable_compilation_cache
from clutchjax.sim.simulate import Simulation
cli.enable_x64()
folder = sys.argv[1]
if folder:
    assert enable_compilation_cache(folder) is not None
args = cli.build_parser().parse_args(sys.argv[2:])
params, config, profile, start = cli.simulate_inputs(args)
sim = Simulation(params, config)
t1 = time.perf_counter()
lowered = sim.lower(profile, initial_state=start)
t2 = time.perf_counter()
lowered.compile()
t3 = time.perf_counter()
print(json.dumps({"import_and_setup_s": t1 - t0, "lower_s": t2 - t1, "xla_compile_or_load_s": t3 - t2,
                  "entries_after": cache_info(folder)["entries"] if folder else None}))
"""


def _env(cache):
    env = {k: v for k, v in os.environ.items() if k not in ("CLUTCHJAX_CACHE_DIR", "CLUTCHJAX_NO_CACHE", "JAX_COMPILATION_CACHE_DIR")}
    if cache is not None:
        env["CLUTCHJAX_CACHE_DIR"] = str(cache)
    return env


def _entries(folder):
    files = [p for p in Path(folder).iterdir() if p.is_file()]
    return {"entries": sum(p.name.endswith("-cache") for p in files), "size_bytes": sum(p.stat().st_size for p in files)}


def cli_call(cache):
    """One ``clutchjax simulate`` in a fresh process: ``cache`` a folder, or None (``--no-cache``)."""
    argv = [sys.executable, "-m", "clutchjax.cli", *COMMAND, *(() if cache is not None else ("--no-cache",))]
    t0 = time.perf_counter()
    proc = subprocess.run(argv, env=_env(cache), capture_output=True, text=True, timeout=600)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise SystemExit(f"{' '.join(argv)} failed ({proc.returncode}): {proc.stderr[-2000:]}")
    out = json.loads(proc.stdout)
    return {
        "wall_s": wall,
        "compile_time_s": out["compile_time_s"],
        "run_time_s": out["run_time_s"],
        "friction_work_J": out["friction_work_J"],
        "stderr": proc.stderr.strip(),
    }


def split_call(cache):
    argv = [sys.executable, "-c", SPLIT, "" if cache is None else str(cache), *COMMAND]
    proc = subprocess.run(argv, env=_env(cache), capture_output=True, text=True, timeout=600)
    if proc.returncode != 0:
        raise SystemExit(f"the split measurement failed ({proc.returncode}): {proc.stderr[-2000:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1]) | {"stderr": proc.stderr.strip()}


def import_floor():
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-c", "import jax, jax.numpy, clutchjax.cli"], env=_env(None), check=True, timeout=300)
    return time.perf_counter() - t0


def _summary(rows, keys):
    return {k: {"median": statistics.median(r[k] for r in rows), "min": min(r[k] for r in rows), "all": [r[k] for r in rows]} for k in keys}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3, help="repetitions of the three cases (default 3)")
    a = ap.parse_args()
    cases = {"no_cache": [], "cold": [], "warm": []}
    splits = {"no_cache": [], "cold": [], "warm": []}
    stored, floors = [], []
    with tempfile.TemporaryDirectory(prefix="clutchjax-cache-bench-") as tmp:
        for i in range(a.repeat):
            folder = Path(tmp) / f"cli-{i}"
            cases["no_cache"].append(cli_call(None))
            cases["cold"].append(cli_call(folder))
            stored.append(_entries(folder))
            cases["warm"].append(cli_call(folder))
            split_folder = Path(tmp) / f"split-{i}"
            splits["no_cache"].append(split_call(None))
            splits["cold"].append(split_call(split_folder))
            splits["warm"].append(split_call(split_folder))
            floors.append(import_floor())
            print(
                f"[{i + 1}/{a.repeat}] compile_time_s no cache {cases['no_cache'][-1]['compile_time_s']:.2f}, "
                f"cold {cases['cold'][-1]['compile_time_s']:.2f}, warm {cases['warm'][-1]['compile_time_s']:.2f}; "
                f"wall {cases['no_cache'][-1]['wall_s']:.2f} / {cases['cold'][-1]['wall_s']:.2f} / {cases['warm'][-1]['wall_s']:.2f} s",
                file=sys.stderr,
                flush=True,
            )
    works = {r["friction_work_J"] for rows in cases.values() for r in rows}
    warnings = sorted({r["stderr"] for rows in (*cases.values(), *splits.values()) for r in rows if r["stderr"]})
    result = {
        "command": "clutchjax " + " ".join(COMMAND),
        "repeat": a.repeat,
        "cli": {name: _summary(rows, ("wall_s", "compile_time_s", "run_time_s")) for name, rows in cases.items()},
        "split": {name: _summary(rows, ("import_and_setup_s", "lower_s", "xla_compile_or_load_s")) for name, rows in splits.items()},
        "import_jax_and_cli_s": {"median": statistics.median(floors), "all": floors},
        "cache_after_cold_call": stored[0],
        "identical_friction_work": len(works) == 1,
        "stderr_lines": warnings,
        "target_warm_compile_s": TARGET_WARM_COMPILE_S,
    }
    warm = result["cli"]["warm"]["compile_time_s"]["median"]
    result["meets_target"] = warm < TARGET_WARM_COMPILE_S
    path = write_result("compile_cache", result)
    c, s = result["cli"], result["split"]
    print(f"wrote {path}")
    for name in cases:
        print(
            f"  {name:<8} wall {c[name]['wall_s']['median']:6.2f} s  compile_time_s {c[name]['compile_time_s']['median']:5.2f} s "
            f"(lower {s[name]['lower_s']['median']:.2f} + XLA/load {s[name]['xla_compile_or_load_s']['median']:.2f} s)  "
            f"run {c[name]['run_time_s']['median']:.2f} s"
        )
    print(
        f"  import jax + clutchjax.cli {result['import_jax_and_cli_s']['median']:.2f} s; cache after one call: "
        f"{stored[0]['entries']} entries, {stored[0]['size_bytes'] / 2**20:.2f} MiB; warm compile < {TARGET_WARM_COMPILE_S:g} s: {result['meets_target']}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
