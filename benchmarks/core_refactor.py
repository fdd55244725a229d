"""Before/after check of a refactor of the simulation core: metrics, forward, gradient and
compile time of the paper case, for two source trees, in the same run.

    python benchmarks/core_refactor.py OLD_TREE [NEW_TREE] [--repeats 3] [--out FILE]

Each tree is measured in its own fresh process (``PYTHONPATH=<tree>``), alternating, through
the API both trees have (``clutchjax.rollout`` with a thermal plan): the coupled paper case
(sigmoid, default 401 × 61 grid, 3 s), its compile time, its forward time, and the time of
the gradient of W_f/1.4e5 + T_smooth/130 + J_smooth/2.4e5 with respect to the sigmoid's two
parameters (with its own compile time). Writes ``benchmarks/results/core_refactor.json``:
every metric of both trees with the largest relative difference, and the timings with the
new/old ratios (the issue's limit: no timing more than 5 % worse).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent

CHILD = r"""
import json, sys, time
import jax
jax.config.update("jax_enable_x64", True)
import clutchjax as cj

params, config = cj.default_params(), cj.SimConfig()
plan = cj.thermal_plan(params, config)
profile = cj.Sigmoid()

def run(p, q):
    return cj.rollout(p, q, config, plan)

def loss(q):
    r = run(params, q)
    return r.metrics.friction_work_J / 1.4e5 + r.thermal.metrics.peak_temperature_smooth_C / 130 + r.metrics.peak_jerk_smooth_rad_s3 / 2.4e5

out = {}
t0 = time.perf_counter()
forward = jax.jit(run).lower(params, profile).compile()
out["compile_forward_s"] = time.perf_counter() - t0
t0 = time.perf_counter()
grad = jax.jit(jax.grad(loss)).lower(profile).compile()
out["compile_gradient_s"] = time.perf_counter() - t0
res = jax.block_until_ready(forward(params, profile))
g = jax.block_until_ready(grad(profile))
times_f, times_g = [], []
for _ in range(int(sys.argv[1])):
    t0 = time.perf_counter(); jax.block_until_ready(forward(params, profile)); times_f.append(time.perf_counter() - t0)
    t0 = time.perf_counter(); jax.block_until_ready(grad(profile)); times_g.append(time.perf_counter() - t0)
out["forward_s"] = min(times_f)
out["gradient_s"] = min(times_g)
out["metrics"] = res.metrics_dict()
out["gradient"] = {"rate_per_s": float(g.rate_per_s), "midpoint_s": float(g.midpoint_s)}
print(json.dumps(out))
"""


def measure(tree: Path, repeats: int) -> dict:
    env = {**os.environ, "PYTHONPATH": str(tree)}
    proc = subprocess.run([sys.executable, "-c", CHILD, str(repeats)], cwd=tree, env=env, capture_output=True, text=True, check=True)
    return json.loads(proc.stdout.strip().splitlines()[-1])


def rel(a, b):
    if a is None or b is None or isinstance(a, bool):
        return 0.0 if a == b else float("inf")
    return abs(b - a) / max(abs(a), 1e-300) if a != b else 0.0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("old", type=Path)
    ap.add_argument("new", type=Path, nargs="?", default=HERE.parent)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--rounds", type=int, default=2, help="alternating rounds (old, new, old, new, ...); the best of each is kept")
    ap.add_argument("--out", type=Path, default=HERE / "results" / "core_refactor.json")
    args = ap.parse_args()
    runs = {"old": [], "new": []}
    for _ in range(args.rounds):
        for name in ("old", "new"):
            runs[name].append(measure(getattr(args, name).resolve(), args.repeats))
    keys = ("compile_forward_s", "compile_gradient_s", "forward_s", "gradient_s")
    best = {name: {k: min(r[k] for r in rs) for k in keys} for name, rs in runs.items()}
    old_m, new_m = runs["old"][0]["metrics"], runs["new"][0]["metrics"]
    diffs = {k: rel(old_m[k], new_m.get(k)) for k in old_m}
    gdiff = {k: rel(runs["old"][0]["gradient"][k], runs["new"][0]["gradient"][k]) for k in runs["old"][0]["gradient"]}
    result = {
        "case": "paper case: sigmoid, 401 x 61, dt 1e-4 s, 3 s, float64; gradient of W_f/1.4e5 + T_smooth/130 + J_smooth/2.4e5 wrt the 2 sigmoid parameters",
        "machine": f"{os.cpu_count()} cores",
        "date": time.strftime("%Y-%m-%d"),
        "old_tree": str(args.old),
        "new_tree": str(args.new),
        "timings_s": best,
        "ratio_new_over_old": {k: best["new"][k] / best["old"][k] for k in keys},
        "max_metric_rel_diff": max(diffs.values()),
        "metric_rel_diff": {k: v for k, v in diffs.items() if v},
        "gradient_rel_diff": gdiff,
        "metrics_new": new_m,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps({k: result[k] for k in ("timings_s", "ratio_new_over_old", "max_metric_rel_diff", "metric_rel_diff", "gradient_rel_diff")}, indent=1))
    worse = [k for k, v in result["ratio_new_over_old"].items() if v > 1.05]
    print("timings more than 5 % worse: " + (", ".join(worse) if worse else "none"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
