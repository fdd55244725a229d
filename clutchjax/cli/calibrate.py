"""``clutchjax calibrate``: the bounded gradient fit to the numbers the paper reports
(:func:`clutchjax.studies.calibration.calibrate`), or with ``--targets FILE`` the weighted
least-squares fit to measured targets (:func:`clutchjax.studies.calibration.fit_targets`);
both resume from the checkpoint in ``--out``."""

from __future__ import annotations

from pathlib import Path

from .common import input_files, inputs_changed, keep_inputs, out_dir, print_json, print_note, print_progress, run_config, run_params
from .parser import JSON_HELP, HelpFormatter, add_run_options, count_option

__all__ = ["add_parser", "run"]


def add_parser(sub):
    """``calibrate``'s options."""
    from ..studies.calibration import DEFAULT_OUT, TARGETS_OUT

    c = sub.add_parser(
        "calibrate",
        help="fit parameters to measured targets with uncertainties (--targets), or to the numbers the paper reports (resumable)",
        description="With --targets FILE: a weighted least-squares fit (χ² in the targets' σ units) of the --free parameters to your measurements, "
        "with the posterior uncertainty of each parameter, what the data determine, and a posterior file for sweep --posterior (docs/CALIBRATION.md). "
        "Without it: the bounded gradient fit of the parameters the paper does not state to the numbers it reports, on the paper's cases "
        "(3 s each, 6000 r/min: calibrate has no --t-end or --speed-rpm). A rerun with the same settings resumes from the checkpoint in --out.",
        formatter_class=HelpFormatter,
    )
    out_help = (
        f"output folder: checkpoint, fitted parameters, report (default ./{DEFAULT_OUT}; with --targets ./{TARGETS_OUT}); "
        "a rerun with the same settings resumes there"
    )
    c.add_argument("--out", type=Path, default=None, metavar="DIR", help=out_help)
    c.add_argument(
        "--targets",
        metavar="FILE",
        default=None,
        help="targets file (.toml or .json): cases, measured metrics with sigma or rel_sigma, optional [[free]] bounds and priors "
        "(default: the paper's numbers)",
    )
    c.add_argument(
        "--free",
        metavar="FIELD[,FIELD...]",
        default=None,
        help="with --targets: the parameters to fit, e.g. clutch.mu_static,clutch.mu_coulomb (default: the targets file's [[free]] entries)",
    )
    c.add_argument("--steps", type=int, default=None, metavar="N", help="Adam steps (default 150; 60 with --targets)")
    c.add_argument(
        "--lm", type=count_option("--lm", lo=0), default=30, metavar="N", help="with --targets: Levenberg-Marquardt iterations after Adam (default 30)"
    )
    c.add_argument("--lr", type=float, default=0.05, metavar="RATE", help="adam learning rate in the unconstrained space (default 0.05)")
    c.add_argument("--restart", action="store_true", help="ignore an existing checkpoint and start afresh")
    add_run_options(
        c,
        speed=False,
        t_end=None,
        grid="101 x 61",
        grid_note="the fit's own grid",
        params_help="starting parameter file (default: the package's calibration_start.toml, a first fit from estimates)",
    )
    c.add_argument("--json", action="store_true", help=JSON_HELP)
    return c


def run(args):
    """``clutchjax calibrate``: the paper calibration, or with ``--targets`` the fit to measured targets."""
    from ..studies import calibration
    from ..model.params import ParameterError

    if args.targets is not None:
        return _run_targets(args)
    if args.free is not None:
        raise ParameterError("--free needs --targets FILE (the paper calibration fits its own 13 parameters)")
    args.steps = 150 if args.steps is None else args.steps
    if args.steps < 1:
        raise ParameterError(f"--steps = {args.steps} must be at least 1")
    if not (0 < args.lr < 10):
        raise ParameterError(f"--lr = {args.lr:g} must be in (0, 10)")
    out = out_dir(Path(calibration.DEFAULT_OUT) if args.out is None else args.out)
    with input_files() as files:
        base = run_params(args, base=calibration.START)
    config = run_config(args, calibration.FIT_CONFIG, base)
    if not args.restart and inputs_changed(out, files, "calibrate"):
        args.restart = True
    keep_inputs(out, files)
    print_progress("clutchjax calibrate: compiling the model and its gradient...")
    report = calibration.calibrate(out, args.steps, args.lr, restart=args.restart, base=base, log=print_progress, config=config)
    s = report["summary_all"]
    if args.json:
        print_json({"out": str(out), **report})
        return 0
    print(f"calibrated: median |error| {s['median_abs_error_pct']:.1f} %, worst {s['worst_abs_error_pct']:.1f} % over {s['n']} numbers")
    return 0


def _run_targets(args):
    """``clutchjax calibrate --targets FILE``: every input checked, then the fit, then its
    files in ``--out`` and a summary (or ``--json``) on stdout."""
    from ..studies import calibration
    from ..report.calibration_outputs import write_fit
    from ..model.params import ParameterError
    from ..studies.targets import check_free, free_parameters, load_targets

    steps = 60 if args.steps is None else args.steps
    if steps < 0:
        raise ParameterError(f"--steps = {steps} must be at least 0")
    if steps == 0 and args.lm == 0:
        raise ParameterError("--steps 0 with --lm 0 fits nothing; give at least one step")
    if not (0 < args.lr < 10):
        raise ParameterError(f"--lr = {args.lr:g} must be in (0, 10)")
    out = out_dir(Path(calibration.TARGETS_OUT) if args.out is None else args.out)
    with input_files() as files:
        base = run_params(args)
        targets, specs = load_targets(args.targets, base)
    if args.free is not None:
        names = [n.strip() for n in args.free.split(",") if n.strip()]
        if not names:
            raise ParameterError(f"--free = {args.free!r} names no parameter")
    else:
        names = [spec.get("name") for spec in specs if isinstance(spec, dict)]
        if not names:
            raise ParameterError(f"{targets.source} has no [[free]] entries: name the parameters to fit with --free FIELD[,FIELD...]")
    free = free_parameters(names, base, specs, source=targets.source)
    check_free(targets, free)
    unused = [spec["name"] for spec in specs if spec["name"] not in names]
    if unused:
        print_note(f"clutchjax calibrate: note: [[free]] entries not selected by --free, so not fitted: {', '.join(unused)}")
    if len(free) > len(targets.measured) + sum(f.prior_mean is not None for f in free):
        print_note(
            f"clutchjax calibrate: note: {len(free)} free parameters for {len(targets.measured)} targets: "
            "the fit cannot determine them all (see the identifiability statement)"
        )
    config = run_config(args, calibration.FIT_CONFIG, base)
    calibration.check_cases(base, targets, config)
    if not args.restart and inputs_changed(out, files, "calibrate"):
        args.restart = True
    keep_inputs(out, files)
    print_progress(f"clutchjax calibrate: {len(targets.measured)} targets in {len(targets.cases)} case(s), {len(free)} free parameter(s); compiling...")
    fit = calibration.fit_targets(
        targets, free, base, config, steps=steps, lr=args.lr, lm_iterations=args.lm, out=out, restart=args.restart, log=print_progress
    )
    report = write_fit(fit, out)
    print_progress(f"clutchjax calibrate: wrote {out}/calibrated.toml, posterior.json, report.md, report.json, fit.png")
    if args.json:
        print_json({"out": str(out), **report})
        return 0
    dof = report["dof"]
    dof_text = f"with {dof} spare degrees of freedom (no test of the fit)"
    if dof > 0:
        dof_text = f"over {dof} degrees of freedom (chi2/dof = {report['chi2'] / dof:.3g})"
    with_priors = "" if report["chi2_with_priors"] == report["chi2"] else f" (with the priors' terms {report['chi2_with_priors']:.4g})"
    print(f"calibrated: chi2 = {report['chi2']:.4g}{with_priors} {dof_text}")
    print(f"  {'converged' if report['converged'] else 'NOT CONVERGED'}: {report['convergence'].split(': ', 1)[-1]}")
    for path, f in report["free"].items():
        std = "unbounded" if f["std"] is None else f"{f['std']:.3g}"
        print(f"  {path:36s} {f['value']:12.6g} ± {std}" + ("   AT A BOUND" if f["at_bound"] else ""))
    print(report["fit_quality"])
    for line in report["identifiability"]:
        print(line)
    return 0
