"""Benchmark: what a study costs on the paper's thermal grid against the reduced grid it used
before the modal solver, for the choice of each study's default grid.

    python benchmarks/study_grids.py [--cli]   # writes benchmarks/results/study_grids.json
    python benchmarks/study_grids.py --fit --skip-elasticities   # study_grids_fit.json

- the elasticities of the sensitivity study (one ``jax.jacrev`` over the four main metrics,
  :func:`clutchjax.studies.sensitivity.elasticity_pass`), compile and run, on 101 x 16 and
  401 x 61, each in a fresh process (no compilation cache);
- with ``--cli``: the whole default ``clutchjax sensitivity`` (128 base samples) on both grids,
  wall time of the command in a fresh process with ``--no-cache`` (about 4 minutes);
- with ``--fit``: the paper fit (``python -m optimize.refit``: 13 free parameters, the paper's
  numbers in σ units) on its fit grid 101 x 61 and on 401 x 61, each in a fresh process: the
  compile and run times of one χ² gradient (an Adam step) and one residual Jacobian (a
  Levenberg–Marquardt iteration), and the residuals at the default parameters on both grids
  (their largest difference in σ units says what the coarse grid costs in accuracy).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import write_result  # noqa: E402

GRIDS = ((101, 16), (401, 61))

ELASTICITIES = """
import json, re, sys, time
import jax
jax.config.update("jax_enable_x64", True)
import clutchjax as cj
from clutchjax.studies.sensitivity import MAIN_METRICS, elasticity_pass
config = cj.SimConfig(n_radial=int(sys.argv[1]), n_axial=int(sys.argv[2]), snapshot_times_s=())
lines = []
t0 = time.perf_counter()
elasticity_pass(cj.default_params(), "sigmoid", config, MAIN_METRICS, lines.append)
wall = time.perf_counter() - t0
run, compile_s = (float(x) for x in re.search(r"in ([0-9.]+) s \\(\\+ ([0-9.]+) s compilation\\)", lines[-1]).groups())
print(json.dumps({"wall_s": wall, "compile_s": compile_s, "run_s": run, "line": lines[-1]}))
"""

FIT = """
import json, sys, time
import jax, numpy as np
jax.config.update("jax_enable_x64", True)
import clutchjax as cj
from clutchjax.studies import calibration, paper
base = cj.default_params()
targets, free = paper.paper_targets(base), paper.paper_free()
config = cj.SimConfig(n_radial=int(sys.argv[1]), n_axial=int(sys.argv[2]), snapshot_times_s=())
values = np.asarray([m.value for m in targets.measured]); sigmas = np.asarray([m.sigma for m in targets.measured])
theta = np.array([float(cj.get_param(base, f.path)) for f in free])
u = calibration._u_of(theta, free)
fit = calibration.compile_fit(base, free, targets, config)
out = {}
for name, call in (("gradient", lambda: fit.chi2_and_grad(u, values, sigmas)), ("jacobian", lambda: fit.jacobian(theta, values, sigmas))):
    t0 = time.perf_counter(); first = jax.block_until_ready(call()); out[name + "_first_s"] = time.perf_counter() - t0
    t0 = time.perf_counter(); jax.block_until_ready(call()); out[name + "_s"] = time.perf_counter() - t0
r, _ = fit.jacobian(theta, values, sigmas)
out["residuals_sigma"] = np.asarray(r).tolist()
print(json.dumps(out))
"""

FIT_GRIDS = ((101, 61), (401, 61))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cli", action="store_true", help="also time the whole default clutchjax sensitivity on both grids")
    ap.add_argument("--fit", action="store_true", help="also time the paper fit's gradient and Jacobian on 101 x 61 and 401 x 61")
    ap.add_argument("--skip-elasticities", action="store_true", help="leave out the elasticities (with --fit or --cli alone)")
    args = ap.parse_args(argv)
    out = {"elasticities": {}, "sensitivity_cli_wall_s": {}}
    if args.fit:
        out["paper_fit"] = fits = {}
        for nr, nz in FIT_GRIDS:
            proc = subprocess.run([sys.executable, "-c", FIT, str(nr), str(nz)], capture_output=True, text=True, check=True)
            fits[f"{nr}x{nz}"] = r = json.loads(proc.stdout.strip().splitlines()[-1])
            print(f"paper fit {nr} x {nz}: gradient {r['gradient_first_s']:.1f} s first, {r['gradient_s']:.2f} s then; jacobian {r['jacobian_first_s']:.1f} s first, {r['jacobian_s']:.2f} s then", flush=True)
        coarse, full = (np.asarray(fits[f"{nr}x{nz}"]["residuals_sigma"]) for nr, nz in FIT_GRIDS)
        fits["largest_residual_difference_sigma"] = float(np.max(np.abs(coarse - full)))
        fits["chi2"] = {f"{nr}x{nz}": float(np.sum(np.asarray(fits[f"{nr}x{nz}"]["residuals_sigma"]) ** 2)) for nr, nz in FIT_GRIDS}
        print(f"paper fit: residuals differ by at most {fits['largest_residual_difference_sigma']:.3g} σ between the grids; χ² {fits['chi2']}", flush=True)
    for nr, nz in () if args.skip_elasticities else GRIDS:
        proc = subprocess.run([sys.executable, "-c", ELASTICITIES, str(nr), str(nz)], capture_output=True, text=True, check=True)
        out["elasticities"][f"{nr}x{nz}"] = r = json.loads(proc.stdout.strip().splitlines()[-1])
        print(f"elasticities {nr} x {nz}: {r['line']}", flush=True)
    if args.cli:
        for nr, nz in GRIDS:
            with tempfile.TemporaryDirectory() as tmp:
                argv_cli = [sys.executable, "-m", "clutchjax", "sensitivity", "--n-radial", str(nr), "--n-axial", str(nz), "--out", str(Path(tmp) / "s"), "--no-cache"]
                t0 = time.perf_counter()
                subprocess.run(argv_cli, capture_output=True, text=True, check=True)
                out["sensitivity_cli_wall_s"][f"{nr}x{nz}"] = time.perf_counter() - t0
            print(f"clutchjax sensitivity {nr} x {nz}: {out['sensitivity_cli_wall_s'][f'{nr}x{nz}']:.1f} s", flush=True)
    # a partial run gets its own file, so that it does not replace the elasticities'
    name = "study_grids" if not args.skip_elasticities else "study_grids_" + "_".join(k for k in ("fit", "cli") if getattr(args, k))
    print(f"wrote {write_result(name, out)}")


if __name__ == "__main__":
    main()
