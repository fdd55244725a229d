"""Benchmark: what a study costs on the paper's thermal grid against the reduced grid it used
before the modal solver, for the choice of each study's default grid.

    python benchmarks/study_grids.py [--cli]   # writes benchmarks/results/study_grids.json

- the elasticities of the sensitivity study (one ``jax.jacrev`` over the four main metrics,
  :func:`clutchjax.studies.sensitivity.elasticity_pass`), compile and run, on 101 x 16 and
  401 x 61, each in a fresh process (no compilation cache);
- with ``--cli``: the whole default ``clutchjax sensitivity`` (128 base samples) on both grids,
  wall time of the command in a fresh process with ``--no-cache`` (about 4 minutes).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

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


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cli", action="store_true", help="also time the whole default clutchjax sensitivity on both grids")
    args = ap.parse_args(argv)
    out = {"elasticities": {}, "sensitivity_cli_wall_s": {}}
    for nr, nz in GRIDS:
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
    print(f"wrote {write_result('study_grids', out)}")


if __name__ == "__main__":
    main()
