"""The Pareto front of (W_f, peak jerk, peak temperature) under a lock-up deadline, by
vmapping the profile optimisation over scalarisation weights (issue 5).

    python -m optimize.pareto [--deadline-strategy sigmoid] [--levels 3] [--steps 120] [--out DIR]

Each weight vector w on the simplex (all (i, j, k)/L with i + j + k = L, ``--levels`` L)
gives one problem: minimise the weighted sum Σ w_i·100·(f_i/f_i(S) − 1) of the three
objectives, relative to the deadline strategy S, subject to lock-up no later than S's own
engagement time (and the 250 °C limit), from the family member closest to S. All problems
run as one vmapped optimisation (:func:`optimize.profiles.optimise`, adam with projection,
checkpoints, resume). A weighted sum finds the convex part of the front only; the points
are re-simulated on the default grid, filtered to the non-dominated ones, and plotted in
2D projections with the paper's four strategies (``pareto.png``), written with
``front.json`` and ``front.md`` to ``--out`` (default ``optimize/results/pareto``).
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
from pathlib import Path

import jax
import numpy as np

import clutchjax as cj

from . import plots
from .profiles import KEYS, STRATEGY_NAMES, Settings, build_problem, member, optimise, resimulate_profiles, validate_settings

DEFAULT_OUT = Path(__file__).resolve().parent / "results" / "pareto"


def simplex(levels):
    """All weight vectors (i, j, k)/L with i + j + k = L, as rows."""
    return np.array([(i, j, levels - i - j) for i, j in itertools.product(range(levels + 1), repeat=2) if i + j <= levels], dtype=float) / levels


def non_dominated(points):
    """Indices of the points no other point beats on all of KEYS (lower is better)."""
    keep = []
    for i, p in enumerate(points):
        if not any(all(q[k] <= p[k] for k in KEYS) and any(q[k] < p[k] for k in KEYS) for j, q in enumerate(points) if j != i):
            keep.append(i)
    return keep


def front(params, settings, deadline_strategy="sigmoid", levels=3, out=DEFAULT_OUT, restart=False, log=print):
    out = Path(out)
    base = build_problem(params, settings)
    i = STRATEGY_NAMES.index(deadline_strategy)
    w = simplex(levels)
    n = len(w)
    problem = {k: np.repeat(np.asarray(base[k])[i : i + 1], n, axis=0) for k in ("reference", "deadline_s", "t_span_s", "theta0", "lower", "upper")}
    problem.update(weights=w, rate=base["rate"])
    names = [f"w=({a:.2f},{b:.2f},{c:.2f})" for a, b, c in w]
    best, _, history = optimise(params, settings, out, restart, log, problem=problem, names=names, dominance_weight=0.0, mean_weight=1.0)
    res = resimulate_profiles(params, settings, best, problem["t_span_s"], problem["rate"])
    points = []
    for j in range(n):
        m = member(res, j).metrics_dict()
        points.append({"weights": w[j].tolist(), **{k: m[k] for k in (*KEYS, "engagement_time_s", "locked")}})
    plan = cj.thermal_plan(params, cj.SimConfig(snapshot_times_s=()))
    strategies = {}
    for name in STRATEGY_NAMES:
        m = cj.rollout(params, cj.strategy(name), cj.SimConfig(snapshot_times_s=()), plan).metrics_dict()
        strategies[name] = {k: m[k] for k in (*KEYS, "engagement_time_s")}
    feasible = [
        p for p in points if p["locked"] and p["engagement_time_s"] is not None and p["engagement_time_s"] <= strategies[deadline_strategy]["engagement_time_s"]
    ]
    nd = non_dominated(feasible)
    result = {
        "deadline_strategy": deadline_strategy,
        "deadline_s": strategies[deadline_strategy]["engagement_time_s"],
        "family": settings.family,
        "knots": settings.knots,
        "steps_run": int(history.shape[0]),
        "points": points,
        "non_dominated": [feasible[j] for j in nd],
        "strategies": strategies,
        "dominated_strategies": {
            s: [p["weights"] for p in feasible if all(p[k] < strategies[s][k] for k in KEYS) and p["engagement_time_s"] <= strategies[s]["engagement_time_s"]]
            for s in STRATEGY_NAMES
        },
    }
    cj.atomic_write_text(out / "front.json", json.dumps(result, indent=2) + "\n")
    lines = [
        f"# Pareto front, lock-up by the {deadline_strategy} strategy's {result['deadline_s']:.4f} s ({settings.family}, {settings.knots} parameters)",
        "",
        "Weighted sums of the per-cent changes against the deadline strategy, one vmapped optimisation; default-grid numbers.",
        "",
        "| weights (W_f, jerk, T) | engagement [s] | W_f [kJ] | peak jerk [rad/s³] | peak temperature [°C] | non-dominated |",
        "|---|---|---|---|---|---|",
    ]
    nd_ids = {id(feasible[j]) for j in nd}
    for p in points:
        t = "not locked" if p["engagement_time_s"] is None else f"{p['engagement_time_s']:.4f}"
        lines.append(
            f"| {', '.join(f'{x:.2f}' for x in p['weights'])} | {t} | {p['friction_work_J'] / 1e3:.2f} | {p['peak_jerk_rad_s3']:.4g} | "
            f"{p['peak_temperature_C']:.2f} | {'yes' if id(p) in nd_ids else ''} |"
        )
    lines += [
        "",
        "| strategy | engagement [s] | W_f [kJ] | peak jerk [rad/s³] | peak temperature [°C] | dominated by front points |",
        "|---|---|---|---|---|---|",
    ]
    for s, m in strategies.items():
        lines.append(
            f"| {s} | {m['engagement_time_s']:.4f} | {m['friction_work_J'] / 1e3:.2f} | {m['peak_jerk_rad_s3']:.4g} | {m['peak_temperature_C']:.2f} | "
            f"{len(result['dominated_strategies'][s])} |"
        )
    cj.atomic_write_text(out / "front.md", "\n".join(lines) + "\n")
    plots.pareto(
        [feasible[j] for j in nd], strategies, out / "pareto.png", title=f"Pareto front (lock-up by {result['deadline_s']:.3f} s) and the paper's strategies"
    )
    return result


def main(argv=None) -> int:
    jax.config.update("jax_enable_x64", True)
    ap = argparse.ArgumentParser(prog="python -m optimize.pareto", description=__doc__.splitlines()[0])
    ap.add_argument("--deadline-strategy", choices=STRATEGY_NAMES, default="sigmoid")
    ap.add_argument("--levels", type=int, default=3, help="simplex levels L: (L+1)(L+2)/2 weight vectors (default 3: 10)")
    ap.add_argument("--steps", type=int, default=120)
    ap.add_argument("--family", default="bernstein")
    ap.add_argument("--knots", type=int, default=16)
    ap.add_argument("--lr", type=float, default=Settings.lr)
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT)
    ap.add_argument("--restart", action="store_true")
    a = ap.parse_args(argv)
    try:
        if not 1 <= a.levels <= 10:
            raise cj.ParameterError(f"--levels = {a.levels} must be in [1, 10]")
        settings = validate_settings(Settings(family=a.family, knots=a.knots, steps=a.steps, lr=a.lr))
        front(cj.default_params(), settings, a.deadline_strategy, a.levels, a.out, a.restart, log=lambda m: print(m, file=sys.stderr, flush=True))
    except (cj.ParameterError, OSError) as e:
        print(f"optimize.pareto: error: {e}", file=sys.stderr)
        return 2
    print((Path(a.out) / "front.md").read_text())
    return 0


if __name__ == "__main__":
    sys.exit(main())
