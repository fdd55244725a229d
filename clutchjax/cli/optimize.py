"""``clutchjax optimize``: the pressure profile optimised against each of the paper's four
strategies (:mod:`clutchjax.studies.profile_optimization`), or with ``--controller NAME
[--robust ...]`` an engagement controller designed through the actuator
(:mod:`clutchjax.studies.robust`); both resume from the checkpoint in ``--out``."""

from __future__ import annotations

import dataclasses

import functools
from pathlib import Path

from .common import chosen_step, input_files, inputs_changed, keep_inputs, out_dir, print_json, print_note, print_progress, run_params
from .processes import add_process_options, scratch_folder, start_processes
from .parser import HelpFormatter, Parser, add_run_options, count_option, float_option

__all__ = ["add_parser", "run", "SETTING_OPTIONS", "ROBUST_OPTIONS"]

# The options that set each field of the settings the library checks, for its messages
# (``--knots = 1 must be ...``): of profile_optimization.Settings, and of robust.RobustSettings.
SETTING_OPTIONS = {
    "family": "--family",
    "optimizer": "--optimizer",
    "knots": "--knots",
    "steps": "--steps",
    "patience": "--patience",
    "checkpoint_every": "--checkpoint-every",
    "lr": "--lr",
    "temperature_limit_C": "--temperature-limit",
    "torque_cap_Nm": "--torque-cap",
    "rate_limit_Pa_s": "--rate-limit",
}
ROBUST_OPTIONS = {
    "statistic": "--statistic",
    "samples": "--samples",
    "mc_samples": "--mc-samples",
    "seed": "--seed",
    "steps": "--steps",
    "knots": "--knots",
    "patience": "--patience",
    "checkpoint_every": "--checkpoint-every",
    "kappa": "--kappa",
    "cvar_level": "--cvar-level",
    "quantile": "--quantile",
    "deadline_s": "--deadline",
    "temperature_limit_C": "--temperature-limit",
    "lr": "--lr",
    "actuator_time_constant_s": "--actuator-tau",
    "actuator_rate_limit_Pa_s": "--actuator-rate",
}


def add_parser(sub):
    """``optimize``'s options, with those of ``--controller`` in a group of their own."""
    from ..model.pressure import FAMILIES
    from ..studies.profile_optimization import DEFAULT_OUT, Settings
    from ..studies.robust import RobustSettings

    d, r = Settings(), RobustSettings()
    o = sub.add_parser(
        "optimize",
        help="optimise the pressure profile against each of the paper's four strategies",
        description="Optimise a pressure profile against each of the paper's four strategies (friction work, jerk and peak temperature at once). "
        "The optimisation runs on its own reduced thermal grid (21 x 61, 2 s) and the result is evaluated on the full one (401 x 61, 3 s): "
        "optimize has no grid or --t-end options. A rerun with the same settings resumes from the checkpoint in --out.",
        formatter_class=HelpFormatter,
    )
    o.add_argument("--family", default=d.family, metavar="{" + ",".join(FAMILIES) + "}", help=f"profile family: bernstein or monotone (default {d.family})")
    o.add_argument("--knots", type=int, default=None, metavar="K", help=f"profile parameters K (default {d.knots}; with --controller {r.knots})")
    o.add_argument("--steps", type=int, default=None, metavar="N", help=f"optimiser steps (default {d.steps}; with --controller {r.steps})")
    o.add_argument("--optimizer", default=d.optimizer, metavar="{adam,lbfgs}", help=f"optimiser: adam or lbfgs (default {d.optimizer})")
    o.add_argument("--lr", type=float_option, default=None, metavar="RATE", help=f"adam learning rate (default {d.lr}; with --controller {r.lr})")
    o.add_argument(
        "--temperature-limit",
        type=float_option,
        default=d.temperature_limit_C,
        metavar="CELSIUS",
        help=f"peak temperature limit [°C] (default {d.temperature_limit_C:g})",
    )
    o.add_argument("--torque-cap", type=float_option, default=d.torque_cap_Nm, metavar="NM", help="peak friction torque cap [N·m] (default: none)")
    o.add_argument("--rate-limit", type=float_option, default=d.rate_limit_Pa_s, metavar="PA_S", help="actuator limit on dP/dt [Pa/s] (default: none)")
    o.add_argument(
        "--patience",
        type=int,
        default=None,
        metavar="N",
        help=f"stop after this many steps without improvement (default {d.patience}; with --controller {r.patience})",
    )
    o.add_argument("--checkpoint-every", type=int, default=d.checkpoint_every, metavar="N", help=f"steps between checkpoints (default {d.checkpoint_every})")
    add_run_options(o, speed=False, t_end=None, grid=None)
    o.add_argument(
        "--out",
        type=Path,
        default=None,
        metavar="DIR",
        help=f"output folder (default ./{DEFAULT_OUT}; with --controller ./clutchjax-control); "
        "a rerun with the same settings resumes from its verified checkpoint, other settings start afresh",
    )
    o.add_argument("--restart", action="store_true", help="ignore an existing checkpoint and start afresh")
    o.add_argument("--no-plots", action="store_true", help="skip the figures")
    o.add_argument(
        "--json",
        action="store_true",
        help="print one JSON object (the profile that dominates the most strategies; with --controller: the designs and the Monte Carlo)",
    )
    _add_control_options(o)
    return o


def _add_control_options(o):
    """``optimize --controller NAME [--robust ...]``: engagement control designed through the
    actuator, robustly over an uncertainty (:mod:`clutchjax.studies.robust`)."""
    from ..model.control import ACTUATOR_RATE_LIMIT_PA_S, ACTUATOR_TIME_CONSTANT_S, CONTROLLERS
    from ..studies.robust import STATISTICS, RobustSettings

    r = RobustSettings()
    g = o.add_argument_group(
        "engagement control (--controller)",
        "With --controller, optimize designs a controller through the actuator instead of the four profiles: --steps, --lr, --knots and --patience then "
        f"default to {r.steps}, {r.lr}, {r.knots} and {r.patience}, the training grid is 21 x 61 over 2 s "
        "and the evaluation grid 21 x 61 over 3 s (--full-grid: 401 x 61).",
    )
    g.add_argument("--controller", choices=tuple(CONTROLLERS), default=None, help="design this controller instead of the four profiles (default: none)")
    g.add_argument("--robust", action="store_true", help="design over --samples clutches drawn from --uncertainty and compare on held-out ones")
    g.add_argument("--uncertainty", metavar="FILE", default=None, help="uncertainty file (TOML or JSON) for --robust (default: the built-in one)")
    g.add_argument(
        "--samples", type=count_option("--samples"), default=r.samples, metavar="K", help=f"training clutches per batch with --robust (default {r.samples})"
    )
    g.add_argument(
        "--mc-samples",
        type=count_option("--mc-samples", 2),
        default=r.mc_samples,
        metavar="N",
        help=f"held-out clutches of the Monte Carlo (default {r.mc_samples})",
    )
    g.add_argument(
        "--seed", type=count_option("--seed", 0), default=r.seed, metavar="S", help=f"random seed of the training and held-out draws (default {r.seed})"
    )
    g.add_argument("--statistic", choices=STATISTICS, default=r.statistic, help=f"statistic of W_f and jerk over the batch (default {r.statistic})")
    g.add_argument("--kappa", type=float_option, default=r.kappa, metavar="K", help=f"kappa of mean-std, in [0, 10] (default {r.kappa:g})")
    g.add_argument("--cvar-level", type=float_option, default=r.cvar_level, metavar="ALPHA", help=f"level alpha of cvar, in (0, 1) (default {r.cvar_level:g})")
    g.add_argument(
        "--quantile",
        metavar="Q",
        type=float_option,
        default=r.quantile,
        help=f"quantile at which the deadline and the temperature limit hold, in [0.5, 1] (default {r.quantile:g})",
    )
    g.add_argument(
        "--deadline", type=float_option, default=r.deadline_s, metavar="SECONDS", help=f"lock-up deadline [s], in (0.3, 10] (default {r.deadline_s:g})"
    )
    g.add_argument(
        "--actuator-tau",
        type=float_option,
        default=ACTUATOR_TIME_CONSTANT_S,
        metavar="SECONDS",
        help=f"actuator time constant [s], in [0, 1] (default {ACTUATOR_TIME_CONSTANT_S:g}, an engineering estimate)",
    )
    g.add_argument(
        "--actuator-rate",
        type=float_option,
        default=ACTUATOR_RATE_LIMIT_PA_S,
        metavar="PA_S",
        help=f"actuator rate limit [Pa/s], in [1000, inf] (default {ACTUATOR_RATE_LIMIT_PA_S:g}, an engineering estimate; inf: none)",
    )
    g.add_argument("--full-grid", action="store_true", help="evaluate on the default 401 x 61 grid (slower) instead of 21 x 61")
    add_process_options(o)


def run(args):
    """``clutchjax optimize``: the four profiles (:func:`clutchjax.studies.profile_optimization.optimise`), or with
    ``--controller`` the engagement control."""
    from ..model.driveline import check_step
    from ..studies import profile_optimization as po
    from ..report.profile_summary import summarise, summary_markdown
    from ..sim.limits import with_step

    if args.controller is not None:
        return _run_control(args)
    _refuse_control_options(args)
    d = po.Settings()
    for k in ("knots", "steps", "lr", "patience"):
        if getattr(args, k) is None:
            setattr(args, k, getattr(d, k))
    options = ("family", "knots", "steps", "optimizer", "lr", "temperature_limit", "torque_cap", "rate_limit")
    settings = po.Settings(*(getattr(args, k) for k in options), po.Settings.span_factor, args.patience, args.checkpoint_every)
    settings = po.validate_settings(settings, names=SETTING_OPTIONS)
    with input_files() as files:
        params = run_params(args)
    out = out_dir(args.out if args.out is not None else Path(po.DEFAULT_OUT))
    dt = chosen_step(params, args.dt)
    solver = {} if args.thermal_solver is None else {"thermal_solver": args.thermal_solver}
    opt_config, final_config = (dataclasses.replace(with_step(c, dt), **solver) for c in (po.OPT_CONFIG, po.FINAL_CONFIG))
    check_step(params, final_config)
    if not args.restart and inputs_changed(out, files, "optimize"):
        args.restart = True
    keep_inputs(out, files)
    print_progress("clutchjax optimize: compiling the model and its gradient...")
    best_theta, problem, history = po.optimise(params, settings, out, args.restart, print_progress, config=opt_config)
    summary = summarise(params, settings, best_theta, problem, history, out, plots=not args.no_plots, opt_config=opt_config, final_config=final_config)
    if args.json:
        keys = ("friction_work_J", "peak_jerk_rad_s3", "peak_temperature_C", "engagement_time_s", "profile_file", "dominates", "against")
        print_json({**{k: summary[k] for k in keys}, "profiles": summary["profiles"]})
    else:
        print(summary_markdown(summary))
        print(f"wrote {out}/ (profile_*.json, summary.json, summary.md" + ("" if args.no_plots else ", profiles.png, progress.png") + ")")
    return 0


_PROCESSES = ("coordinator", "num_processes", "process_id")  # the robust Monte Carlo across several processes
_CONTROL_ONLY = ("robust", "uncertainty", "statistic", "full_grid") + _PROCESSES
_ROBUST_ONLY = ("uncertainty", "samples", "mc_samples", "seed", "statistic", "kappa", "cvar_level", "quantile") + _PROCESSES


@functools.lru_cache(maxsize=1)
def _optimize_defaults() -> dict:
    """The default of every ``optimize`` option (parsed once, not once per option checked), from
    a parser of this command alone (the whole one, :func:`clutchjax.cli.commands.build_parser`,
    is built from the command modules, this one among them)."""
    parser = Parser(prog="clutchjax")
    add_parser(parser.add_subparsers(dest="command", parser_class=Parser))
    return vars(parser.parse_args(["optimize"]))


def _given(args, dest) -> bool:
    """Whether option ``dest`` differs from its parser default (was given)."""
    return getattr(args, dest) != _optimize_defaults()[dest]


def _refuse_control_options(args):
    """The options of ``--controller`` given without it: refused."""
    from ..model.params import ParameterError

    for dest in _CONTROL_ONLY + ("samples", "mc_samples", "seed", "kappa", "cvar_level", "quantile", "deadline", "actuator_tau", "actuator_rate"):
        if _given(args, dest):
            raise ParameterError(f"--{dest.replace('_', '-')} needs --controller NAME")


def _run_control(args):
    """``optimize --controller NAME [--robust ...]`` (:func:`clutchjax.report.control_study.study`)."""
    from ..studies import robust as rb
    from ..model.params import ParameterError
    from ..report.control_study import study, summary_markdown
    from ..studies.uncertainty import default_uncertainty, load_uncertainty

    if not args.robust:
        for dest in _ROBUST_ONLY:
            if _given(args, dest):
                raise ParameterError(f"--{dest.replace('_', '-')} needs --robust")
    # the designs run on every process alike; the Monte Carlo is sharded over all of them
    lead = start_processes(args) == 0
    if args.optimizer != "adam" or args.family != "bernstein" or _given(args, "torque_cap") or _given(args, "rate_limit"):
        raise ParameterError(
            "--controller designs Bernstein profiles with adam through the actuator; "
            "use --actuator-rate, not --optimizer, --family, --torque-cap or --rate-limit"
        )
    r = rb.RobustSettings()
    settings = rb.validate_robust_settings(
        rb.RobustSettings(
            samples=args.samples,
            mc_samples=args.mc_samples,
            seed=args.seed,
            statistic=args.statistic,
            kappa=args.kappa,
            cvar_level=args.cvar_level,
            quantile=args.quantile,
            deadline_s=args.deadline,
            temperature_limit_C=args.temperature_limit,
            steps=r.steps if args.steps is None else args.steps,
            lr=r.lr if args.lr is None else args.lr,
            knots=r.knots if args.knots is None else args.knots,
            actuator_time_constant_s=args.actuator_tau,
            actuator_rate_limit_Pa_s=args.actuator_rate,
            patience=r.patience if args.patience is None else args.patience,
            checkpoint_every=args.checkpoint_every,
        ),
        names=ROBUST_OPTIONS,
    )
    with input_files() as files:
        uncertainty = load_uncertainty(args.uncertainty) if args.uncertainty else default_uncertainty()
        params = run_params(args)
    if args.dt is not None:
        raise ParameterError("--dt: --controller designs on its own grids at the default step; leave --dt out")
    if args.thermal_solver is not None:
        raise ParameterError("--thermal-solver: --controller designs with the default (modal) thermal solver; leave --thermal-solver out")
    out = out_dir(args.out if args.out is not None else Path("clutchjax-control"))
    written = out if lead else scratch_folder("clutchjax-control")  # process 0 alone writes --out
    if lead and not args.restart and inputs_changed(out, files, "optimize"):
        args.restart = True
    if lead:
        keep_inputs(out, files)
    what = "; ".join(uncertainty.describe(params)) if args.robust else "the nominal clutch"
    print_note(f"clutchjax optimize --controller {args.controller}{' --robust' if args.robust else ''}: {what}")  # shown once the samples pass their checks
    summary = study(
        params,
        uncertainty,
        settings,
        args.controller,
        args.robust,
        written,
        args.restart,
        plots=lead and not args.no_plots,
        full_grid=args.full_grid,
        log=print_progress,
    )
    if args.json:
        print_json({k: v for k, v in summary.items() if k != "markdown"} | {"out": str(out)})
    else:
        print(summary_markdown(summary))
        print(f"wrote {out}/ (controller_*.json, summary.json, summary.md" + (", monte_carlo.json, monte_carlo.md" if args.robust else "") + ")")
    return 0
