"""A batched Sobol' study that varies the outer radius r2 and the disc thickness together, on
the modal solver: it used to hang for good (every thread idle, the main thread in
``BlockUntilReady``, 0 % CPU), while each alone finished. Each case runs in a fresh process
with a time limit; the result says which finished and which hung.

    python benchmarks/batch_hang.py [--timeout 120] [--baseline DIR]   # → benchmarks/results/batch_hang.json

``--baseline DIR`` runs every case on a second checkout too (``git worktree add DIR <commit>``),
alternating with this one, so that before and after are measured in the same run.

The cause (a native backtrace with gdb, 2026-12-25, JAX 0.10.2, 2 cores): two batched
``eigh`` kernels (``lapack_dsyevd_ffi``), the radial and the axial operator's, each sat in one
of the two threads of XLA's intra-op pool in ``jax::ParallelBatchMap``, waiting on a
``BlockingCounter`` for the batch items it had queued on that same pool, which had no thread
left to run them. A batch varying only r2 (or only the thickness) has one batched ``eigh``
and finished. The fix: the axial chain is uniform, so its modes are in closed form (the
discrete cosine transform, ``thermal._uniform_chain_modes``), and one program holds at most
one batched ``eigh``.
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

ROOT = Path(__file__).resolve().parents[1]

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


def run_case(tree: Path, paths: str, solver: str, nr: int, nz: int, timeout: float) -> dict:
    env = {**os.environ, "PATHS": paths, "SOLVER": solver, "NR": str(nr), "NZ": str(nz), "PYTHONPATH": str(tree)}
    t0 = time.perf_counter()
    try:
        p = subprocess.run([sys.executable, "-W", "ignore", "-c", WORKER], env=env, capture_output=True, text=True, timeout=timeout, cwd=tree)
    except subprocess.TimeoutExpired:
        return {"finished": False, "hung_after_s": round(time.perf_counter() - t0, 1)}
    ok = p.returncode == 0
    return {"finished": ok, "run_s": float(p.stdout.split()[-1]) if ok else None, "stderr": "" if ok else p.stderr.strip()[-300:]}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--timeout", type=float, default=120.0, help="seconds before a case counts as hung (default 120)")
    ap.add_argument("--baseline", type=Path, default=None, metavar="DIR", help="a second checkout to run every case on too (before/after in one run)")
    args = ap.parse_args()
    trees = {"this": ROOT} if args.baseline is None else {"baseline": args.baseline.resolve(), "this": ROOT}
    out: dict = {name: {} for name in trees}
    for case, paths, solver, nr, nz in CASES:
        for name, tree in trees.items():
            out[name][case] = run_case(tree, paths, solver, nr, nz, args.timeout)
            print(f"{name:9s} {case:40s} {out[name][case]}", flush=True)
    meta = {"timeout_s": args.timeout, "trees": {k: str(v) for k, v in trees.items()}}
    print(f"wrote {write_result('batch_hang', {**meta, 'cases': out})}")
    hung = [c for c, r in out["this"].items() if not r["finished"]]
    if hung:
        print(f"this checkout: {len(hung)} case(s) did not finish: {', '.join(hung)}", file=sys.stderr)
    return 1 if hung else 0


if __name__ == "__main__":
    sys.exit(main())
