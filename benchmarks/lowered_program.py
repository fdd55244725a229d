"""Is the compiled program of the paper case the same in two source trees?

    python benchmarks/lowered_program.py OLD_TREE [NEW_TREE]

Lowers ``clutchjax.rollout`` of the paper's sigmoid case (default grid, 3 s, float64) to
StableHLO in each tree (its own process, ``PYTHONPATH=<tree>``), drops what only names the
source (locations, function names, result names) and compares the rest: a refactor that
leaves it identical cannot change a metric or the work XLA compiles, so compile and run time
differences between the two trees are noise (compare benchmarks/core_refactor.py's A/A run).
Prints the length and SHA-256 of each and whether they are equal (exit status 1 when not), and
writes them to ``benchmarks/results/lowered_program.json``.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

CHILD = r"""
import hashlib, re
import jax
jax.config.update("jax_enable_x64", True)
import clutchjax as cj
params, config = cj.default_params(), cj.SimConfig()
plan = cj.thermal_plan(params, config)
txt = jax.jit(lambda p, q: cj.rollout(p, q, config, plan)).lower(params, cj.Sigmoid()).as_text()
for pattern in (r'loc\([^)]*\)', r'#loc\d*( = .*)?', r'@[\w.]+', r'jax\.result_info = "[^"]*"', r'mhlo\.frontend_attributes = \{[^}]*\}'):
    txt = re.sub(pattern, '', txt)
print(len(txt), hashlib.sha256(txt.encode()).hexdigest())
"""


def lowered(tree: Path) -> str:
    env = {**os.environ, "PYTHONPATH": str(tree)}
    return subprocess.run([sys.executable, "-c", CHILD], cwd=tree, env=env, capture_output=True, text=True, check=True).stdout.strip()


def main() -> int:
    old = Path(sys.argv[1]).resolve()
    new = Path(sys.argv[2]).resolve() if len(sys.argv) > 2 else Path(__file__).resolve().parents[1]
    a, b = lowered(old), lowered(new)
    print(f"old {old}: {a}\nnew {new}: {b}\n{'identical' if a == b else 'DIFFERENT'}")
    out = Path(__file__).resolve().parent / "results" / "lowered_program.json"
    out.write_text(json.dumps({"case": "paper sigmoid case, 401 x 61, 3 s, float64", "old": {"tree": str(old), "length_sha256": a}, "new": {"tree": str(new), "length_sha256": b}, "identical": a == b}, indent=2) + "\n")
    return 0 if a == b else 1


if __name__ == "__main__":
    raise SystemExit(main())
