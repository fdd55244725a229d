"""How much the Monte Carlo of ``clutchjax optimize --controller`` depends on its grid: the
committed designs on the same held-out clutches, on the evaluation grid (21 × 61, 3 s) and on
the default grid (401 × 61, 3 s), and the largest differences of each statistic.

    python -m optimize.control_grid [--controllers optimize/results/control] [--samples 64] [--out optimize/results/control_grid]

Writes ``grid.json`` and ``grid.md`` (atomically) and prints the markdown.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import jax

import clutchjax as cj

DESIGNS = ("open_loop_nominal", "open_loop_robust", "closed_loop_robust")
METRICS = ("engagement_time_s", "friction_work_J", "peak_jerk_rad_s3", "peak_temperature_C")


def _plain(x):
    """``x`` for JSON: dicts and lists walked, non-finite numbers as None."""
    if isinstance(x, dict):
        return {str(k): _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def main(argv=None) -> int:
    jax.config.update("jax_enable_x64", True)
    ap = argparse.ArgumentParser(prog="python -m optimize.control_grid", description=__doc__.splitlines()[0])
    ap.add_argument(
        "--controllers", type=Path, default=Path("optimize/results/control"), help="folder with controller_<design>.json (default optimize/results/control)"
    )
    ap.add_argument("--samples", type=int, default=64, help="held-out clutches (default 64)")
    ap.add_argument("--out", type=Path, default=Path("optimize/results/control_grid"), help="output folder (default optimize/results/control_grid)")
    args = ap.parse_args(argv)
    try:
        designs = {name: cj.load_controller(args.controllers / f"controller_{name}.json") for name in DESIGNS}
    except cj.ParameterError as e:
        print(f"python -m optimize.control_grid: error: {e}", file=sys.stderr)
        return 2
    params, unc = cj.default_params(), cj.default_uncertainty()
    settings = cj.RobustSettings(mc_samples=args.samples)
    tables, times = {}, {}
    for label, full in (("21 x 61", False), ("401 x 61", True)):
        t0 = time.perf_counter()
        samples, _, _ = cj.monte_carlo(params, unc, designs, settings, full_grid=full, log=lambda m: print(m, file=sys.stderr))
        times[label] = time.perf_counter() - t0
        tables[label] = cj.monte_carlo_table(samples, settings.deadline_s, settings.temperature_limit_C)
    coarse, fine = tables["21 x 61"], tables["401 x 61"]
    lines = [
        "# The Monte Carlo's grid",
        "",
        f"{args.samples} held-out clutches (stream 'test', seed 0), the designs of `{args.controllers}`; "
        f"21 x 61 took {times['21 x 61']:.0f} s, 401 x 61 {times['401 x 61']:.0f} s.",
        "",
        "| design | metric | statistic | 21 x 61 | 401 x 61 | difference |",
        "|---|---|---|---|---|---|",
    ]
    worst = {}
    for d in DESIGNS:
        for m in METRICS:
            for s in ("mean", "std", "p5", "p95"):
                a, b = coarse[d][m][s], fine[d][m][s]
                rel = abs(a - b) / abs(b) if b else 0.0
                worst[m] = max(worst.get(m, 0.0), rel if s != "std" else 0.0)
                lines.append(f"| `{d}` | {m} | {s} | {a:.6g} | {b:.6g} | {100 * rel:.3f} % |")
    lines += ["", "Largest relative difference of a mean or a percentile: " + ", ".join(f"{m} {100 * v:.3f} %" for m, v in worst.items()) + "."]
    text = "\n".join(lines) + "\n"
    args.out.mkdir(parents=True, exist_ok=True)
    cj.atomic_write_text(args.out / "grid.md", text)
    payload = {"samples": args.samples, "controllers": str(args.controllers), "times_s": times, "tables": tables, "largest_relative_difference": worst}
    cj.atomic_write_text(args.out / "grid.json", json.dumps(_plain(payload), indent=1, allow_nan=False) + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
