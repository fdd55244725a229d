"""``clutchjax reproduce``: the paper's cases (:func:`clutchjax.report.reproduce.reproduce`),
Table 2, every number the paper reports beside ours, and Figures 6-11."""

from __future__ import annotations

from .common import print_json, print_progress, run_config, run_params
from .parser import JSON_HELP, HelpFormatter, add_run_options

__all__ = ["add_parser", "run"]


DEFAULT_OUT = "clutchjax-reproduce"


def add_parser(sub):
    """``reproduce``'s options."""
    r = sub.add_parser(
        "reproduce",
        help="run the paper's cases; write Table 2, every reported number beside ours, Figures 6-11",
        description="The paper's Section 3.2 sigmoid case and its four strategies of Section 4.1 at 6000 r/min, 3 s each (the figures need the 3 s: "
        "reproduce has no --t-end or --speed-rpm).",
        formatter_class=HelpFormatter,
    )
    r.add_argument("--out", metavar="DIR", default=None, help=f"output folder (default ./{DEFAULT_OUT}, rewritten by each run without --out)")
    r.add_argument("--force", action="store_true", help="overwrite: write into an existing --out folder, replacing its files")
    add_run_options(r, speed=False, t_end=None)
    r.add_argument("--json", action="store_true", help=JSON_HELP)
    return r


def run(args):
    """``clutchjax reproduce``: the paper's cases, their tables and figures in ``--out``."""
    from ..model.config import SimConfig
    from ..report.reproduce import reproduce

    params = run_params(args)
    config = run_config(args, SimConfig(), params)
    if args.out is None:  # the one rule (README, "Output folders"): a fixed folder, which a rerun continues
        args.out, args.force = DEFAULT_OUT, True
    if args.out:  # refused before the compiling line (reproduce checks it again, and creates it)
        from ..io.files import output_folder

        output_folder(args.out, args.force, "clutchjax-reproduce", "use --force to write into it", option="--out")
    print_progress("clutchjax reproduce: compiling and running the paper's cases (the first case compiles)...")
    s = reproduce(args.out, args.force, params, config)
    if args.json:
        print_json(s)
        return 0
    print(f"clutchjax reproduce: wrote {s['out']}/ (table2.md, table2.csv, targets.md, targets.csv, fig06-fig11 PNG)")
    for case, m in s["cases"].items():
        print(
            f"  {case:<12} lock-up {m['engagement_time_s']:.3f} s   W_f {m['friction_work_J'] / 1e3:7.2f} kJ   "
            f"peak jerk {m['peak_jerk_rad_s3']:.3g} rad/s³   peak temperature {m['peak_temperature_C']:6.1f} °C"
        )
    print(
        f"  against the paper: {s['n']} numbers, median |Δ| {s['median_abs_pct']:.1f} %, worst {s['worst_abs_pct']:.1f} % ({s['worst']}); "
        f"{s['within_5pct']} within 5 %"
    )
    return 0
