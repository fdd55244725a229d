"""Command line: ``clutchjax params``, ``simulate``, ``cycle``, ``reproduce``, ``calibrate``,
``optimize``, ``sweep``, ``sensitivity`` and ``doctor``.

Bad input of any kind ends with exit status 2 and one line on stderr, without traceback; an
interrupt with status 130 and one line. What every command-line entry point shares (the
``clutchjax`` command and the scripts of the repository's ``optimize/`` studies): the argument
parser :class:`Parser`, the error handling :func:`guarded`, the interrupt notes
:func:`interrupt_note`, and :func:`enable_x64` and :func:`enable_cache`, called once per entry
point (the second skipped with ``--no-cache``).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import signal
import sys
import threading
import time
from pathlib import Path

__all__ = ["Parser", "UsageError", "guarded", "interrupt_note", "enable_x64", "enable_cache", "RESUME_FROM_CHECKPOINT", "RESUME_FROM_CHUNKS", "main", "run"]


class UsageError(Exception):
    """A command-line usage error: its text is the one line to print (exit status 2)."""


class Parser(argparse.ArgumentParser):
    """argparse whose errors raise :class:`UsageError` (one line, ``prog: error: ...``)
    instead of printing the usage and exiting, so that :func:`guarded` reports them."""

    def error(self, message):
        raise UsageError(f"{self.prog}: error: {message}")


RESUME_FROM_CHECKPOINT = "rerun the same command to resume from the last checkpoint"
RESUME_FROM_CHUNKS = "rerun with --resume to continue from the chunks already stored"
_INTERRUPT_NOTES = {
    "optimize": f"clutchjax optimize: interrupted ({RESUME_FROM_CHECKPOINT})",
    "calibrate": f"clutchjax calibrate: interrupted ({RESUME_FROM_CHECKPOINT})",
    "sweep": f"clutchjax: interrupted ({RESUME_FROM_CHUNKS})",
    "cycle": "clutchjax cycle: interrupted (rerun with --resume to continue after the phases already stored)",
    "sensitivity": f"clutchjax: interrupted ({RESUME_FROM_CHUNKS})",
}


def _command_name(argv) -> str:
    """The command of a ``clutchjax`` command line: its first word that is not an option
    (``--no-cache`` may come before it)."""
    return next((a for a in argv if not a.startswith("-")), "")


def interrupt_note(command: str) -> str:
    """The one line an interrupted ``clutchjax <command>`` prints (how to continue, where
    the command can)."""
    return _INTERRUPT_NOTES.get(command, "clutchjax: interrupted")


def enable_x64() -> bool:
    """Switch JAX to float64 (every entry point calls this once, before any computation; the
    library never flips global flags on import). Returns whether it was on before."""
    import jax

    before = bool(jax.config.jax_enable_x64)
    jax.config.update("jax_enable_x64", True)
    return before


def enable_cache():
    """Turn on the persistent compilation cache (:func:`clutchjax.compile_cache.enable_compilation_cache`:
    ``$CLUTCHJAX_CACHE_DIR``, else ``$XDG_CACHE_HOME/clutchjax/jax-cache``, else
    ``~/.cache/clutchjax/jax-cache``), so that a command compiles only what no earlier run
    compiled. Every entry point that runs the model calls this once, unless ``--no-cache``;
    returns the folder, or ``None`` when the cache stays off (``CLUTCHJAX_NO_CACHE``, or a
    folder that cannot be written: one warning)."""
    from .compile_cache import enable_compilation_cache

    return enable_compilation_cache()


def _error_line(text: str) -> None:
    print(text.replace("\n", " "), file=sys.stderr)


def guarded(body, prog: str = "clutchjax", interrupted: str = "clutchjax: interrupted") -> int:
    """``body()`` (which returns an exit status) under the command line's error handling: a
    :class:`UsageError`, a :class:`~clutchjax.params.ParameterError` (bad input) or an
    ``OSError`` (a file that cannot be read or written) prints one line on stderr
    (``prog: error: ...``) and gives status 2; ``KeyboardInterrupt`` prints ``interrupted``
    and gives 130."""
    from .params import ParameterError

    try:
        return body()
    except UsageError as e:
        _error_line(str(e))
        return 2
    except (ParameterError, OSError) as e:
        text = str(e)
        _error_line(text if text.startswith(prog) else f"{prog}: error: {text}")
        return 2
    except KeyboardInterrupt:
        _error_line(interrupted)
        return 130


def _progress(message: str) -> None:
    """Progress goes to stderr, one line each, at once."""
    print(message, file=sys.stderr, flush=True)


def _positive_float(name):
    def parse(text):
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} = {text!r} is not a number") from None
        if not math.isfinite(value) or value <= 0:
            raise argparse.ArgumentTypeError(f"{name} = {text} must be a finite number > 0")
        return value

    return parse


def _step_option(text):
    """``--dt``: a number in [1e-8, 5e-4] s."""
    from .limits import check_step_option
    from .params import ParameterError

    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--dt = {text!r} is not a number") from None
    try:
        return check_step_option(value)
    except ParameterError as e:
        raise argparse.ArgumentTypeError(str(e).replace(repr(value), text, 1)) from None


def _count_option(name, lo=1):
    def parse(text):
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} = {text!r} must be a whole number") from None
        if value < lo:
            raise argparse.ArgumentTypeError(f"{name} = {value} must be at least {lo}")
        return value

    return parse


_NO_CACHE_HELP = (
    "do not use the persistent compilation cache (otherwise on: $CLUTCHJAX_CACHE_DIR, else $XDG_CACHE_HOME/clutchjax/jax-cache, "
    "else ~/.cache/clutchjax/jax-cache; CLUTCHJAX_NO_CACHE=1 also turns it off; clutchjax doctor shows it)"
)
_DT_HELP = "driveline time step [s], at most 5e-4 (default 1e-4, or smaller where the parameter set's shafts need it; stderr says so)"
_FORCE_HELP = "overwrite: write into an existing --out folder, discarding the results stored there"
_RESUME_HELP = (
    "continue an interrupted run in an existing --out folder: reuse only the stored chunks that are verifiably this run's "
    "(same inputs, code and checksum); recompute the rest"
)


def _build_parser(defaults=None):
    """The ``clutchjax`` parser; ``defaults`` (command -> {option dest: value}) replaces
    option defaults of subcommands (the ``optimize/`` studies point ``--out`` at their
    committed results)."""
    parser = Parser(prog="clutchjax", description="Differentiable dry friction clutch engagement model (JAX).")
    parser.add_argument("--no-cache", action="store_true", help=_NO_CACHE_HELP)
    sub = parser.add_subparsers(dest="command", required=True, parser_class=Parser)

    p = sub.add_parser("params", help="print the default parameters (TOML, or JSON with --format json)")
    p.add_argument("--format", choices=("toml", "json"), default="toml")
    p.add_argument("--params", metavar="FILE", help="print this parameter file merged over the defaults instead")
    _add_no_cache(p)
    commands = {
        "simulate": _add_simulate,
        "cycle": _add_cycle,
        "reproduce": _add_reproduce,
        "calibrate": _add_calibrate,
        "optimize": _add_optimize,
        "sweep": _add_sweep,
        "doctor": lambda sub: sub.add_parser("doctor", help="print versions, devices and precision, and run a short self-check (for bug reports)"),
        "sensitivity": _add_sensitivity,
    }
    for name, add in commands.items():
        parser_of_command = add(sub)
        _add_no_cache(parser_of_command)
        parser_of_command.set_defaults(**(defaults or {}).get(name, {}))
    return parser


def _add_no_cache(command_parser):
    """``--no-cache``, which every command accepts, before or after its name (the default
    SUPPRESS: a command line without it after the name keeps the top level's value)."""
    command_parser.add_argument("--no-cache", action="store_true", default=argparse.SUPPRESS, help=_NO_CACHE_HELP)


def _add_simulate(sub):
    from .params import ENGINE_MODELS
    from .pressure import STRATEGIES

    s = sub.add_parser("simulate", help="simulate one engagement and print its metrics")
    s.add_argument("--strategy", choices=tuple(STRATEGIES), default="sigmoid", help="pressure loading strategy (paper Eq. 20)")
    s.add_argument("--profile", metavar="FILE", help="pressure profile file (JSON, e.g. from clutchjax optimize) instead of --strategy")
    s.add_argument("--speed-rpm", type=_positive_float("--speed-rpm"), default=None, help="input speed [r/min] (default: the parameter set's, 6000)")
    s.add_argument("--params", metavar="FILE", help="parameter file (.toml or .json) over the defaults")
    s.add_argument("--engine", choices=ENGINE_MODELS, default=None, help="engine model (default: the parameter set's, governed)")
    s.add_argument("--dt", type=_step_option, default=None, metavar="SECONDS", help="driveline time step [s], at most 5e-4 (default 1e-4)")
    s.add_argument("--t-end", type=_positive_float("--t-end"), default=None, metavar="SECONDS", help="simulated duration [s] (default 3)")
    s.add_argument("--no-thermal", action="store_true", help="skip the friction disc's temperature field (driveline only)")
    s.add_argument("--n-radial", type=int, default=None, metavar="N", help="thermal grid nodes in r (default 401)")
    s.add_argument("--n-axial", type=int, default=None, metavar="N", help="thermal grid nodes in z (default 61)")
    s.add_argument(
        "--thermal-dt", type=_positive_float("--thermal-dt"), default=None, metavar="SECONDS", help="thermal step [s] (default: the largest stable one)"
    )
    s.add_argument("--initial-state", metavar="FILE", help="start from this saved state (from --save-state) instead of the steady pre-engagement state")
    s.add_argument("--save-state", metavar="FILE", help="write the state at t_end (speeds, twists, the temperature field) to FILE (.npz)")
    s.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    return s


def _add_cycle(sub):
    c = sub.add_parser(
        "cycle",
        help="run a duty cycle (engagements, holds, releases, coasts) with the state carried through, temperature fade and wear",
        description="Run the phases of a schedule file in order, each from the state the last one ended in. "
        "Without --schedule, the built-in example: three sigmoid engagements at 6000 r/min, each held 2 s, released, then a 60 s coast. "
        "Temperature fade (the two-way μ(T) coupling) is on unless the schedule says fade = false.",
    )
    c.add_argument("--schedule", metavar="FILE", help="schedule file (TOML, [[phase]] tables; default: the built-in example, see --print-example)")
    c.add_argument("--print-example", action="store_true", help="print the built-in example schedule as TOML and exit")
    c.add_argument("--params", metavar="FILE", help="parameter file (.toml or .json) over the defaults")
    c.add_argument("--dt", type=_step_option, default=None, metavar="SECONDS", help="driveline time step of the pressed phases [s] (default 1e-4)")
    c.add_argument("--n-radial", type=int, default=None, metavar="N", help="thermal grid nodes in r (default 401)")
    c.add_argument("--n-axial", type=int, default=None, metavar="N", help="thermal grid nodes in z (default 61)")
    c.add_argument("--no-thermal", action="store_true", help="skip the temperature field (driveline only; no fade)")
    c.add_argument("--coast-dt", type=_positive_float("--coast-dt"), default=None, metavar="SECONDS", help="cool-down step of the coasts [s] (default 0.1)")
    c.add_argument("--out", metavar="DIR", help="write the tables, histories and figures, and one resumable record per phase, into DIR")
    c.add_argument("--resume", action="store_true", help="continue the run stored in --out DIR after its last finished phase")
    c.add_argument("--force", action="store_true", help="overwrite an existing --out DIR (its stored phases too)")
    c.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    return c


def _add_reproduce(sub):
    r = sub.add_parser("reproduce", help="run the paper's cases; write Table 2, every reported number beside ours, Figures 6-11")
    r.add_argument("--out", metavar="DIR", default=None, help="output folder (default: a new clutchjax-reproduce-<time> folder)")
    r.add_argument("--force", action="store_true", help="overwrite: write into an existing --out folder, replacing its files")
    r.add_argument("--params", metavar="FILE", help="parameter file over the defaults")
    r.add_argument("--dt", type=_step_option, default=None, metavar="SECONDS", help=_DT_HELP)
    return r


def _add_calibrate(sub):
    c = sub.add_parser("calibrate", help="fit the parameters the paper does not state to the numbers it reports (gradient descent, resumable)")
    out_help = "output folder: checkpoint, fitted parameters, report (default ./clutchjax-calibrate); a rerun with the same settings resumes there"
    c.add_argument("--out", type=Path, default=Path("clutchjax-calibrate"), help=out_help)
    c.add_argument("--steps", type=int, default=150, help="optimiser steps (default 150)")
    c.add_argument("--lr", type=float, default=0.05, help="adam learning rate in the unconstrained space (default 0.05)")
    c.add_argument("--restart", action="store_true", help="ignore an existing checkpoint")
    c.add_argument("--params", type=Path, help="starting parameter file (default: the package's calibration_start.toml, a first fit from estimates)")
    c.add_argument("--dt", type=_step_option, default=None, metavar="SECONDS", help=_DT_HELP)
    return c


def _float(text):
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None


def _add_optimize(sub):
    from .profile_optimization import DEFAULT_OUT, Settings

    d = Settings()
    o = sub.add_parser("optimize", help="optimise the pressure profile against each of the paper's four strategies")
    o.add_argument("--family", default=d.family, help=f"profile family: bernstein or monotone (default {d.family})")
    o.add_argument("--knots", type=int, default=d.knots, help=f"profile parameters K (default {d.knots})")
    o.add_argument("--steps", type=int, default=d.steps, help=f"optimiser steps (default {d.steps})")
    o.add_argument("--optimizer", default=d.optimizer, help="adam (default) or lbfgs")
    o.add_argument("--lr", type=_float, default=d.lr, help=f"adam learning rate (default {d.lr})")
    o.add_argument("--temperature-limit", type=_float, default=d.temperature_limit_C, help="peak temperature limit [°C] (default 250)")
    o.add_argument("--torque-cap", type=_float, default=d.torque_cap_Nm, help="peak friction torque cap [N·m] (default none)")
    o.add_argument("--rate-limit", type=_float, default=d.rate_limit_Pa_s, help="actuator limit on dP/dt [Pa/s] (default none)")
    o.add_argument("--patience", type=int, default=d.patience, help=f"stop after this many steps without improvement (default {d.patience})")
    o.add_argument("--checkpoint-every", type=int, default=d.checkpoint_every, help="steps between checkpoints (default 10)")
    o.add_argument("--params", type=Path, help="parameter file over the defaults")
    o.add_argument("--dt", type=_step_option, default=None, metavar="SECONDS", help=_DT_HELP)
    o.add_argument(
        "--out",
        type=Path,
        default=Path(DEFAULT_OUT),
        help=f"output folder (default ./{DEFAULT_OUT}); a rerun with the same settings resumes from its verified checkpoint, other settings start afresh",
    )
    o.add_argument("--restart", action="store_true", help="ignore an existing checkpoint")
    o.add_argument("--no-plots", action="store_true", help="skip the figures")
    o.add_argument("--json", action="store_true", help="print one JSON object (the profile that dominates the most strategies)")
    return o


def _add_sweep(sub):
    from .pressure import STRATEGIES

    w = sub.add_parser("sweep", help="simulate a range of input speeds in one batched call")
    w.add_argument("--strategy", choices=tuple(STRATEGIES), default="linear")
    w.add_argument("--speed-rpm", required=True, metavar="START:STOP:STEP", help="inclusive range of input speeds [r/min], e.g. 1500:6000:500")
    w.add_argument("--params", metavar="FILE")
    w.add_argument("--no-thermal", action="store_true")
    w.add_argument("--chunk", type=_count_option("--chunk"), default=16, help="samples per compiled call (default 16; never more than the speeds)")
    w.add_argument("--dt", type=_step_option, default=None, metavar="SECONDS", help=_DT_HELP)
    w.add_argument("--json", action="store_true", help="print a JSON list of per-speed objects")
    w.add_argument("--out", metavar="DIR", help="write sweep.csv and figures; per-chunk results there let --resume continue an interrupted run")
    g = w.add_mutually_exclusive_group()
    g.add_argument("--force", action="store_true", help=_FORCE_HELP)
    g.add_argument("--resume", action="store_true", help=_RESUME_HELP)

    return w


def _add_sensitivity(sub):
    from .pressure import STRATEGIES

    n = sub.add_parser("sensitivity", help="elasticities (reverse mode) and Sobol' indices (batched) of the main metrics")
    n.add_argument("--strategy", choices=tuple(STRATEGIES), default="sigmoid")
    n.add_argument("--samples", type=_count_option("--samples", 8), default=128, help="Sobol' base samples N (runs: N·(d + 2)); default 128")
    n.add_argument("--params", metavar="FILE")
    n.add_argument("--dt", type=_step_option, default=None, metavar="SECONDS", help=_DT_HELP)
    n.add_argument("--out", metavar="DIR", default=None, help="output folder (default: a new clutchjax-sensitivity-<time>)")
    g = n.add_mutually_exclusive_group()
    g.add_argument("--force", action="store_true", help=_FORCE_HELP)
    g.add_argument("--resume", action="store_true", help=_RESUME_HELP)
    return n


def _cmd_params(args):
    from .files import load_params, params_to_json, params_to_toml
    from .params import default_params

    params = load_params(args.params) if args.params else default_params()
    print(params_to_json(params) if args.format == "json" else params_to_toml(params), end="" if args.format == "toml" else "\n")
    return 0


_TABLE = [
    ("engagement_time_s", "engagement (lock-up) time", "s", "{:.4f}"),
    ("response_time_s", "response time (driven disc at 10 % speed)", "s", "{:.4f}"),
    ("initial_torque_Nm", "initial clutch torque", "N·m", "{:.2f}"),
    ("peak_torque_Nm", "peak transmitted torque", "N·m", "{:.2f}"),
    ("peak_torque_time_s", "  at", "s", "{:.4f}"),
    ("friction_work_J", "friction work W_f", "J", "{:.1f}"),
    ("peak_jerk_rad_s3", "peak jerk (sensor-filtered)", "rad/s³", "{:.4g}"),
    ("peak_jerk_time_s", "  at", "s", "{:.4f}"),
    ("final_fan_speed_rad_s", "final fan speed", "rad/s", "{:.3f}"),
    ("min_engine_speed_rad_s", "lowest engine speed", "rad/s", "{:.3f}"),
    ("energy_residual_J", "energy balance residual", "J", "{:.3g}"),
]

_THERMAL_TABLE = [
    ("peak_temperature_C", "peak temperature", "°C", "{:.3f}"),
    ("peak_temperature_time_s", "  at", "s", "{:.4f}"),
    ("max_axial_delta_C", "largest axial temperature difference", "°C", "{:.3f}"),
    ("max_axial_delta_time_s", "  at", "s", "{:.4f}"),
    ("max_radial_delta_C", "largest radial temperature difference", "°C", "{:.3f}"),
    ("max_radial_delta_time_s", "  at", "s", "{:.4f}"),
    ("uniformity_radial_max", "radial uniformity coefficient U_T, max", "-", "{:.4f}"),
    ("uniformity_axial_max", "axial uniformity coefficient U_T, max", "-", "{:.4f}"),
    ("final_peak_temperature_C", "peak temperature at the end", "°C", "{:.3f}"),
    ("thermal_node_updates", "thermal node updates", "-", "{:.4g}"),
]


def _simulate_inputs(args):
    """The parameters, configuration, profile and initial state of ``clutchjax simulate``,
    each checked before any work (the step against the shafts when the Simulation is
    built): ``(params, config, profile, start)``."""
    from . import limits
    from .config import SimConfig
    from .files import load_params, load_profile
    from .params import ParameterError, default_params, validate
    from .pressure import strategy
    from .state import check_state, load_state

    params = load_params(args.params) if args.params else default_params()
    engine = params.engine
    if args.speed_rpm is not None:
        if args.speed_rpm > _MAX_SPEED_RPM():
            raise ParameterError(f"--speed-rpm = {args.speed_rpm:g} is outside the valid range (0, {_MAX_SPEED_RPM():g}] r/min")
        engine = dataclasses.replace(engine, speed_rpm=args.speed_rpm)
    if args.engine is not None:
        engine = dataclasses.replace(engine, model=args.engine)
    params = validate(dataclasses.replace(params, engine=engine))
    dt = _chosen_step(params, args.dt)
    options = (("t_end_s", args.t_end), ("n_radial", args.n_radial), ("n_axial", args.n_axial), ("thermal_dt_s", args.thermal_dt))
    overrides = {k: v for k, v in options if v is not None}
    config = SimConfig(**overrides, thermal=not args.no_thermal, dt_s=dt, save_dt_s=max(SimConfig.save_dt_s, dt))
    limits.check_grid(config, grid_option="--n-radial", duration_option="--t-end")  # before the thermal plan builds the grid
    profile = load_profile(args.profile) if args.profile else strategy(args.strategy)
    if args.save_state and not Path(args.save_state).resolve().parent.is_dir():
        raise ParameterError(f"--save-state {args.save_state}: the folder {Path(args.save_state).resolve().parent} does not exist")
    start = load_state(args.initial_state) if args.initial_state else None
    if start is not None:
        check_state(start, config, name=f"--initial-state {args.initial_state}")
    return params, config, profile, start


def _print_simulate(args, out, config, plan):
    """The table ``clutchjax simulate`` prints without ``--json``."""
    grid = f", thermal grid {config.n_radial} x {config.n_axial}, thermal dt {plan.dt_s:g} s" if config.thermal else ", no thermal field"
    print(
        f"clutchjax simulate: {'profile ' + args.profile if args.profile else 'strategy ' + args.strategy}, "
        f"{out['speed_rpm']:g} r/min, engine {out['engine_model']}, "
        f"dt {config.dt_s:g} s, {config.t_end_s:g} s{grid}"
    )
    print(f"  {'locked':<44} {'yes' if out['locked'] else 'NO'}")
    for key, label, unit, fmt in _TABLE + (_THERMAL_TABLE if config.thermal else []):
        value = out[key]
        shown = "n/a" if value is None else fmt.format(value)
        print(f"  {label:<44} {shown:>14} {unit}")
    print(f"  {'compile / run time':<44} {out['compile_time_s']:>6.2f} / {out['run_time_s']:.2f} s")
    if args.save_state:
        print(f"  final state written to {args.save_state}")


def _cmd_simulate(args):
    import jax

    from . import limits
    from .params import ParameterError
    from .simulate import Simulation
    from .state import save_state

    params, config, profile, start = _simulate_inputs(args)
    sim = Simulation(params, config)
    step_option = "--thermal-dt" if args.thermal_dt is not None else None
    limits.check_budget(config, sim.plan, step_option=step_option, grid_option="--n-radial", duration_option="--t-end")
    t0 = time.perf_counter()
    run = sim.compile(profile, initial_state=start)
    t1 = time.perf_counter()
    result = jax.block_until_ready(run(profile, initial_state=start))
    t2 = time.perf_counter()
    metrics = result.metrics_dict()
    if not metrics["finite"]:
        raise ParameterError("the simulation produced non-finite values; check the parameters and the time step")
    if args.save_state:
        save_state(result.final_state, args.save_state)
    out = {
        "strategy": None if args.profile else args.strategy,
        "profile_file": args.profile,
        "initial_state_file": args.initial_state,
        "final_state_file": args.save_state,
        "speed_rpm": float(params.engine.speed_rpm),
        "engine_model": params.engine.model,
        "dt_s": config.dt_s,
        "t_end_s": config.t_end_s,
        **metrics,
        "compile_time_s": t1 - t0,
        "run_time_s": t2 - t1,
    }
    if args.json:
        print(json.dumps(out))
    else:
        _print_simulate(args, out, config, sim.plan)
    return 0


def _cmd_cycle(args):
    import jax
    import numpy as np

    from . import limits
    from .config import SimConfig
    from .cycle import Cycle, CycleConfig
    from .cycle_outputs import load_phases, run_identity, save_phase, summary_dict, write_cycle_outputs
    from .files import load_params
    from .params import ParameterError, default_params
    from .schedule import example_schedule, load_schedule, schedule_to_toml

    if args.print_example:
        print(schedule_to_toml(example_schedule()), end="")
        return 0
    schedule = load_schedule(args.schedule) if args.schedule else example_schedule()
    params = load_params(args.params) if args.params else default_params()
    options = (("n_radial", args.n_radial), ("n_axial", args.n_axial))
    sim = SimConfig(**{k: v for k, v in options if v is not None}, thermal=not args.no_thermal, snapshot_times_s=(), dt_s=_chosen_step(params, args.dt))
    for i, phase in enumerate(schedule.phases):
        if phase.kind != "coast":  # each pressed phase is one run of its length: it must fit in memory
            limits.check_grid(dataclasses.replace(sim, t_end_s=phase.duration_s), grid_option="--n-radial", duration_option=f"phase {i + 1} duration_s")
    config = CycleConfig(sim=sim, **({} if args.coast_dt is None else {"coast_dt_s": args.coast_dt, "coast_substep_s": min(args.coast_dt, 1e-2)}))
    cycle = Cycle(params, schedule, config)
    out = _out_folder(args.out, args.force, args.resume, "clutchjax-cycle") if (args.out or args.force or args.resume) else None
    ident = run_identity(cycle.params, schedule, config)
    progress = lambda m: print(m, file=sys.stderr, flush=True)  # noqa: E731
    done = []
    if out is not None:
        records = out / "phases"
        if args.force and records.exists():
            for f in records.glob("phase_*.npz"):
                f.unlink()
        records.mkdir(exist_ok=True)
        _clear_outputs(out, ("engagements.csv", "engagements.md", "phases.csv", "history.npz", "history.csv", "summary.json"), chunks=False)
        if args.resume:
            done = load_phases(records, ident, len(schedule.phases), log=lambda m: progress(f"clutchjax cycle: {m}"))
            if done:
                progress(f"clutchjax cycle: resuming after phase {len(done)} of {len(schedule.phases)} (stored in {records})")
    n = len(schedule.phases)
    progress(f"clutchjax cycle: {n} phases, {schedule.duration_s:g} s; compiling each kind of phase on first use")
    t_start, clock = time.perf_counter(), [time.perf_counter()]

    def on_phase(i, summary, history, state):
        jax.block_until_ready(state)
        if out is not None:
            save_phase(out / "phases", ident, i, summary, history, state)
        now = time.perf_counter()
        hot = float(summary.end_temperature_max_C)
        shown = "" if math.isnan(hot) else f", disc {hot:.1f} °C"
        progress(f"clutchjax cycle: phase {i + 1}/{n} ({schedule.phases[i].kind}, {float(summary.duration_s):g} s) done{shown} [{now - clock[0]:.1f} s]")
        clock[0] = now

    result = cycle(done=tuple(done), on_phase=on_phase)
    summary = summary_dict(result, schedule)
    if not all(np.isfinite(float(v)) for v in jax.tree_util.tree_leaves(result.energy)):
        raise ParameterError("the cycle produced non-finite values; check the parameters and the time steps")
    if out is not None:
        write_cycle_outputs(result, schedule, cycle.params, out)
    summary["run_time_s"] = time.perf_counter() - t_start
    summary["out"] = None if out is None else str(out)
    if args.json:
        print(json.dumps(summary))
        return 0
    print(
        f"clutchjax cycle: {args.schedule or 'built-in example schedule'}, {n} phases, {summary['duration_s']:g} s, "
        f"fade {'on' if summary['fade'] else 'off'}, dt {sim.dt_s:g} s"
        + (f", thermal grid {sim.n_radial} x {sim.n_axial}, coast step {config.coast_dt_s:g} s" if sim.thermal else ", no thermal field")
    )
    keys = (("engagement_time_s", "lock-up [s]", "{:.4f}"), ("friction_work_J", "W_f [J]", "{:.1f}"), ("peak_jerk_rad_s3", "jerk [rad/s³]", "{:.4g}"))
    if sim.thermal:
        keys += (("start_temperature_max_C", "T_start [°C]", "{:.2f}"), ("peak_temperature_C", "T_peak [°C]", "{:.2f}"))
    print("  phase  " + "  ".join(f"{label:>14}" for _, label, _ in keys))
    for e in summary["engagements"]:
        print(f"  {e['phase']:5d}  " + "  ".join(f"{'n/a' if e[k] is None else fmt.format(e[k]):>14}" for k, _, fmt in keys))
    limit = summary["engagements_to_wear_limit"]
    print(
        f"  wear at r2 {summary['wear_depth_max_m'] * 1e6:.4f} µm per face"
        + (f"; {limit:.0f} such engagements to the {float(cycle.params.clutch.wear_limit_m) * 1e3:g} mm wear limit" if limit else "")
    )
    if sim.thermal:
        print(f"  peak disc temperature {summary['peak_temperature_C']:.2f} °C")
    print(
        f"  energy residual {summary['energy']['energy_residual_J']:.3g} J of {summary['energy']['engine_work_J']:.6g} J; run {summary['run_time_s']:.1f} s"
        + (f"; wrote {out}/" if out else "")
    )
    return 0


def _cmd_reproduce(args):
    from .config import SimConfig
    from .files import load_params
    from .params import default_params
    from .reproduce import reproduce

    params = load_params(args.params) if args.params else default_params()
    config = _step_config(params, args.dt, SimConfig())
    s = reproduce(args.out, args.force, params, config)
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


def _MAX_SPEED_RPM():
    """The upper end of engine.speed_rpm's documented range (clutchjax/params.py)."""
    from .params import parameter_ranges

    return parameter_ranges()["engine.speed_rpm"]["hi"]


_MAX_SPEEDS = 10000


def _speed_range(text):
    from .params import ParameterError

    parts = text.split(":")
    try:
        start, stop, step = (float(x) for x in parts)
    except ValueError:
        raise ParameterError(f"--speed-rpm = {text!r} must be START:STOP:STEP in r/min, e.g. 1500:6000:500") from None
    if not all(math.isfinite(x) for x in (start, stop, step)) or step <= 0:
        raise ParameterError(f"--speed-rpm = {text!r}: STEP must be a finite number > 0")
    if stop < start:
        raise ParameterError(f"--speed-rpm = {text!r} is reversed: STOP {stop:g} < START {start:g}")
    import numpy as np

    from .limits import runs_in_range

    count = runs_in_range(start, stop, step)  # the checks below come before np.arange allocates them
    if count == 0:
        raise ParameterError(f"--speed-rpm = {text!r} is empty")
    if start <= 0 or start + (count - 1) * step > _MAX_SPEED_RPM():
        raise ParameterError(f"--speed-rpm = {text!r} leaves the valid range (0, {_MAX_SPEED_RPM():g}] r/min")
    if count > _MAX_SPEEDS:
        raise ParameterError(
            f"--speed-rpm = {text!r} has {count} speeds; at most {_MAX_SPEEDS}: a STEP of at least {(stop - start) / (_MAX_SPEEDS - 1):.6g} r/min"
        )
    speeds = start + step * np.arange(count)
    if speeds[-1] > _MAX_SPEED_RPM():
        raise ParameterError(f"--speed-rpm = {text!r} leaves the valid range (0, {_MAX_SPEED_RPM():g}] r/min")
    return speeds


def _out_folder(out, force, resume, prefix):
    """The ``--out`` folder of a resumable command: a new one, or an existing one with
    ``--force`` (overwrite) or ``--resume``; nothing in it is removed here."""
    from .files import output_folder, remove_stale_temporaries
    from .params import ParameterError

    if (force or resume) and not out:
        raise ParameterError(f"{'--force' if force else '--resume'} needs --out DIR")
    out = output_folder(out, force or resume, prefix, "use --resume to continue the run stored there, or --force to overwrite it")
    out.mkdir(exist_ok=True)
    remove_stale_temporaries(out)  # left by a run that was killed while writing
    return out


def _clear_outputs(out, names, chunks):
    """Before a run writes into an existing folder: its finished outputs go (they are
    rewritten at the end, and must not outlive an interruption beside another run's
    chunks); with ``chunks`` (``--force``) the stored chunks too. Called once every input
    has been checked, so that a refused command deletes nothing."""
    from .batch import clear_chunks

    for name in names:
        (out / name).unlink(missing_ok=True)
    if chunks:
        clear_chunks(out / "chunks")


def _chosen_step(params, dt):
    """The driveline step that ``--dt`` gives or the parameter set needs (stderr says which
    and why when it is not the default)."""
    from .limits import choose_step

    dt, note = choose_step(params, dt)
    if note:
        print(f"clutchjax: note: {note}", file=sys.stderr)
    return dt


def _step_config(params, dt, config):
    """``config`` with the driveline step that ``--dt`` gives or the parameter set needs."""
    from .limits import with_step

    return with_step(config, _chosen_step(params, dt))


def _cmd_sweep(args):
    from . import plots
    from .batch import run_batch
    from .config import SimConfig
    from .files import atomic_write_text, load_params
    from .params import default_params
    from .pressure import strategy

    speeds = _speed_range(args.speed_rpm)
    params = load_params(args.params) if args.params else default_params()
    config = _step_config(params, args.dt, SimConfig(thermal=not args.no_thermal, snapshot_times_s=()))
    out = _out_folder(args.out, args.force, args.resume, "clutchjax-sweep") if (args.out or args.force or args.resume) else None
    progress = lambda m: print(m, file=sys.stderr, flush=True)  # noqa: E731
    res = run_batch(
        params,
        strategy(args.strategy),
        config,
        {"engine.speed_rpm": speeds},
        args.chunk,
        out=None if out is None else out / "chunks",
        progress=progress,
        chunk_option="--chunk",
        runs_option="--speed-rpm",
        on_start=None if out is None else (lambda: _clear_outputs(out, ("sweep.csv", "sweep.png"), chunks=args.force)),
    )
    rows = []
    for row in res.rows():
        rows.append(
            {
                "strategy": args.strategy,
                "speed_rpm": row.pop("engine.speed_rpm"),
                "engine_model": params.engine.model,
                "dt_s": config.dt_s,
                "t_end_s": config.t_end_s,
                **row,
                "compile_time_s": res.compile_time_s,
                "run_time_s": res.run_time_s,
            }
        )
    if out is not None:
        import csv
        import io

        buf = io.StringIO()
        writer = csv.DictWriter(buf, fieldnames=list(rows[0]), lineterminator="\n")
        writer.writeheader()
        writer.writerows([{k: ("" if v is None else v) for k, v in r.items()} for r in rows])
        atomic_write_text(out / "sweep.csv", buf.getvalue())
        plots.sweep(res, out / "sweep.png", title=f"Speed sweep, {args.strategy} loading")
    if args.json:
        print(json.dumps(rows))
    else:
        print(
            f"clutchjax sweep: {args.strategy}, {speeds.size} speeds in {res.run_time_s:.2f} s (+ {res.compile_time_s:.2f} s compile)"
            + (f"; wrote {out}/sweep.csv, sweep.png" if out is not None else "")
        )
        keys = ["engagement_time_s", "friction_work_J", "peak_jerk_rad_s3"] + (["peak_temperature_C"] if config.thermal else [])
        print("  speed_rpm  locked  " + "  ".join(f"{k:>20}" for k in keys))
        for r in rows:
            print(
                f"  {r['speed_rpm']:9.0f}  {'yes' if r['locked'] else 'NO':>6}  "
                + "  ".join(f"{'n/a' if r[k] is None else format(r[k], '.6g'):>20}" for k in keys)
            )
    return 0


def _cmd_sensitivity(args):
    from . import plots
    from .config import SimConfig
    from .files import atomic_write_text, load_params
    from .params import default_params
    from .pressure import strategy
    from .sensitivity import SOBOL_RANGES, elasticities, sobol_budget, sobol_study

    params = load_params(args.params) if args.params else default_params()
    # The coupled model on a reduced thermal grid (stated in the outputs) keeps this to minutes.
    config = _step_config(params, args.dt, SimConfig(n_radial=101, n_axial=16, snapshot_times_s=()))
    # every size checked before the elasticities' minutes of work
    runs = sobol_budget(params, config, args.samples, runs_option="--samples", chunk_option="the Sobol' chunk (32 runs)")["runs"]
    out = _out_folder(args.out, args.force, args.resume, "clutchjax-sensitivity")
    _clear_outputs(out, ("elasticities.md", "elasticities.json", "elasticities.png", "sobol.json", "sobol_convergence.png"), chunks=args.force)
    progress = lambda m: print(m, file=sys.stderr, flush=True)  # noqa: E731
    progress("elasticities: one reverse-mode pass per metric")
    table = elasticities(params, strategy(args.strategy), config)
    lines = ["| parameter | " + " | ".join(table) + " |", "|---|" + "---|" * len(table)]
    for path in next(iter(table.values())):
        lines.append(f"| `{path}` | " + " | ".join(f"{table[m][path]:+.4f}" for m in table) + " |")
    atomic_write_text(
        out / "elasticities.md",
        f"Elasticities ∂ln m/∂ln p, {args.strategy} loading, {float(params.engine.speed_rpm):g} r/min, dt {config.dt_s:g} s, thermal grid 101 x 16.\n\n"
        + "\n".join(lines)
        + "\n",
    )
    atomic_write_text(out / "elasticities.json", json.dumps(table, indent=2) + "\n")
    plots.elasticity_bars(table, out / "elasticities.png")
    progress(f"Sobol': {args.samples} base samples x {runs // args.samples} = {runs} runs")
    study = sobol_study(params, strategy(args.strategy), config, n=args.samples, progress=progress, out=out / "chunks", runs_option="--samples")
    study["ranges"] = {k: list(v) for k, v in SOBOL_RANGES.items()}
    atomic_write_text(out / "sobol.json", json.dumps(study, indent=2) + "\n")
    plots.sobol_convergence(study, out / "sobol_convergence.png")
    print(f"clutchjax sensitivity: wrote {out}/ (elasticities.md/.json/.png, sobol.json, sobol_convergence.png)")
    for name, s in study["metrics"].items():
        best = sorted(zip(study["parameters"], s["total"]), key=lambda kv: -kv[1])[:3]
        print(f"  {name}: largest total Sobol' indices " + ", ".join(f"{p} {v:.2f}" for p, v in best))
    return 0


def _out_dir(out: Path) -> Path:
    """``--out`` of a checkpointing command: a folder, new or existing (it resumes there)."""
    from .params import ParameterError

    if out.exists() and not out.is_dir():
        raise ParameterError(f"--out {str(out)!r} exists and is not a folder")
    return out


def _cmd_calibrate(args):
    from . import calibration
    from .files import load_params
    from .limits import with_step
    from .params import ParameterError

    if args.steps < 1:
        raise ParameterError(f"--steps = {args.steps} must be at least 1")
    if not (0 < args.lr < 10):
        raise ParameterError(f"--lr = {args.lr:g} must be in (0, 10)")
    out = _out_dir(args.out)
    base = load_params(args.params if args.params else calibration.START)
    config = with_step(calibration.FIT_CONFIG, _chosen_step(base, args.dt))
    report = calibration.calibrate(out, args.steps, args.lr, restart=args.restart, base=base, log=_progress, config=config)
    s = report["summary_all"]
    print(f"calibrated: median |error| {s['median_abs_error_pct']:.1f} %, worst {s['worst_abs_error_pct']:.1f} % over {s['n']} numbers")
    return 0


def _cmd_optimize(args):
    from . import check_step, default_params
    from . import profile_optimization as po
    from .files import load_params
    from .limits import with_step

    options = ("family", "knots", "steps", "optimizer", "lr", "temperature_limit", "torque_cap", "rate_limit")
    settings = po.validate_settings(po.Settings(*(getattr(args, k) for k in options), po.Settings.span_factor, args.patience, args.checkpoint_every))
    params = load_params(args.params) if args.params else default_params()
    out = _out_dir(args.out)
    dt = _chosen_step(params, args.dt)
    opt_config, final_config = with_step(po.OPT_CONFIG, dt), with_step(po.FINAL_CONFIG, dt)
    check_step(params, final_config)
    best_theta, problem, history = po.optimise(params, settings, out, args.restart, _progress, config=opt_config)
    summary = po.summarise(params, settings, best_theta, problem, history, out, plots=not args.no_plots, opt_config=opt_config, final_config=final_config)
    if args.json:
        keys = ("friction_work_J", "peak_jerk_rad_s3", "peak_temperature_C", "engagement_time_s", "profile_file", "dominates", "against")
        print(json.dumps({**{k: summary[k] for k in keys}, "profiles": summary["profiles"]}))
    else:
        print(po.summary_markdown(summary))
        print(f"wrote {out}/ (profile_*.json, summary.json, summary.md" + ("" if args.no_plots else ", profiles.png, progress.png") + ")")
    return 0


# The self-check case: the paper's sigmoid engagement at 6000 r/min, thermal grid 21 x 11,
# 1.5 s. Reference values measured in float64 on x86-64 CPU with jax 0.10 (2026-12-13).
_SELF_CHECK = {"friction_work_J": 141148.3757, "engagement_time_s": 1.1106535, "peak_temperature_C": 130.30550}


def _cmd_doctor(args, x64_before: bool):
    import importlib.metadata
    import platform

    import jax

    print(f"clutchjax {importlib.metadata.version('clutchjax')}  python {platform.python_version()}  {platform.platform()}")
    for pkg in ("jax", "jaxlib", "optax", "numpy", "matplotlib"):
        try:
            version = importlib.metadata.version(pkg)
        except importlib.metadata.PackageNotFoundError:
            version = "not installed"
        print(f"  {pkg:<11} {version}")
    print(f"  backend     {jax.default_backend()}; devices: {', '.join(str(d) for d in jax.devices())}")
    hint = "the CLI turns it on; in scripts: jax.config.update('jax_enable_x64', True)"
    print(f"  x64         {'on' if x64_before else 'off'} in this process before the check ({hint})")
    print(f"  cache       {_cache_line(args.no_cache)}")
    from .config import SimConfig
    from .params import default_params
    from .simulate import simulate

    t0 = time.perf_counter()
    res = jax.block_until_ready(simulate(default_params(), "sigmoid", SimConfig(n_radial=21, n_axial=11, t_end_s=1.5, save_dt_s=1e-2, snapshot_times_s=())))
    elapsed = time.perf_counter() - t0
    m = res.metrics_dict()
    problems = [] if m["finite"] and m["locked"] else ["the self-check engagement did not lock up with finite values"]
    for key, want in _SELF_CHECK.items():
        got = m[key]
        ok = got is not None and math.isclose(got, want, rel_tol=1e-5)
        print(f"  self-check  {key:<20} {got!s:>20}  expected {want}  {'ok' if ok else 'MISMATCH'}")
        if not ok:
            problems.append(f"{key} = {got} differs from the expected {want:g}")
    print(f"  self-check  {'time (with compilation)':<20} {elapsed:>19.1f} s")
    if problems:
        print("clutchjax doctor: " + "; ".join(problems), file=sys.stderr)
        return 1
    print("clutchjax doctor: all good")
    return 0


def _cache_line(no_cache: bool) -> str:
    """``clutchjax doctor``'s line on the persistent compilation cache."""
    from .compile_cache import NO_CACHE_ENV, cache_info

    info = cache_info()
    if info["active"]:
        state = "on"
    elif no_cache:
        state = "off (--no-cache)"
    elif info["disabled"]:
        state = f"off ({NO_CACHE_ENV} is set)"
    else:
        state = "off (the folder cannot be used; see the warning)"
    held = f"{info['entries']} entries, {info['size_bytes'] / 2**20:.1f} MiB, safe to delete" if info["exists"] else "not created"
    return f"{state}: {info['path']} ({held}; --no-cache or {NO_CACHE_ENV}=1 turns it off)"


_COMMANDS = {
    "params": _cmd_params,
    "simulate": _cmd_simulate,
    "cycle": _cmd_cycle,
    "reproduce": _cmd_reproduce,
    "calibrate": _cmd_calibrate,
    "optimize": _cmd_optimize,
    "sweep": _cmd_sweep,
    "sensitivity": _cmd_sensitivity,
}


def main(argv=None, defaults=None) -> int:
    """Run ``clutchjax`` with the arguments ``argv`` (default: ``sys.argv[1:]``) in this
    process; returns the exit status (0, 1 for a failed self-check, 2 for bad input, 130
    for an interrupt). ``defaults`` (command -> {option dest: value}) replaces option
    defaults (see :func:`_build_parser`). float64 is switched on here, once, after the
    arguments are parsed and before any command runs, and so is the persistent compilation
    cache (:func:`enable_cache`) for every command that runs the model, unless ``--no-cache``."""
    argv = sys.argv[1:] if argv is None else list(argv)

    def dispatch():
        args = _build_parser(defaults).parse_args(argv)
        x64_before = enable_x64()
        runs_model = args.command != "params" and not getattr(args, "print_example", False)
        if runs_model and not args.no_cache:
            enable_cache()
        if args.command == "doctor":
            return _cmd_doctor(args, x64_before)
        return _COMMANDS[args.command](args)

    return guarded(dispatch, "clutchjax", interrupt_note(_command_name(argv)))


def _wait_for_sigint(note):
    """The SIGINT watcher: a thread of its own, so that Ctrl-C is honoured at once even
    while the main thread is inside XLA (compiling or running), where a Python signal
    handler would wait for the call to return, and where unwinding the interpreter around
    a running compilation crashed (exit 139). It removes the temporary files and folders
    of writes in progress, prints one line and ends the process with status 130."""
    signal.sigwait({signal.SIGINT})
    try:
        files = sys.modules.get("clutchjax.files")  # not loaded: nothing is being written (and no import to wait for)
        if files is not None:
            files.remove_inflight()
    except Exception:  # noqa: BLE001 - exiting regardless; a leftover temporary is removed by the next run
        pass
    try:
        os.write(2, (note + "\n").encode())
    finally:
        os._exit(130)


def _one_line_warning(message, category, filename, lineno, file=None, line=None):
    text = str(message)
    if "persistent compilation cache" in text:  # JAX's, on an entry it cannot read (cut short by a crash) or write
        from .compile_cache import cache_dir

        text += f" (compiled afresh; the cache folder {cache_dir()} is safe to delete, --no-cache runs without it)"
    print(f"clutchjax: warning: {text}".replace("\n", " "), file=sys.stderr)


def run() -> None:
    """The ``clutchjax`` command: :func:`main` with the process-wide behaviour of a command
    line tool, which the library never sets on import. SIGINT at any moment ends with one
    line and exit status 130; a closed stdout (``clutchjax params | head -1``) ends quietly
    (the default SIGPIPE action); warnings are one line each."""
    import warnings

    argv = sys.argv[1:]
    note = interrupt_note(_command_name(argv))
    signal.signal(signal.SIGPIPE, signal.SIG_DFL)
    # Blocked in this thread before any other starts (XLA's threads inherit the mask), so
    # that only the watcher receives it.
    signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    threading.Thread(target=_wait_for_sigint, args=(note,), name="clutchjax-sigint", daemon=True).start()
    warnings.showwarning = _one_line_warning
    code = main(argv)
    sys.stdout.flush()
    sys.exit(code)


if __name__ == "__main__":
    run()
