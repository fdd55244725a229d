"""Benchmark: the sensitivity study's two parts, before and after issue 17, in one run.

- Elasticities of the four main metrics on the command line's configuration
  (``SimConfig(n_radial=101, n_axial=16, snapshot_times_s=())``, sigmoid loading, default
  parameters): the former one ``jax.value_and_grad`` per metric against the one
  ``jax.jacrev`` over the four (:func:`clutchjax.studies.sensitivity.elasticities`), wall time
  (compilation included, as the command pays it) and the largest difference of the values.
- Sobol' indices at N base samples over the fixed :data:`~clutchjax.studies.sensitivity.SOBOL_RANGES`
  (the same box for both): the former pseudo-random design against the scrambled Sobol'
  design with bootstrap intervals, wall time, and the largest difference of the indices (a
  statistical difference: the two designs draw different samples).

The former code runs from ``--old-tree PATH`` (a checkout of the previous code, e.g. a git
worktree) in a subprocess with ``PYTHONPATH=PATH``; without it, the former per-metric
passes are re-enacted in this process (run first, so that no compilation of the new pass
helps them) and the former design is ``sampling="random"``. No persistent compilation
cache is used. Writes ``benchmarks/results/sensitivity_speed.json``.

    python benchmarks/sensitivity_speed.py --old-tree /tmp/oldtree              # the full measurement
    python benchmarks/sensitivity_speed.py --t-end 0.5 --samples 8 --n-radial 21 --n-axial 5 --out sensitivity_speed_smoke
"""

from __future__ import annotations

import argparse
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
from clutchjax.io.batch import get_leaf  # noqa: E402
from clutchjax.studies.sensitivity import MAIN_METRICS, SOBOL_RANGES, elasticities, scalar_parameter_paths, sobol_study  # noqa: E402

OLD = r"""
import json, sys, time, warnings
import jax
jax.config.update("jax_enable_x64", True)
import clutchjax as cj
from clutchjax.studies.sensitivity import SOBOL_RANGES, elasticities, sobol_study
t_end, n_radial, n_axial, samples, seed = float(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4]), int(sys.argv[5])
config = cj.SimConfig(n_radial=n_radial, n_axial=n_axial, snapshot_times_s=(), t_end_s=t_end)
params = cj.default_params()
t0 = time.perf_counter()
table = elasticities(params, cj.Sigmoid(), config)
el_s = time.perf_counter() - t0
t0 = time.perf_counter()
study = sobol_study(params, cj.Sigmoid(), config, n=samples, ranges=SOBOL_RANGES, seed=seed)
sobol_s = time.perf_counter() - t0
print(json.dumps({"source": cj.__file__, "elasticities": table, "elasticity_s": el_s,
                  "sobol": {k: {"first": v["first"], "total": v["total"]} for k, v in study["metrics"].items()}, "sobol_s": sobol_s}))
"""


def per_metric_elasticities(params, profile, config, metrics):
    """The former code: one ``jax.value_and_grad`` (reverse pass) per metric."""
    from clutchjax.studies.sensitivity import metric_value

    plan = cj.thermal_plan(params, config)
    out = {}
    for name in metrics:
        value, grads = jax.value_and_grad(lambda p, name=name: metric_value(cj.rollout(p, profile, config, plan), name))(params)
        value = float(value)
        out[name] = {path: float(get_leaf(grads, profile, path)) * float(get_leaf(params, profile, path)) / value for path in scalar_parameter_paths(params)}
    return out


def max_difference(a: dict, b: dict, keys=None) -> float:
    worst = 0.0
    for m in a:
        for k in keys or a[m]:
            x, y = np.asarray(a[m][k], dtype=float), np.asarray(b[m][k], dtype=float)
            worst = max(worst, float(np.nanmax(np.abs(x - y))))
    return worst


def max_relative(old: dict, new: dict) -> float:
    return max(abs(new[m][p] - old[m][p]) / abs(old[m][p]) for m in old for p in old[m] if old[m][p] != 0)


def worst_entries(old: dict, new: dict, k: int = 3) -> list:
    """The ``k`` entries that differ most (absolutely): metric, parameter, former, new."""
    rows = sorted(((abs(new[m][p] - old[m][p]), m, p) for m in old for p in old[m]), reverse=True)[:k]
    return [{"metric": m, "parameter": p, "former": old[m][p], "new": new[m][p], "abs_difference": d} for d, m, p in rows]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--old-tree", metavar="PATH", help="a checkout of the previous code, run in a subprocess with PYTHONPATH")
    ap.add_argument("--t-end", type=float, default=cj.SimConfig().t_end_s, help="simulated duration [s] (default: the command line's)")
    ap.add_argument("--samples", type=int, default=64, help="Sobol' base samples N (default 64)")
    ap.add_argument("--n-radial", type=int, default=101)
    ap.add_argument("--n-axial", type=int, default=16)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="sensitivity_speed", help="result name under benchmarks/results (default sensitivity_speed)")
    args = ap.parse_args(argv)
    config = cj.SimConfig(n_radial=args.n_radial, n_axial=args.n_axial, snapshot_times_s=(), t_end_s=args.t_end)
    params, profile = cj.default_params(), cj.Sigmoid()
    setting = {"t_end_s": args.t_end, "n_radial": args.n_radial, "n_axial": args.n_axial, "dt_s": config.dt_s, "samples": args.samples, "seed": args.seed}
    print(f"setting: {setting}", flush=True)

    # ---- the former code first (nothing of the new pass compiled yet)
    if args.old_tree:
        tree = Path(args.old_tree).resolve()
        env = {**os.environ, "PYTHONPATH": str(tree)}
        env.pop("CLUTCHJAX_CACHE_DIR", None)
        t0 = time.perf_counter()
        cmd = [sys.executable, "-c", OLD, str(args.t_end), str(args.n_radial), str(args.n_axial), str(args.samples), str(args.seed)]
        proc = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=str(tree))
        if proc.returncode != 0:
            print(proc.stderr[-3000:], file=sys.stderr)
            return 1
        old = json.loads(proc.stdout.strip().splitlines()[-1])
        old["how"] = f"subprocess, PYTHONPATH={tree} ({old.pop('source')}), {time.perf_counter() - t0:.1f} s including its start"
        old_el, old_el_s, old_sobol, old_sobol_s = old["elasticities"], old["elasticity_s"], old["sobol"], old["sobol_s"]
    else:
        t0 = time.perf_counter()
        old_el = per_metric_elasticities(params, profile, config, MAIN_METRICS)
        old_el_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        with _quiet():
            s = sobol_study(params, profile, config, n=args.samples, ranges=SOBOL_RANGES, seed=args.seed, sampling="random")
        old_sobol_s = time.perf_counter() - t0
        old_sobol = {k: {"first": v["first"], "total": v["total"]} for k, v in s["metrics"].items()}
        old = {"how": "in this process: per-metric jax.value_and_grad re-enacted, sampling='random' (run before the new code)"}
    print(f"former: elasticities {old_el_s:.1f} s, Sobol' {old_sobol_s:.1f} s", flush=True)

    # ---- the new code
    lines = []
    t0 = time.perf_counter()
    new_el = elasticities(params, profile, config, progress=lines.append)
    new_el_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    with _quiet() as caught:
        study = sobol_study(params, profile, config, n=args.samples, ranges=SOBOL_RANGES, seed=args.seed)
    new_sobol_s = time.perf_counter() - t0
    new_sobol = {k: {"first": v["first"], "total": v["total"], "first_ci": v["first_ci"], "total_ci": v["total_ci"]} for k, v in study["metrics"].items()}
    print(f"new: elasticities {new_el_s:.1f} s ({'; '.join(lines[1:])}), Sobol' {new_sobol_s:.1f} s", flush=True)

    data = {
        "setting": setting,
        "metrics": list(MAIN_METRICS),
        "former": old["how"],
        "elasticities": {
            "per_metric_passes_s": old_el_s,
            "one_jacrev_s": new_el_s,
            "speedup": old_el_s / new_el_s,
            "progress": lines,
            "max_abs_difference": max_difference(old_el, new_el),
            "max_rel_difference": max_relative(old_el, new_el),
            "worst_entries": worst_entries(old_el, new_el),
            "former_table": old_el,
            "new_table": new_el,
        },
        "sobol": {
            "ranges": {k: list(v) for k, v in SOBOL_RANGES.items()},
            "n": args.samples,
            "runs": study["runs"],
            "pseudo_random_s": old_sobol_s,
            "scrambled_sobol_with_bootstrap_s": new_sobol_s,
            "max_abs_difference_of_indices": max_difference(old_sobol, new_sobol, ("first", "total")),
            "note": "the designs draw different samples: the indices differ by their sampling error, not by a bug",
            "former_indices": old_sobol,
            "new_indices": new_sobol,
            "new_warnings": study["warnings"],
            "warnings_issued": len(caught),
        },
    }
    print(f"wrote {write_result(args.out, data)}")
    print(json.dumps({k: data[k] for k in ("elasticities",)} | {"sobol_s": [old_sobol_s, new_sobol_s]}, indent=1, default=str)[:2000])
    return 0


class _quiet:
    """Collect the studies' SobolAccuracyWarnings instead of printing them."""

    def __enter__(self):
        import warnings

        self._cm = warnings.catch_warnings(record=True)
        caught = self._cm.__enter__()
        warnings.simplefilter("always")
        return caught

    def __exit__(self, *exc):
        return self._cm.__exit__(*exc)


if __name__ == "__main__":
    sys.exit(main())
