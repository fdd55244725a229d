"""The Pareto front of (W_f, peak jerk, peak temperature) under a lock-up deadline, by
vmapping the profile optimisation over scalarisation weights (issue 5).

    python -m optimize.pareto [--deadline-strategy sigmoid] [--levels 3] [--steps 120] [--out DIR]

Each weight vector w on the simplex (all (i, j, k)/L with i + j + k = L, ``--levels`` L;
:func:`clutchjax.studies.optim.simplex_weights`) gives one problem: minimise the weighted sum
Σ w_i·100·(f_i/f_i(S) − 1) of the three objectives, relative to the deadline strategy S,
subject to lock-up no later than S's own engagement time (and the 250 °C limit), from the
family member closest to S. All problems run as one vmapped optimisation
(:func:`clutchjax.studies.profile_optimization.optimise`, adam with projection, checkpoints, resume).
A weighted sum finds the convex part of the front only; the points are re-simulated on the
default grid, filtered to the non-dominated ones (:func:`clutchjax.studies.optim.non_dominated`), and
plotted in 2D projections with the paper's four strategies (``pareto.png``), written with
``front.json`` and ``front.md`` to ``--out`` (default ``optimize/results/pareto``).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

import clutchjax as cj
from clutchjax import cli
from clutchjax.report import optimization_plots
from clutchjax.studies.optim import non_dominated, simplex_weights
from clutchjax.studies.profile_optimization import KEYS, STRATEGY_NAMES, Settings, build_problem, member, optimise, resimulate_profiles, validate_settings

DEFAULT_OUT = Path(__file__).resolve().parent / "results" / "pareto"


def _strategies(params):
    """W_f, peak jerk, peak temperature and engagement time of the paper's strategies on the
    default grid."""
    config = cj.SimConfig(snapshot_times_s=())
    plan = cj.thermal_plan(params, config)
    strategies = {}
    for name in STRATEGY_NAMES:
        m = cj.rollout(params, cj.strategy(name), config, plan).metrics_dict()
        strategies[name] = {k: m[k] for k in (*KEYS, "engagement_time_s")}
    return strategies


def front(params, settings, deadline_strategy="sigmoid", levels=3, out=DEFAULT_OUT, restart=False, log=print):
    """Optimise one problem per weight vector, re-simulate, filter and write ``front.json``,
    ``front.md`` and ``pareto.png`` into ``out``; returns the front.json dict."""
    out = Path(out)
    base = build_problem(params, settings)
    i = STRATEGY_NAMES.index(deadline_strategy)
    w = simplex_weights(levels)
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
    strategies = _strategies(params)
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
    cj.atomic_write_text(out / "front.md", front_markdown(result, {id(feasible[j]) for j in nd}))
    optimization_plots.pareto(
        [feasible[j] for j in nd], strategies, out / "pareto.png", title=f"Pareto front (lock-up by {result['deadline_s']:.3f} s) and the paper's strategies"
    )
    return result


def front_markdown(result, nd_ids) -> str:
    """The front as Markdown: every point (W_f in kJ, jerk in rad/s³, temperature in °C),
    marked where non-dominated (``nd_ids``: the ``id`` of those points), then the strategies."""
    lines = [
        f"# Pareto front, lock-up by the {result['deadline_strategy']} strategy's {result['deadline_s']:.4f} s "
        f"({result['family']}, {result['knots']} parameters)",
        "",
        "Weighted sums of the per-cent changes against the deadline strategy, one vmapped optimisation; default-grid numbers.",
        "",
        "| weights (W_f, jerk, T) | engagement [s] | W_f [kJ] | peak jerk [rad/s³] | peak temperature [°C] | non-dominated |",
        "|---|---|---|---|---|---|",
    ]
    for p in result["points"]:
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
    for s, m in result["strategies"].items():
        lines.append(
            f"| {s} | {m['engagement_time_s']:.4f} | {m['friction_work_J'] / 1e3:.2f} | {m['peak_jerk_rad_s3']:.4g} | {m['peak_temperature_C']:.2f} | "
            f"{len(result['dominated_strategies'][s])} |"
        )
    return "\n".join(lines) + "\n"


def _parser():
    ap = cli.Parser(prog="python -m optimize.pareto", description=__doc__.splitlines()[0])
    ap.add_argument("--deadline-strategy", choices=STRATEGY_NAMES, default="sigmoid")
    ap.add_argument("--levels", type=int, default=3, help="simplex levels L: (L+1)(L+2)/2 weight vectors (default 3: 10)")
    ap.add_argument("--steps", type=int, default=120)
    ap.add_argument("--family", default="bernstein")
    ap.add_argument("--knots", type=int, default=16)
    ap.add_argument("--lr", type=float, default=Settings.lr)
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT)
    ap.add_argument("--restart", action="store_true")
    return ap


def main(argv=None) -> int:
    """The study from the command line (``argv``, default ``sys.argv[1:]``): exit status 0,
    2 for bad input (one line), 130 when interrupted."""

    def body():
        a = _parser().parse_args(argv)
        cli.enable_x64()
        cli.enable_cache()
        if not 1 <= a.levels <= 10:
            raise cj.ParameterError(f"--levels = {a.levels} must be in [1, 10]")
        settings = validate_settings(Settings(family=a.family, knots=a.knots, steps=a.steps, lr=a.lr))
        front(cj.default_params(), settings, a.deadline_strategy, a.levels, a.out, a.restart, log=lambda m: print(m, file=sys.stderr, flush=True))
        print((Path(a.out) / "front.md").read_text())
        return 0

    prog = "python -m optimize.pareto"
    return cli.guarded(body, prog, f"{prog}: interrupted ({cli.RESUME_FROM_CHECKPOINT})")


if __name__ == "__main__":
    sys.exit(main())
