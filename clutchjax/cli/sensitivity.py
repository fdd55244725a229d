"""``clutchjax sensitivity``: local elasticities (reverse mode) and global Sobol' indices
(batched) of the main metrics, on the paper's thermal grid (:data:`SENSITIVITY_GRID`)."""

from __future__ import annotations

import math
from pathlib import Path

from .common import first_line_before, input_files, inputs_changed, keep_inputs, out_folder, print_json, print_progress, run_config, run_params, run_profile
from .parser import DEFAULT_STRATEGY, JSON_HELP, HelpFormatter, add_out_options, add_profile_options, add_run_options, count_option, spread_option
from .processes import add_process_options, start_processes

__all__ = ["add_parser", "run", "SENSITIVITY_GRID"]


# The thermal grid of sensitivity (n_radial, n_axial): the paper's, the default of every run. It
# was 101 x 16 while the explicit solver made the paper's grid too slow; with the modal solver
# the default study takes 172 s on it against 57 s on 101 x 16 (2 cores, 2026-12-24: the
# elasticities 12 s to compile and 2 s to run, the 1152 Sobol' runs about 0.1 s each).
SENSITIVITY_GRID = (401, 61)


DEFAULT_OUT = "clutchjax-sensitivity"


def add_parser(sub):
    """``sensitivity``'s options."""
    n = sub.add_parser(
        "sensitivity",
        help="elasticities (reverse mode) and Sobol' indices (batched) of the main metrics",
        description="Local elasticities of the main metrics (one reverse-mode pass each) and global Sobol' indices over ranges around the "
        "parameter set (--spread, or a --ranges file), on the paper's thermal grid (401 x 61 unless --n-radial/--n-axial say otherwise).",
        formatter_class=HelpFormatter,
    )
    add_profile_options(n)
    add_run_options(n, grid=f"{SENSITIVITY_GRID[0]} x {SENSITIVITY_GRID[1]}")
    n.add_argument("--samples", type=count_option("--samples", 8), default=128, metavar="N", help="Sobol' base samples N (runs: N·(d + 2)) (default 128)")
    g = n.add_mutually_exclusive_group()
    g.add_argument(
        "--spread", type=spread_option, default=None, metavar="FRACTION", help="relative spread of each parameter around the set, in (0, 0.5] (default 0.1)"
    )
    g.add_argument("--ranges", metavar="FILE", help="TOML file of the parameters' ranges instead of --spread (default: none)")
    n.add_argument("--json", action="store_true", help=JSON_HELP)
    add_out_options(n, f"./{DEFAULT_OUT}, continued by a rerun without --out", "output folder: tables, indices, figures and the resumable stored runs")
    add_process_options(n)
    return n


def _sensitivity_case(args, params, config) -> dict:
    """What a sensitivity study was run on, as stored with its results."""
    return {
        "strategy": None if args.profile else (args.strategy or DEFAULT_STRATEGY),
        "profile_file": args.profile,
        "speed_rpm": float(params.engine.speed_rpm),
        "params_file": args.params,
        "engine_model": params.engine.model,
        "dt_s": config.dt_s,
        "t_end_s": config.t_end_s,
        "n_radial": config.n_radial,
        "n_axial": config.n_axial,
    }


def run(args):
    """``clutchjax sensitivity``: every size checked, then the study (:func:`clutchjax.report.sensitivity_outputs.run_sensitivity`)
    and its largest total Sobol' indices. Across several processes (:mod:`clutchjax.cli.processes`)
    the Sobol' runs are sharded over all of them, and process 0 alone writes the folder and prints."""
    from ..model.config import SimConfig
    from ..studies.sensitivity import sobol_budget

    lead = start_processes(args) == 0
    with input_files() as files:
        params = run_params(args)
        # the grid is stated in the outputs
        config = run_config(args, SimConfig(n_radial=SENSITIVITY_GRID[0], n_axial=SENSITIVITY_GRID[1], snapshot_times_s=()), params)
        profile = run_profile(args)
        ranges = None
        if args.ranges:
            from ..studies.sensitivity import load_ranges

            ranges = load_ranges(args.ranges, params)
    # every size checked before the elasticities' minutes of work
    sobol_budget(params, config, args.samples, ranges=ranges, runs_option="--samples", chunk_option="the Sobol' chunk (32 runs)")
    if args.out is None:  # the one rule (README, "Output folders"): a fixed folder, which a rerun continues
        args.out = DEFAULT_OUT
        args.resume = args.resume or (not args.force and Path(DEFAULT_OUT).is_dir())
    out = out_folder(args.out, args.force, args.resume, "clutchjax-sensitivity", lead)
    if args.resume and lead and inputs_changed(out, files, "sensitivity"):
        args.force, args.resume = True, False
    from ..report.sensitivity_outputs import run_sensitivity

    # its own checks come first: the compiling line goes with its first progress line, once they passed
    first = first_line_before(print_progress, "clutchjax sensitivity: compiling the model for the elasticities, then the batched runs...")
    kept = []

    def progress(message):  # its first line comes once every input is checked: the files are recorded then
        if not kept:
            kept.append(keep_inputs(out, files) if lead else None)
        first(message)

    summary = run_sensitivity(
        params,
        profile,
        config,
        out,
        samples=args.samples,
        spread=0.1 if args.spread is None else args.spread,
        ranges=ranges,
        case=_sensitivity_case(args, params, config),
        progress=progress,
        force=args.force,
        resume=args.resume,
    )
    summary = summary if isinstance(summary, dict) else {"out": str(out)}
    if args.json:
        print_json({"out": str(out), **summary})
        return 0
    files = summary.get("files")
    shown = ", ".join(str(Path(f).name) for f in files) if isinstance(files, (list, tuple)) and files else None
    print(f"clutchjax sensitivity: wrote {out}/" + (f" ({shown})" if shown else ""))
    sobol = summary.get("sobol") if isinstance(summary.get("sobol"), dict) else {}
    for name, entry in (sobol.get("metrics") or {}).items():
        ranked = sorted(_total_indices(entry, sobol.get("parameters") or []), key=lambda t: -t[1])[:3]
        if ranked:
            shown = ", ".join(f"{path} {total:.2f}" + (f" [{ci[0]:.2f}, {ci[1]:.2f}]" if ci else "") for path, total, ci in ranked)
            print(f"  {name}: largest total Sobol' indices {shown}")
    return 0


def _total_indices(entry, parameters) -> list:
    """``[(parameter, total index, (lo, hi) or None)]`` of one metric of a Sobol' summary,
    which holds either ``{"total": [...], "total_ci": [...]}`` (one value per parameter, in
    the order of ``parameters``) or ``{parameter: {"total", "total_ci"}}``; missing or
    non-finite values are left out."""

    def number(x):
        return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)

    def interval(ci):
        return (float(ci[0]), float(ci[1])) if isinstance(ci, (list, tuple)) and len(ci) == 2 and all(number(c) for c in ci) else None

    if not isinstance(entry, dict):
        return []
    if isinstance(entry.get("total"), (list, tuple)):
        cis = entry.get("total_ci") if isinstance(entry.get("total_ci"), (list, tuple)) else []
        return [
            (parameters[i] if i < len(parameters) else f"#{i}", float(t), interval(cis[i]) if i < len(cis) else None)
            for i, t in enumerate(entry["total"])
            if number(t)
        ]
    return [(path, float(v["total"]), interval(v.get("total_ci"))) for path, v in entry.items() if isinstance(v, dict) and number(v.get("total"))]
