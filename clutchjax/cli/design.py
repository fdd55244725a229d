"""``clutchjax design``: the lightest disc pack (r1, r2, H_f, N, P_max) that meets a
requirements file over its duty cycle, re-simulated and verified
(:mod:`clutchjax.studies.design_search`); resumes from the checkpoints in ``--out``."""

from __future__ import annotations

from pathlib import Path

from .common import input_files, inputs_changed, keep_inputs, out_dir, print_json, print_progress, run_params
from .parser import JSON_HELP, HelpFormatter, count_option

__all__ = ["add_parser", "run", "DEFAULT_OUT", "DEFAULT_REQUIREMENTS"]

DEFAULT_OUT = "clutchjax-design"
DEFAULT_REQUIREMENTS = "docs/design_example/requirements.toml"


def add_parser(sub):
    """``design``'s options."""
    from ..studies.design_search import FRONT_FACTORS, DesignSettings

    d = DesignSettings()
    c = sub.add_parser(
        "design",
        help="design the disc pack: the lightest r1, r2, H_f, N and P_max that meet a requirements file over its duty cycle",
        description="Search for the lightest (or lowest-inertia) disc pack that meets a requirements file over its duty cycle: "
        "lock-up deadline, temperature limit, wear life and holding margin, at a quantile of scattered clutches when the file has a [scatter] table. "
        "The search runs on a 21 x 7 grid; every design it returns is re-simulated from scratch on the full grid, and only that decides 'verified'. "
        f"A rerun with the same inputs resumes from the checkpoints in --out (default ./{DEFAULT_OUT}).",
        formatter_class=HelpFormatter,
    )
    c.add_argument("--requirements", metavar="FILE", required=True, help=f"requirements file (TOML; the built-in problem: {DEFAULT_REQUIREMENTS})")
    c.add_argument("--params", metavar="FILE", help="the starting parameter set (TOML or JSON; default: the built-in one)")
    c.add_argument(
        "--steps",
        type=count_option("--steps", lo=0, hi=10000),
        default=d.steps,
        metavar="N",
        help=f"Adam steps per friction-pair count and round (default {d.steps})",
    )
    c.add_argument(
        "--rounds", type=count_option("--rounds", lo=1, hi=10), default=d.rounds, metavar="N", help=f"re-simulation rounds at most (default {d.rounds})"
    )
    c.add_argument(
        "--front",
        type=count_option("--front", lo=0, hi=len(FRONT_FACTORS)),
        default=d.front_points,
        metavar="N",
        help=f"designs for longer wear lives on the mass-against-life front (default {d.front_points}; 0: none)",
    )
    c.add_argument(
        "--samples", type=count_option("--samples", lo=2, hi=4096), default=None, metavar="N", help="scattered clutches to verify over (default: the file's)"
    )
    c.add_argument(
        "--n-radial", type=count_option("--n-radial", lo=3, hi=20001), default=None, metavar="N", help="radial nodes of the verifying grid (default 401)"
    )
    c.add_argument(
        "--n-axial", type=count_option("--n-axial", lo=3, hi=20001), default=None, metavar="N", help="axial nodes of the verifying grid (default 61)"
    )
    c.add_argument(
        "--out", type=Path, default=None, metavar="DIR", help=f"write the design, its cycle, the front and the checkpoints into DIR (default ./{DEFAULT_OUT})"
    )
    c.add_argument("--restart", action="store_true", help="ignore existing checkpoints and start afresh")
    c.add_argument("--no-plots", action="store_true", help="write no figures")
    c.add_argument("--json", action="store_true", help=JSON_HELP)
    return c


def run(args):
    """``clutchjax design``: the requirements and parameters checked, then the search, the
    re-simulations, the front and the files."""
    import dataclasses

    from ..model.config import SimConfig
    from ..report.design_outputs import summary_dict, write_design_outputs
    from ..studies.cycle import CycleConfig
    from ..studies.design import MARGINS, DesignProblem
    from ..studies.design_search import DesignSettings, check_annulus, design_clutch
    from ..studies.requirements import load_requirements

    with input_files() as files:
        requirements = load_requirements(args.requirements)
        params = run_params(args)
        if requirements.schedule_file is not None:
            from ..studies.schedule import load_schedule

            load_schedule(requirements.schedule_file)  # read here, so that a rerun sees a changed schedule
    if args.samples is not None:
        requirements = dataclasses.replace(requirements, samples=args.samples)
    grid = {k: v for k, v in (("n_radial", args.n_radial), ("n_axial", args.n_axial)) if v is not None}
    config = CycleConfig(sim=SimConfig(snapshot_times_s=(), **grid))
    settings = DesignSettings(steps=args.steps, rounds=args.rounds, front_points=args.front)
    full = DesignProblem(requirements, params, config)  # checks the schedule's phases and every count before any run
    check_annulus(full, settings.min_width_m)
    out = out_dir(args.out if args.out is not None else Path(DEFAULT_OUT))
    if not args.restart and inputs_changed(out, files, "design"):
        args.restart = True
    keep_inputs(out, files)
    print_progress(
        f"clutchjax design: {requirements.source}: N in {list(requirements.n_pairs)}, "
        + (f"{requirements.samples} scattered clutches at q = {requirements.quantile:g}" if requirements.uncertainty_file else "the nominal clutch only")
    )
    outcome = design_clutch(requirements, params, settings, config, out=out, restart=args.restart, log=print_progress, schedule=full.schedule)
    summary = summary_dict(outcome, full, out)
    write_design_outputs(outcome, full, out, summary, figures=not args.no_plots)
    if args.json:
        print_json(summary)
        return 0
    d = summary["design"]
    print(
        f"clutchjax design: {'verified' if summary['verified'] else 'NOT verified'}; binding: {summary['binding']}\n"
        f"  r1 {d['radius_inner_m'] * 1e3:.2f} mm, r2 {d['radius_outer_m'] * 1e3:.2f} mm, H_f {d['thickness_m'] * 1e3:.2f} mm, "
        f"N {d['n_pairs']}, P_max {d['pressure_max_Pa'] / 1e6:.3f} MPa\n"
        f"  mass {summary['mass_kg']:.3f} kg ({summary['lighter_than_start_pct']:.1f} % lighter than the start's {summary['start']['mass_kg']:.3f} kg), "
        f"peak {summary['peak_temperature_C']:.1f} °C, {summary['engagements_to_wear_limit']:.0f} engagements to the wear limit, "
        f"slowest lock-up {max(summary['engagement_time_s']):.3f} s\n"
        "  margins: " + ", ".join(f"{k} {summary['margins'][k]:+.3f}" for k in MARGINS) + "\n"
        f"wrote {out}/ ("
        + ("design_params.toml, " if summary["params_file"] else "no parameter file: the design is outside the valid ranges, ")
        + "design_schedule.toml, front.csv, summary.md, summary.json, cycle/)"
    )
    return 0
