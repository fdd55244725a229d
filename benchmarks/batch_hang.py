"""Reproducer of a hang: a batched Sobol' study that varies the outer radius r2 and the disc
thickness together, on the modal solver, never finishes (every thread idle, the main thread
in ``BlockUntilReady``, 0 % CPU), while each alone does. Each case runs in a fresh process
with a time limit; the result says which finished and which hung.

    python benchmarks/batch_hang.py [--timeout 120]   # writes benchmarks/results/batch_hang.json

Seen by hand on 2026-12-25 with JAX 0.10.2 on 2 CPU cores (the worker below, run directly):
r2 and thickness, 32 runs in one chunk, hung on 101 × 16 and 401 × 61 and finished on 41 × 9
(9.2 s) and 401 × 9 (14.5 s) and with the explicit solver on 101 × 16 (6.4 s); r2 alone, 30
runs on 401 × 61, finished in 16.6 s. OPENBLAS_NUM_THREADS=1,
--xla_cpu_multi_thread_eigen=false and --xla_cpu_use_thunk_runtime=false did not help; a
plain vmap of two batched eigh calls does not hang. Why r2 is not among the default Sobol'
inputs (clutchjax/studies/sensitivity.py).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import write_result  # noqa: E402

WORKER = """
import os, sys, time, jax
jax.config.update("jax_enable_x64", True)
import clutchjax as cj
from clutchjax.studies import sensitivity as s
p = cj.default_params()
cfg = cj.SimConfig(snapshot_times_s=(), thermal_solver=os.environ["SOLVER"], n_radial=int(os.environ["NR"]), n_axial=int(os.environ["NZ"]))
ranges = s.relative_ranges(p, 0.1, tuple(os.environ["PATHS"].split(",")))
t0 = time.time()
cj.sobol_study(p, "sigmoid", cfg, n=8, ranges=ranges, chunk_size=200)
print(f"{time.time() - t0:.1f}")
"""

BOTH = "clutch.radius_outer_m,thermal.thickness_m"
CASES = [
    ("r2 + thickness, modal, 101 x 16", BOTH, "modal", 101, 16),
    ("r2 + thickness, modal, 401 x 61", BOTH, "modal", 401, 61),
    ("r2 + thickness, modal, 41 x 9", BOTH, "modal", 41, 9),
    ("r2 + thickness, modal, 401 x 9", BOTH, "modal", 401, 9),
    ("r2 + thickness, explicit, 101 x 16", BOTH, "explicit", 101, 16),
    ("r2 alone, modal, 401 x 61", "clutch.radius_outer_m", "modal", 401, 61),
    ("thickness alone, modal, 401 x 61", "thermal.thickness_m", "modal", 401, 61),
]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--timeout", type=float, default=120.0, help="seconds before a case counts as hung (default 120)")
    args = ap.parse_args()
    out = {}
    for name, paths, solver, nr, nz in CASES:
        env = {**os.environ, "PATHS": paths, "SOLVER": solver, "NR": str(nr), "NZ": str(nz)}
        t0 = time.perf_counter()
        try:
            p = subprocess.run([sys.executable, "-W", "ignore", "-c", WORKER], env=env, capture_output=True, text=True, timeout=args.timeout)
            out[name] = {"finished": p.returncode == 0, "run_s": float(p.stdout.split()[-1]) if p.returncode == 0 else None, "stderr": p.stderr.strip()[-300:] if p.returncode else ""}
        except subprocess.TimeoutExpired:
            out[name] = {"finished": False, "hung_after_s": round(time.perf_counter() - t0, 1)}
        print(f"{name:40s} {out[name]}", flush=True)
    print(f"wrote {write_result('batch_hang', {'timeout_s': args.timeout, 'cases': out})}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
