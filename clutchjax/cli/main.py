"""Command line: ``clutchjax params``, ``simulate``, ``cycle``, ``reproduce``, ``calibrate``,
``optimize``, ``sweep``, ``sensitivity``, ``plot`` and ``doctor``.

Bad input of any kind ends with exit status 2 and one line on stderr, ``clutchjax <command>:
error: <message>`` (the parser's errors and the library's alike), before any computation and
without traceback; an interrupt with status 130 and one line. Every command that runs one
profile takes ``--strategy NAME | --profile FILE`` (default: the sigmoid strategy); every
command that runs the model takes the same run options (:func:`_add_run_options`, read by
:func:`_run_params` and :func:`_run_config`); stdout holds only the table or, with ``--json``,
the JSON (:func:`_json_value`: counts as integers, NaN as null); progress and the compiling
lines go to stderr. What every command-line entry point shares (the
``clutchjax`` command and the scripts of the repository's ``optimize/`` studies): the argument
parser :class:`Parser`, the error handling :func:`guarded`, the interrupt notes
:func:`interrupt_note`, and :func:`enable_x64` and :func:`enable_cache`, called once per entry
point (the second skipped with ``--no-cache``).
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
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


class _Exit(SystemExit):
    """argparse is done (``--help``, ``--version``): :func:`guarded` returns its status
    (outside it, it is the ``SystemExit`` argparse would raise)."""


class Parser(argparse.ArgumentParser):
    """argparse whose errors raise :class:`UsageError` (one line, ``prog: error: ...``)
    instead of printing the usage and exiting, so that :func:`guarded` reports them; its
    ``--help`` and ``--version`` end with a status :func:`guarded` returns, not an exit."""

    def error(self, message):
        raise UsageError(f"{self.prog}: error: {message}")

    def exit(self, status=0, message=None):
        if message:
            _error_line(message.rstrip("\n"))
        raise _Exit(status)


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
    """Turn on the persistent compilation cache (:func:`clutchjax.io.compile_cache.enable_compilation_cache`:
    ``$CLUTCHJAX_CACHE_DIR``, else ``$XDG_CACHE_HOME/clutchjax/jax-cache``, else
    ``~/.cache/clutchjax/jax-cache``), so that a command compiles only what no earlier run
    compiled. Every entry point that runs the model calls this once, unless ``--no-cache``;
    returns the folder, or ``None`` when the cache stays off (``CLUTCHJAX_NO_CACHE``, or a
    folder that cannot be written: one warning)."""
    from ..io.compile_cache import enable_compilation_cache

    return enable_compilation_cache()


def _error_line(text: str) -> None:
    print(text.replace("\n", " "), file=sys.stderr)


def guarded(body, prog: str = "clutchjax", interrupted: str = "clutchjax: interrupted") -> int:
    """``body()`` (which returns an exit status) under the command line's error handling: a
    :class:`UsageError`, a :class:`~clutchjax.model.params.ParameterError` (bad input) or an
    ``OSError`` (a file that cannot be read or written) prints one line on stderr
    (``prog: error: ...``) and gives status 2; ``KeyboardInterrupt`` prints ``interrupted``
    and gives 130."""
    from ..model.params import ParameterError

    try:
        return body()
    except _Exit as e:
        return e.code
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
    from ..sim.limits import check_step_option
    from ..model.params import ParameterError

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
_FORCE_HELP = "recompute: write into an existing --out folder, discarding every result stored there (chunks and outputs)"
_RESUME_HELP = (
    "reuse: continue an interrupted run in an existing --out folder from the stored results that are verifiably this run's "
    "(same inputs, code and checksum); recompute the rest"
)
_JSON_HELP = "print one JSON object on stdout instead of a table (progress and notes stay on stderr)"
DEFAULT_STRATEGY = "sigmoid"


class _HelpFormatter(argparse.HelpFormatter):
    """Wide enough for the long option texts (argparse wraps at the terminal's width)."""

    def __init__(self, prog):
        super().__init__(prog, max_help_position=32)


def _version() -> str:
    from ..io.version import package_version

    return f"clutchjax {package_version()}"


def _build_parser(defaults=None):
    """The ``clutchjax`` parser; ``defaults`` (command -> {option dest: value}) replaces
    option defaults of subcommands (the ``optimize/`` studies point ``--out`` at their
    committed results)."""
    parser = Parser(prog="clutchjax", description="Differentiable dry friction clutch engagement model (JAX).", formatter_class=_HelpFormatter)
    parser.add_argument("--version", action="version", version=_version(), help="print the version (clutchjax X.Y.Z) and exit")
    parser.add_argument("--no-cache", action="store_true", help=_NO_CACHE_HELP)
    sub = parser.add_subparsers(dest="command", required=True, parser_class=Parser, metavar="command")

    def add_params(sub):
        p = sub.add_parser("params", help="print the default parameters (TOML, or JSON with --format json)", formatter_class=_HelpFormatter)
        p.add_argument(
            "--format", choices=("toml", "json"), default="toml", help="output format: toml (with each value's unit and source) or json (default toml)"
        )
        p.add_argument("--params", metavar="FILE", help="print this parameter file merged over the defaults instead (default: the built-in set)")
        return p

    commands = {
        "params": add_params,
        "simulate": _add_simulate,
        "cycle": _add_cycle,
        "reproduce": _add_reproduce,
        "calibrate": _add_calibrate,
        "optimize": _add_optimize,
        "sweep": _add_sweep,
        "doctor": lambda sub: sub.add_parser(
            "doctor", help="print versions, devices and precision, and run a short self-check (for bug reports)", formatter_class=_HelpFormatter
        ),
        "sensitivity": _add_sensitivity,
        "plot": _add_plot,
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


def _add_profile_options(p, controller=False):
    """``--strategy NAME | --profile FILE`` (one of them; neither: the sigmoid strategy),
    and ``--controller FILE`` as a third choice where ``controller``."""
    from ..model.pressure import STRATEGIES

    g = p.add_mutually_exclusive_group()
    g.add_argument(
        "--strategy",
        choices=tuple(STRATEGIES),
        default=None,
        help=f"pressure loading strategy of paper Eq. 20: {', '.join(STRATEGIES)} (default {DEFAULT_STRATEGY})",
    )
    g.add_argument("--profile", metavar="FILE", help="pressure profile file (JSON, e.g. from clutchjax optimize) instead of --strategy (default: none)")
    if controller:
        g.add_argument(
            "--controller",
            metavar="FILE",
            help="controller file (JSON, from clutchjax optimize --controller): its actuator and feedback drive the plates "
            "instead of --strategy (default: none)",
        )


def _add_run_options(p, *, speed=True, t_end="3", grid="401 x 61", grid_note="", params_help=None):
    """The options that mean the same on every command that runs the model: ``--params``,
    ``--engine``, ``--dt``, ``--t-end`` (unless ``t_end`` is None: the command's cases fix
    their length), ``--n-radial``, ``--n-axial`` (unless ``grid`` is None; ``grid`` is the
    command's default grid, ``grid_note`` what the options do there) and ``--speed-rpm``
    (one input speed, where ``speed``). :func:`_run_params` and :func:`_run_config` read them."""
    from ..model.params import ENGINE_MODELS

    p.add_argument("--params", metavar="FILE", help=params_help or "parameter file (.toml or .json) over the defaults (default: the built-in calibrated set)")
    if speed:
        p.add_argument(
            "--speed-rpm", type=_positive_float("--speed-rpm"), default=None, metavar="RPM", help="input speed [r/min] (default: the parameter set's, 6000)"
        )
    p.add_argument("--engine", choices=ENGINE_MODELS, default=None, help=f"engine model: {' or '.join(ENGINE_MODELS)} (default: the parameter set's, governed)")
    p.add_argument("--dt", type=_step_option, default=None, metavar="SECONDS", help=_DT_HELP)
    if t_end is not None:
        p.add_argument(
            "--t-end", type=_positive_float("--t-end"), default=None, metavar="SECONDS", help=f"simulated duration of each run [s] (default {t_end})"
        )
    if grid is not None:
        nr, nz = (g.strip() for g in grid.split("x"))
        note = f"; {grid_note}" if grid_note else ""
        p.add_argument("--n-radial", type=int, default=None, metavar="N", help=f"thermal grid nodes in r (default {nr}{note})")
        p.add_argument("--n-axial", type=int, default=None, metavar="N", help=f"thermal grid nodes in z (default {nz}{note})")


def _add_out_options(p, prefix, what):
    """``--out DIR`` and ``--force | --resume`` of a command that stores resumable results."""
    p.add_argument("--out", metavar="DIR", default=None, help=f"{what} (default: {prefix})")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--force", action="store_true", help=_FORCE_HELP)
    g.add_argument("--resume", action="store_true", help=_RESUME_HELP)


def _add_simulate(sub):
    s = sub.add_parser("simulate", help="simulate one engagement and print its metrics", formatter_class=_HelpFormatter)
    _add_profile_options(s, controller=True)
    _add_run_options(s)
    s.add_argument("--no-thermal", action="store_true", help="skip the friction disc's temperature field (driveline only)")
    s.add_argument(
        "--thermal-dt", type=_positive_float("--thermal-dt"), default=None, metavar="SECONDS", help="thermal step [s] (default: the largest stable one)"
    )
    s.add_argument("--initial-state", metavar="FILE", help="start from this saved state (from --save-state) (default: the steady pre-engagement state)")
    s.add_argument(
        "--save-state", metavar="FILE", help="write the state at t_end (speeds, twists, the temperature field) to FILE (.npz) (default: not written)"
    )
    s.add_argument("--out", metavar="DIR", default=None, help="write the run (histories, metrics, inputs) into the folder DIR (default: not written)")
    s.add_argument("--mat", action="store_true", help="with --out: also write a MATLAB .mat file")
    s.add_argument("--force", action="store_true", help="with --out: overwrite an existing, non-empty folder")
    s.add_argument("--json", action="store_true", help=_JSON_HELP)
    return s


def _add_cycle(sub):
    c = sub.add_parser(
        "cycle",
        help="run a duty cycle (engagements, holds, releases, coasts) with the state carried through, temperature fade and wear",
        description="Run the phases of a schedule file in order, each from the state the last one ended in. "
        "Without --schedule, the built-in example: three sigmoid engagements at 6000 r/min, each held 2 s, released, then a 60 s coast. "
        "Temperature fade (the two-way μ(T) coupling) is on unless the schedule says fade = false. "
        "The schedule sets each phase's duration and speed: cycle has no --t-end or --speed-rpm.",
        formatter_class=_HelpFormatter,
    )
    c.add_argument("--schedule", metavar="FILE", help="schedule file (TOML, [[phase]] tables; default: the built-in example, see --print-example)")
    c.add_argument("--print-example", action="store_true", help="print the built-in example schedule as TOML and exit")
    _add_run_options(c, speed=False, t_end=None)
    c.add_argument("--no-thermal", action="store_true", help="skip the temperature field (driveline only; no fade)")
    c.add_argument("--coast-dt", type=_positive_float("--coast-dt"), default=None, metavar="SECONDS", help="cool-down step of the coasts [s] (default 0.1)")
    c.add_argument("--out", metavar="DIR", help="write the tables, histories and figures, and one resumable record per phase, into DIR (default: not written)")
    g = c.add_mutually_exclusive_group()
    g.add_argument("--resume", action="store_true", help="reuse: continue the run stored in --out DIR after its last finished phase")
    g.add_argument("--force", action="store_true", help="recompute: overwrite an existing --out DIR, discarding its stored phases")
    c.add_argument("--json", action="store_true", help=_JSON_HELP)
    return c


def _add_reproduce(sub):
    r = sub.add_parser(
        "reproduce",
        help="run the paper's cases; write Table 2, every reported number beside ours, Figures 6-11",
        description="The paper's Section 3.2 sigmoid case and its four strategies of Section 4.1 at 6000 r/min, 3 s each (the figures need the 3 s: "
        "reproduce has no --t-end or --speed-rpm).",
        formatter_class=_HelpFormatter,
    )
    r.add_argument("--out", metavar="DIR", default=None, help="output folder (default: a new clutchjax-reproduce-<time> folder)")
    r.add_argument("--force", action="store_true", help="overwrite: write into an existing --out folder, replacing its files")
    _add_run_options(r, speed=False, t_end=None)
    r.add_argument("--json", action="store_true", help=_JSON_HELP)
    return r


def _add_calibrate(sub):
    from ..studies.calibration import DEFAULT_OUT, TARGETS_OUT

    c = sub.add_parser(
        "calibrate",
        help="fit parameters to measured targets with uncertainties (--targets), or to the numbers the paper reports (resumable)",
        description="With --targets FILE: a weighted least-squares fit (χ² in the targets' σ units) of the --free parameters to your measurements, "
        "with the posterior uncertainty of each parameter, what the data determine, and a posterior file for sweep --posterior (docs/CALIBRATION.md). "
        "Without it: the bounded gradient fit of the parameters the paper does not state to the numbers it reports, on the paper's cases "
        "(3 s each, 6000 r/min: calibrate has no --t-end or --speed-rpm). A rerun with the same settings resumes from the checkpoint in --out.",
        formatter_class=_HelpFormatter,
    )
    out_help = (
        f"output folder: checkpoint, fitted parameters, report (default ./{DEFAULT_OUT}; with --targets ./{TARGETS_OUT}); "
        "a rerun with the same settings resumes there"
    )
    c.add_argument("--out", type=Path, default=None, help=out_help)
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
    c.add_argument("--steps", type=int, default=None, help="Adam steps (default 150; 60 with --targets)")
    c.add_argument(
        "--lm", type=_count_option("--lm", lo=0), default=30, metavar="N", help="with --targets: Levenberg-Marquardt iterations after Adam (default 30)"
    )
    c.add_argument("--lr", type=float, default=0.05, help="adam learning rate in the unconstrained space (default 0.05)")
    c.add_argument("--restart", action="store_true", help="ignore an existing checkpoint and start afresh")
    _add_run_options(
        c,
        speed=False,
        t_end=None,
        grid="101 x 61",
        grid_note="the fit's own grid",
        params_help="starting parameter file (default: the package's calibration_start.toml, a first fit from estimates)",
    )
    c.add_argument("--json", action="store_true", help=_JSON_HELP)
    return c


def _float(text):
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None


def _add_optimize(sub):
    from ..studies.profile_optimization import DEFAULT_OUT, Settings
    from ..studies.robust import RobustSettings

    d, r = Settings(), RobustSettings()
    o = sub.add_parser(
        "optimize",
        help="optimise the pressure profile against each of the paper's four strategies",
        description="Optimise a pressure profile against each of the paper's four strategies (friction work, jerk and peak temperature at once). "
        "The optimisation runs on its own reduced thermal grid (21 x 61, 2 s) and the result is evaluated on the full one (401 x 61, 3 s): "
        "optimize has no grid or --t-end options. A rerun with the same settings resumes from the checkpoint in --out.",
        formatter_class=_HelpFormatter,
    )
    o.add_argument("--family", default=d.family, help=f"profile family: bernstein or monotone (default {d.family})")
    o.add_argument("--knots", type=int, default=None, help=f"profile parameters K (default {d.knots}; with --controller {r.knots})")
    o.add_argument("--steps", type=int, default=None, help=f"optimiser steps (default {d.steps}; with --controller {r.steps})")
    o.add_argument("--optimizer", default=d.optimizer, help=f"optimiser: adam or lbfgs (default {d.optimizer})")
    o.add_argument("--lr", type=_float, default=None, help=f"adam learning rate (default {d.lr}; with --controller {r.lr})")
    o.add_argument("--temperature-limit", type=_float, default=d.temperature_limit_C, help=f"peak temperature limit [°C] (default {d.temperature_limit_C:g})")
    o.add_argument("--torque-cap", type=_float, default=d.torque_cap_Nm, help="peak friction torque cap [N·m] (default: none)")
    o.add_argument("--rate-limit", type=_float, default=d.rate_limit_Pa_s, help="actuator limit on dP/dt [Pa/s] (default: none)")
    o.add_argument(
        "--patience",
        type=int,
        default=None,
        help=f"stop after this many steps without improvement (default {d.patience}; with --controller {r.patience})",
    )
    o.add_argument("--checkpoint-every", type=int, default=d.checkpoint_every, help=f"steps between checkpoints (default {d.checkpoint_every})")
    _add_run_options(o, speed=False, t_end=None, grid=None)
    o.add_argument(
        "--out",
        type=Path,
        default=None,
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
        "--samples", type=_count_option("--samples"), default=r.samples, metavar="K", help=f"training clutches per batch with --robust (default {r.samples})"
    )
    g.add_argument(
        "--mc-samples",
        type=_count_option("--mc-samples", 2),
        default=r.mc_samples,
        metavar="N",
        help=f"held-out clutches of the Monte Carlo (default {r.mc_samples})",
    )
    g.add_argument("--seed", type=_count_option("--seed", 0), default=r.seed, help=f"random seed of the training and held-out draws (default {r.seed})")
    g.add_argument("--statistic", choices=STATISTICS, default=r.statistic, help=f"statistic of W_f and jerk over the batch (default {r.statistic})")
    g.add_argument("--kappa", type=_float, default=r.kappa, help=f"kappa of mean-std, in [0, 10] (default {r.kappa:g})")
    g.add_argument("--cvar-level", type=_float, default=r.cvar_level, help=f"level alpha of cvar, in (0, 1) (default {r.cvar_level:g})")
    g.add_argument(
        "--quantile",
        type=_float,
        default=r.quantile,
        help=f"quantile at which the deadline and the temperature limit hold, in [0.5, 1] (default {r.quantile:g})",
    )
    g.add_argument("--deadline", type=_float, default=r.deadline_s, metavar="SECONDS", help=f"lock-up deadline [s], in (0.3, 10] (default {r.deadline_s:g})")
    g.add_argument(
        "--actuator-tau",
        type=_float,
        default=ACTUATOR_TIME_CONSTANT_S,
        metavar="SECONDS",
        help=f"actuator time constant [s], in [0, 1] (default {ACTUATOR_TIME_CONSTANT_S:g}, an engineering estimate)",
    )
    g.add_argument(
        "--actuator-rate",
        type=_float,
        default=ACTUATOR_RATE_LIMIT_PA_S,
        metavar="PA_S",
        help=f"actuator rate limit [Pa/s], in [1000, inf] (default {ACTUATOR_RATE_LIMIT_PA_S:g}, an engineering estimate; inf: none)",
    )
    g.add_argument("--full-grid", action="store_true", help="evaluate on the default 401 x 61 grid (slower) instead of 21 x 61")


def _add_sweep(sub):
    w = sub.add_parser("sweep", help="simulate a range of input speeds in one batched call", formatter_class=_HelpFormatter)
    w.add_argument("--speed-rpm", required=True, metavar="START:STOP:STEP", help="inclusive range of input speeds [r/min], e.g. 1500:6000:500 (required)")
    _add_profile_options(w)
    _add_run_options(w, speed=False)
    w.add_argument("--no-thermal", action="store_true", help="skip the friction disc's temperature field (driveline only)")
    w.add_argument("--chunk", type=_count_option("--chunk"), default=16, metavar="N", help="samples per compiled call (default 16; never more than the speeds)")
    w.add_argument(
        "--posterior",
        metavar="FILE",
        default=None,
        help="posterior.json from clutchjax calibrate --targets --out: run at its fitted parameters and add error bands "
        "(linearised and sampled) to the table, sweep.csv and the figure; not with --params (default: no bands)",
    )
    w.add_argument(
        "--samples", type=_count_option("--samples", lo=2), default=32, metavar="N", help="with --posterior: posterior draws for the sampled bands (default 32)"
    )
    w.add_argument("--seed", type=_count_option("--seed", lo=0), default=0, help="with --posterior: seed of the posterior draws (default 0)")
    w.add_argument("--json", action="store_true", help="print a JSON list of per-speed objects instead of a table")
    _add_out_options(w, "not written", "write sweep.csv and figures; per-chunk results there let --resume continue an interrupted run")
    return w


def _spread_option(text):
    """``--spread``: a relative spread in (0, 0.5]."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--spread = {text!r} is not a number") from None
    if not (math.isfinite(value) and 0 < value <= 0.5):
        raise argparse.ArgumentTypeError(f"--spread = {text} is outside the valid range (0, 0.5]")
    return value


SENSITIVITY_GRID = (101, 16)


def _add_sensitivity(sub):
    n = sub.add_parser(
        "sensitivity",
        help="elasticities (reverse mode) and Sobol' indices (batched) of the main metrics",
        description="Local elasticities of the main metrics (one reverse-mode pass each) and global Sobol' indices over ranges around the "
        "parameter set (--spread, or a --ranges file), on a reduced thermal grid (101 x 16 unless --n-radial/--n-axial say otherwise).",
        formatter_class=_HelpFormatter,
    )
    _add_profile_options(n)
    _add_run_options(n, grid=f"{SENSITIVITY_GRID[0]} x {SENSITIVITY_GRID[1]}", grid_note="sensitivity's own reduced grid; the option replaces it")
    n.add_argument("--samples", type=_count_option("--samples", 8), default=128, metavar="N", help="Sobol' base samples N (runs: N·(d + 2)) (default 128)")
    g = n.add_mutually_exclusive_group()
    g.add_argument(
        "--spread", type=_spread_option, default=None, metavar="FRACTION", help="relative spread of each parameter around the set, in (0, 0.5] (default 0.1)"
    )
    g.add_argument("--ranges", metavar="FILE", help="TOML file of the parameters' ranges instead of --spread (default: none)")
    n.add_argument("--json", action="store_true", help=_JSON_HELP)
    _add_out_options(n, "a new clutchjax-sensitivity-<time> folder", "output folder: tables, indices, figures and the resumable stored runs")
    return n


def _add_plot(sub):
    p = sub.add_parser(
        "plot",
        help="plot variables of runs written by clutchjax simulate --out",
        description="Arguments that are folders holding a run.json are runs (from clutchjax simulate --out DIR); the others are the names of "
        "the variables to plot (--list shows them). Nothing is simulated.",
        formatter_class=_HelpFormatter,
    )
    p.add_argument("items", nargs="*", metavar="RUN|VAR", help="run folders, then variable names (default: none)")
    p.add_argument("--png", metavar="FILE", default=None, help="the figure's file (default: <first run>/plot_<var1>[_<var2>...].png)")
    p.add_argument("--list", action="store_true", help="print the plottable variables of the runs (name and unit) and exit")
    return p


def _cmd_params(args):
    from ..io.files import load_params, params_to_json, params_to_toml
    from ..model.params import default_params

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


def _run_params(args, base=None):
    """The parameter set of a command that runs the model: ``--params`` over the defaults
    (or over ``base``'s file when given), with ``--speed-rpm`` (a number: one speed) and
    ``--engine`` applied, validated."""
    from ..io.files import load_params
    from ..model.params import ParameterError, default_params, validate

    if args.params:
        params = load_params(args.params)
    else:
        params = load_params(base) if base is not None else default_params()
    engine = params.engine
    speed = getattr(args, "speed_rpm", None)
    if isinstance(speed, float):
        if speed > _MAX_SPEED_RPM():
            raise ParameterError(f"--speed-rpm = {speed:g} is outside the valid range (0, {_MAX_SPEED_RPM():g}] r/min")
        engine = dataclasses.replace(engine, speed_rpm=speed)
    if getattr(args, "engine", None) is not None:
        engine = dataclasses.replace(engine, model=args.engine)
    return validate(dataclasses.replace(params, engine=engine))


def _run_config(args, base_config, params):
    """``base_config`` (the command's own configuration) with the run options applied, the
    same way on every command: ``--dt`` (or the step ``params`` needs), ``--t-end``,
    ``--n-radial``, ``--n-axial``, ``--thermal-dt``, ``--no-thermal`` where the command
    has them; one run of it checked to fit in memory before the thermal plan builds the grid."""
    from ..sim import limits

    dt = _chosen_step(params, getattr(args, "dt", None))
    options = (("t_end_s", "t_end"), ("n_radial", "n_radial"), ("n_axial", "n_axial"), ("thermal_dt_s", "thermal_dt"))
    overrides = {field: getattr(args, dest) for field, dest in options if getattr(args, dest, None) is not None}
    if getattr(args, "no_thermal", False):
        overrides["thermal"] = False
    config = dataclasses.replace(base_config, **overrides, dt_s=dt, save_dt_s=max(base_config.save_dt_s, dt))
    limits.check_grid(config, grid_option="--n-radial", duration_option="--t-end")
    return config


def _run_profile(args):
    """The pressure profile of ``--profile FILE`` or ``--strategy NAME`` (default sigmoid)."""
    from ..io.files import load_profile
    from ..model.pressure import strategy

    if getattr(args, "controller", None):
        from ..model.control import load_controller

        return load_controller(args.controller)
    return load_profile(args.profile) if args.profile else strategy(args.strategy or DEFAULT_STRATEGY)


def _profile_label(args) -> str:
    if getattr(args, "controller", None):
        return f"controller {args.controller}"
    return f"profile {args.profile}" if args.profile else f"strategy {args.strategy or DEFAULT_STRATEGY}"


def _simulate_inputs(args):
    """The parameters, configuration, profile and initial state of ``clutchjax simulate``,
    each checked before any work (the step against the shafts when the Simulation is
    built): ``(params, config, profile, start)``."""
    from ..model.config import SimConfig
    from ..model.params import ParameterError
    from ..model.state import check_state, load_state

    params = _run_params(args)
    config = _run_config(args, SimConfig(), params)
    profile = _run_profile(args)
    if args.save_state and not Path(args.save_state).resolve().parent.is_dir():
        raise ParameterError(f"--save-state {args.save_state}: the folder {Path(args.save_state).resolve().parent} does not exist")
    start = load_state(args.initial_state) if args.initial_state else None
    if start is not None:
        check_state(start, config, name=f"--initial-state {args.initial_state}")
    if getattr(args, "out", None):
        _check_run_folder(args.out, args.force)
    elif getattr(args, "mat", False) or getattr(args, "force", False):
        raise ParameterError(f"{'--mat' if args.mat else '--force'} needs --out DIR")
    return params, config, profile, start


def _check_run_folder(out, force):
    """``simulate --out DIR``, before the run: DIR's parent exists, DIR is not a file, and
    an existing, non-empty DIR needs ``--force``. Nothing is created here."""
    from ..io.files import output_folder

    output_folder(out, force, "clutchjax-simulate", "use --force to overwrite it", empty_ok=True)


def _print_simulate(args, out, config, plan):
    """The table ``clutchjax simulate`` prints without ``--json``."""
    grid = f", thermal grid {config.n_radial} x {config.n_axial}, thermal dt {plan.dt_s:g} s" if config.thermal else ", no thermal field"
    print(
        f"clutchjax simulate: {_profile_label(args)}, "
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
    if out.get("out"):
        print(f"  run written to {out['out']}/")


# Counts among the metrics and summaries the commands print: whole numbers in JSON, even
# where the library hands them over as floats (Result.metrics_dict makes every number a float).
_COUNT_KEYS = frozenset(
    {"thermal_steps", "thermal_node_updates", "n_radial", "n_axial", "runs", "n", "samples", "chunks", "chunk_length", "padding", "steps", "within_5pct"}
)


def _json_value(value, key=None):
    """``value`` ready for ``json.dumps``: dicts and lists walked, a float under one of the
    count keys (:data:`_COUNT_KEYS`) that is a whole number written as an int, NumPy scalars
    and arrays made plain, NaN and infinities as None (invalid JSON otherwise)."""
    import numpy as np

    if isinstance(value, dict):
        return {k: _json_value(v, k) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_value(v, key) for v in value]
    if isinstance(value, np.ndarray):
        return _json_value(value.tolist(), key)
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float):
        if not math.isfinite(value):
            return None
        if key in _COUNT_KEYS and value.is_integer():
            return int(value)
    if isinstance(value, Path):
        return str(value)
    return value


def _print_json(value) -> None:
    print(json.dumps(_json_value(value)))


class _Compiling:
    """The stderr lines around a command's first compilation: ``clutchjax <command>:
    compiling ...`` before it, ``clutchjax <command>: compiled in 12.3 s`` after it (stdout
    stays clean for ``--json``)."""

    def __init__(self, command, what="the model"):
        self.command, self.what = command, what

    def __enter__(self):
        _progress(f"clutchjax {self.command}: compiling {self.what}...")
        self.t0 = time.perf_counter()
        return self

    def __exit__(self, kind, value, tb):
        self.elapsed = time.perf_counter() - self.t0
        if kind is None:
            _progress(f"clutchjax {self.command}: compiled in {self.elapsed:.1f} s")
        return False


def _first_line_before(progress, line):
    """``progress`` that prints ``line`` before its first message (a command's compiling line
    where the library checks its inputs before it reports anything)."""
    pending = [line]

    def say(message):
        while pending:
            progress(pending.pop())
        progress(message)

    return say


def _command_line(args) -> str:
    """The command line that is running, as a shell would take it (stored with the results)."""
    import shlex

    return shlex.join(["clutchjax", *getattr(args, "argv", [args.command])])


def _cmd_simulate(args):
    import jax

    from ..sim import limits
    from ..model.params import ParameterError
    from ..sim.simulate import Simulation
    from ..model.state import save_state

    params, config, profile, start = _simulate_inputs(args)
    sim = Simulation(params, config)
    step_option = "--thermal-dt" if args.thermal_dt is not None else None
    limits.check_budget(config, sim.plan, step_option=step_option, grid_option="--n-radial", duration_option="--t-end")
    if args.out:
        from ..io.export import write_run  # the writer is there before the run starts
    with _Compiling("simulate") as compiling:
        run = sim.compile(profile, initial_state=start)
    t1 = time.perf_counter()
    result = jax.block_until_ready(run(profile, initial_state=start))
    t2 = time.perf_counter()
    metrics = result.metrics_dict()
    if not metrics["finite"]:
        raise ParameterError("the simulation produced non-finite values; check the parameters and the time step")
    if args.save_state:
        save_state(result.final_state, args.save_state)
    written = None
    if args.out:
        written = write_run(
            Path(args.out),
            result,
            params=params,
            profile=profile,
            config=config,
            initial_state=start,
            mat=args.mat,
            force=args.force,
            metadata={"command": _command_line(args)},
        )
    out = {
        "strategy": None if args.profile or args.controller else (args.strategy or DEFAULT_STRATEGY),
        "profile_file": args.profile,
        "controller_file": args.controller,
        "initial_state_file": args.initial_state,
        "final_state_file": args.save_state,
        "speed_rpm": float(params.engine.speed_rpm),
        "engine_model": params.engine.model,
        "dt_s": config.dt_s,
        "t_end_s": config.t_end_s,
        **metrics,
        "compile_time_s": compiling.elapsed,
        "run_time_s": t2 - t1,
    }
    if args.out:
        out["out"] = str(written if isinstance(written, (str, os.PathLike)) else args.out)
    if args.json:
        _print_json(out)
    else:
        _print_simulate(args, out, config, sim.plan)
    return 0


def _cmd_cycle(args):
    import jax
    import numpy as np

    from ..sim import limits
    from ..model.config import SimConfig
    from ..studies.cycle import Cycle, CycleConfig
    from ..report.cycle_outputs import load_phases, run_identity, save_phase, summary_dict, write_cycle_outputs
    from ..model.params import ParameterError
    from ..studies.schedule import example_schedule, load_schedule, schedule_to_toml

    if args.print_example:
        print(schedule_to_toml(example_schedule()), end="")
        return 0
    schedule = load_schedule(args.schedule) if args.schedule else example_schedule()
    params = _run_params(args)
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
        _print_json(summary)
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
    from ..model.config import SimConfig
    from ..studies.reproduce import reproduce

    params = _run_params(args)
    config = _run_config(args, SimConfig(), params)
    if args.out:  # refused before the compiling line (reproduce checks it again, and creates it)
        from ..io.files import output_folder

        output_folder(args.out, args.force, "clutchjax-reproduce")
    _progress("clutchjax reproduce: compiling and running the paper's cases (the first case compiles)...")
    s = reproduce(args.out, args.force, params, config)
    if args.json:
        _print_json(s)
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


def _MAX_SPEED_RPM():
    """The upper end of engine.speed_rpm's documented range (clutchjax/params.py)."""
    from ..model.params import parameter_ranges

    return parameter_ranges()["engine.speed_rpm"]["hi"]


_MAX_SPEEDS = 10000


def _speed_range(text):
    from ..model.params import ParameterError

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

    from ..sim.limits import runs_in_range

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
    from ..io.files import output_folder, remove_stale_temporaries
    from ..model.params import ParameterError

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
    from ..io.batch import clear_chunks

    for name in names:
        (out / name).unlink(missing_ok=True)
    if chunks:
        clear_chunks(out / "chunks")


def _chosen_step(params, dt):
    """The driveline step that ``--dt`` gives or the parameter set needs (stderr says which
    and why when it is not the default)."""
    from ..sim.limits import choose_step

    dt, note = choose_step(params, dt)
    if note:
        print(f"clutchjax: note: {note}", file=sys.stderr)
    return dt


def _with_band(row, key):
    """A sweep table cell: the value, and ± the sampled (or linearised) posterior std when the row has one."""
    if row[key] is None:
        return "n/a"
    std = row.get(f"{key}_std_sampled", row.get(f"{key}_std_linear"))
    return format(row[key], ".6g") + ("" if std is None else f" ± {std:.2g}")


def _sweep_posterior(args):
    """The posterior of ``sweep --posterior`` (checked: its own checksum and consistency), or None."""
    from ..model.params import ParameterError
    from ..studies.posterior import load_posterior

    if args.posterior is None:
        for name in ("samples", "seed"):
            if getattr(args, name) != {"samples": 32, "seed": 0}[name]:
                raise ParameterError(f"--{name} needs --posterior FILE")
        return None
    if args.params:
        raise ParameterError("--posterior carries its fitted parameter set; do not give --params with it")
    posterior = load_posterior(args.posterior)
    if "engine.speed_rpm" in posterior.paths:
        raise ParameterError(f"--posterior {args.posterior}: engine.speed_rpm is one of its free parameters, which a speed sweep sets")
    if not posterior.identifiable:
        raise ParameterError(f"--posterior {args.posterior}: the fit was not identifiable, so it has no bands to give; see its report.md")
    return posterior


def _with_run_options(args, params):
    """``params`` with ``--engine`` applied, validated (the posterior's set in place of --params)."""
    from ..model.params import validate

    if getattr(args, "engine", None) is not None:
        params = dataclasses.replace(params, engine=dataclasses.replace(params.engine, model=args.engine))
    return validate(params)


def _cmd_sweep(args):
    from ..report import plots
    from ..io.batch import run_batch
    from ..model.config import SimConfig
    from ..io.files import atomic_write_text

    speeds = _speed_range(args.speed_rpm)
    posterior = _sweep_posterior(args)
    params = _run_params(args) if posterior is None else _with_run_options(args, posterior.params)
    config = _run_config(args, SimConfig(snapshot_times_s=()), params)
    profile = _run_profile(args)
    label = args.profile or args.strategy or DEFAULT_STRATEGY
    out = _out_folder(args.out, args.force, args.resume, "clutchjax-sweep") if (args.out or args.force or args.resume) else None
    progress = lambda m: print(m, file=sys.stderr, flush=True)  # noqa: E731

    def on_start():  # every input checked: nothing was refused
        if out is not None:
            _clear_outputs(out, ("sweep.csv", "sweep.png"), chunks=args.force)
        progress(f"clutchjax sweep: {speeds.size} speeds; the first chunk compiles the batched model...")

    res = run_batch(
        params,
        profile,
        config,
        {"engine.speed_rpm": speeds},
        args.chunk,
        out=None if out is None else out / "chunks",
        progress=progress,
        chunk_option="--chunk",
        runs_option="--speed-rpm",
        on_start=on_start,
    )
    if res.compile_time_s > 0:  # nothing compiled when every chunk was reused (--resume)
        progress(f"clutchjax sweep: compiled in {res.compile_time_s:.1f} s")
    rows = []
    for row in res.rows():
        rows.append(
            {
                "strategy": None if args.profile else label,
                "profile_file": args.profile,
                "speed_rpm": row.pop("engine.speed_rpm"),
                "engine_model": params.engine.model,
                "dt_s": config.dt_s,
                "t_end_s": config.t_end_s,
                **row,
                "compile_time_s": res.compile_time_s,
                "run_time_s": res.run_time_s,
            }
        )
    bands = None
    if posterior is not None:
        from ..studies.posterior import sweep_bands

        bands = sweep_bands(
            posterior,
            profile,
            config,
            speeds,
            n_samples=args.samples,
            seed=args.seed,
            chunk=args.chunk,
            out=None if out is None else out / "posterior_chunks",
            progress=progress,
            params=params,
        )
        for i, r in enumerate(rows):
            for key, band in bands.items():
                if key != "draws":
                    r.update({f"{key}_{stat}": float(v[i]) for stat, v in band.items() if stat != "value"})
    if out is not None:
        import csv
        import io

        buf = io.StringIO()
        writer = csv.DictWriter(buf, fieldnames=list(rows[0]), lineterminator="\n")
        writer.writeheader()
        writer.writerows([{k: ("" if v is None else _json_value(v, k)) for k, v in r.items()} for r in rows])
        atomic_write_text(out / "sweep.csv", buf.getvalue())
        title = f"Speed sweep, {label} loading" + ("" if bands is None else f", posterior bands ({args.samples} draws)")
        plots.sweep(res, out / "sweep.png", title=title, bands=bands)
    if args.json:
        _print_json(rows)
    else:
        print(
            f"clutchjax sweep: {_profile_label(args)}, {speeds.size} speeds in {res.run_time_s:.2f} s (+ {res.compile_time_s:.2f} s compile)"
            + (f"; wrote {out}/sweep.csv, sweep.png" if out is not None else "")
        )
        keys = ["engagement_time_s", "friction_work_J", "peak_jerk_rad_s3"] + (["peak_temperature_C"] if config.thermal else [])
        print("  speed_rpm  locked  " + "  ".join(f"{k:>20}" for k in keys))
        for r in rows:
            print(f"  {r['speed_rpm']:9.0f}  {'yes' if r['locked'] else 'NO':>6}  " + "  ".join(f"{_with_band(r, k):>20}" for k in keys))
    return 0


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


def _cmd_sensitivity(args):
    from ..model.config import SimConfig
    from ..studies.sensitivity import sobol_budget

    params = _run_params(args)
    # The coupled model on a reduced thermal grid (stated in the outputs) keeps this to minutes.
    config = _run_config(args, SimConfig(n_radial=SENSITIVITY_GRID[0], n_axial=SENSITIVITY_GRID[1], snapshot_times_s=()), params)
    profile = _run_profile(args)
    ranges = None
    if args.ranges:
        from ..studies.sensitivity import load_ranges

        ranges = load_ranges(args.ranges, params)
    # every size checked before the elasticities' minutes of work
    sobol_budget(params, config, args.samples, ranges=ranges, runs_option="--samples", chunk_option="the Sobol' chunk (32 runs)")
    out = _out_folder(args.out, args.force, args.resume, "clutchjax-sensitivity")
    from ..report.sensitivity_outputs import run_sensitivity

    # its own checks come first: the compiling line goes with its first progress line, once they passed
    progress = _first_line_before(_progress, "clutchjax sensitivity: compiling the model for the elasticities, then the batched runs...")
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
        _print_json({"out": str(out), **summary})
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


def _out_dir(out: Path) -> Path:
    """``--out`` of a checkpointing command: a folder, new or existing (it resumes there)."""
    from ..model.params import ParameterError

    if out.exists() and not out.is_dir():
        raise ParameterError(f"--out {str(out)!r} exists and is not a folder")
    return out


def _cmd_calibrate(args):
    from ..studies import calibration
    from ..model.params import ParameterError

    if args.targets is not None:
        return _cmd_calibrate_targets(args)
    if args.free is not None:
        raise ParameterError("--free needs --targets FILE (the paper calibration fits its own 13 parameters)")
    args.steps = 150 if args.steps is None else args.steps
    if args.steps < 1:
        raise ParameterError(f"--steps = {args.steps} must be at least 1")
    if not (0 < args.lr < 10):
        raise ParameterError(f"--lr = {args.lr:g} must be in (0, 10)")
    out = _out_dir(Path(calibration.DEFAULT_OUT) if args.out is None else args.out)
    base = _run_params(args, base=calibration.START)
    config = _run_config(args, calibration.FIT_CONFIG, base)
    _progress("clutchjax calibrate: compiling the model and its gradient...")
    report = calibration.calibrate(out, args.steps, args.lr, restart=args.restart, base=base, log=_progress, config=config)
    s = report["summary_all"]
    if args.json:
        _print_json({"out": str(out), **report})
        return 0
    print(f"calibrated: median |error| {s['median_abs_error_pct']:.1f} %, worst {s['worst_abs_error_pct']:.1f} % over {s['n']} numbers")
    return 0


def _cmd_calibrate_targets(args):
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
    out = _out_dir(Path(calibration.TARGETS_OUT) if args.out is None else args.out)
    base = _run_params(args)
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
        _progress(f"clutchjax calibrate: note: [[free]] entries not selected by --free, so not fitted: {', '.join(unused)}")
    if len(free) > len(targets.measured) + sum(f.prior_mean is not None for f in free):
        _progress(
            f"clutchjax calibrate: note: {len(free)} free parameters for {len(targets.measured)} targets: "
            "the fit cannot determine them all (see the identifiability statement)"
        )
    config = _run_config(args, calibration.FIT_CONFIG, base)
    calibration.check_cases(base, targets, config)
    _progress(f"clutchjax calibrate: {len(targets.measured)} targets in {len(targets.cases)} case(s), {len(free)} free parameter(s); compiling...")
    fit = calibration.fit_targets(targets, free, base, config, steps=steps, lr=args.lr, lm_iterations=args.lm, out=out, restart=args.restart, log=_progress)
    report = write_fit(fit, out)
    _progress(f"clutchjax calibrate: wrote {out}/calibrated.toml, posterior.json, report.md, report.json, fit.png")
    if args.json:
        _print_json({"out": str(out), **report})
        return 0
    dof = report["dof"]
    dof_text = f"with {dof} spare degrees of freedom (no test of the fit)"
    if dof > 0:
        dof_text = f"over {dof} degrees of freedom (chi2/dof = {report['chi2'] / dof:.3g})"
    print(f"calibrated: chi2 = {report['chi2']:.4g} {dof_text}")
    for path, f in report["free"].items():
        std = "unbounded" if f["std"] is None else f"{f['std']:.3g}"
        print(f"  {path:36s} {f['value']:12.6g} ± {std}" + ("   AT A BOUND" if f["at_bound"] else ""))
    print(report["fit_quality"])
    for line in report["identifiability"]:
        print(line)
    return 0


def _cmd_optimize(args):
    from ..model.driveline import check_step
    from ..studies import profile_optimization as po
    from ..sim.limits import with_step

    if args.controller is not None:
        return _cmd_control(args)
    _refuse_control_options(args)
    d = po.Settings()
    for k in ("knots", "steps", "lr", "patience"):
        if getattr(args, k) is None:
            setattr(args, k, getattr(d, k))
    options = ("family", "knots", "steps", "optimizer", "lr", "temperature_limit", "torque_cap", "rate_limit")
    settings = po.validate_settings(po.Settings(*(getattr(args, k) for k in options), po.Settings.span_factor, args.patience, args.checkpoint_every))
    params = _run_params(args)
    out = _out_dir(args.out if args.out is not None else Path(po.DEFAULT_OUT))
    dt = _chosen_step(params, args.dt)
    opt_config, final_config = with_step(po.OPT_CONFIG, dt), with_step(po.FINAL_CONFIG, dt)
    check_step(params, final_config)
    _progress("clutchjax optimize: compiling the model and its gradient...")
    best_theta, problem, history = po.optimise(params, settings, out, args.restart, _progress, config=opt_config)
    summary = po.summarise(params, settings, best_theta, problem, history, out, plots=not args.no_plots, opt_config=opt_config, final_config=final_config)
    if args.json:
        keys = ("friction_work_J", "peak_jerk_rad_s3", "peak_temperature_C", "engagement_time_s", "profile_file", "dominates", "against")
        _print_json({**{k: summary[k] for k in keys}, "profiles": summary["profiles"]})
    else:
        print(po.summary_markdown(summary))
        print(f"wrote {out}/ (profile_*.json, summary.json, summary.md" + ("" if args.no_plots else ", profiles.png, progress.png") + ")")
    return 0


_CONTROL_ONLY = ("robust", "uncertainty", "statistic", "full_grid")
_ROBUST_ONLY = ("uncertainty", "samples", "mc_samples", "seed", "statistic", "kappa", "cvar_level", "quantile")


@functools.lru_cache(maxsize=1)
def _optimize_defaults() -> dict:
    """The default of every ``optimize`` option (parsed once, not once per option checked)."""
    return vars(_build_parser().parse_args(["optimize"]))


def _given(args, dest) -> bool:
    """Whether option ``dest`` differs from its parser default (was given)."""
    return getattr(args, dest) != _optimize_defaults()[dest]


def _refuse_control_options(args):
    from ..model.params import ParameterError

    for dest in _CONTROL_ONLY + ("samples", "mc_samples", "seed", "kappa", "cvar_level", "quantile", "deadline", "actuator_tau", "actuator_rate"):
        if _given(args, dest):
            raise ParameterError(f"--{dest.replace('_', '-')} needs --controller NAME")


def _cmd_control(args):
    """``optimize --controller NAME [--robust ...]`` (:func:`clutchjax.studies.robust.study`)."""
    from ..studies import robust as rb
    from ..model.params import ParameterError
    from ..studies.uncertainty import default_uncertainty, load_uncertainty

    if not args.robust:
        for dest in _ROBUST_ONLY:
            if _given(args, dest):
                raise ParameterError(f"--{dest.replace('_', '-')} needs --robust")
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
        )
    )
    uncertainty = load_uncertainty(args.uncertainty) if args.uncertainty else default_uncertainty()
    params = _run_params(args)
    if args.dt is not None:
        raise ParameterError("--dt: --controller designs on its own grids at the default step; leave --dt out")
    out = _out_dir(args.out if args.out is not None else Path("clutchjax-control"))
    what = "; ".join(uncertainty.describe(params)) if args.robust else "the nominal clutch"
    _progress(f"clutchjax optimize --controller {args.controller}{' --robust' if args.robust else ''}: {what}")
    summary = rb.study(
        params, uncertainty, settings, args.controller, args.robust, out, args.restart, plots=not args.no_plots, full_grid=args.full_grid, log=_progress
    )
    if args.json:
        _print_json({k: v for k, v in summary.items() if k != "markdown"} | {"out": str(out)})
    else:
        print(rb._summary_markdown(summary))
        print(f"wrote {out}/ (controller_*.json, summary.json, summary.md" + (", monte_carlo.json, monte_carlo.md" if args.robust else "") + ")")
    return 0


def _is_run_folder(text) -> bool:
    path = Path(text)
    return path.is_dir() and (path / "run.json").is_file()


def _name_unit_pairs(items):
    """``(name, unit)`` of what :func:`clutchjax.io.export.plottable` returns: a mapping name ->
    unit, or a sequence of pairs, of ``{"name", "unit"}`` mappings or of names."""
    if isinstance(items, dict):
        return [(k, v if isinstance(v, str) else (v.get("unit", "") if isinstance(v, dict) else "")) for k, v in items.items()]
    pairs = []
    for item in items:
        if isinstance(item, dict):
            pairs.append((item.get("name", ""), item.get("unit", "")))
        elif isinstance(item, (list, tuple)):
            pairs.append((item[0], item[1] if len(item) > 1 else ""))
        else:
            pairs.append((item, ""))
    return pairs


def _cmd_plot(args):
    """``clutchjax plot RUN [RUN ...] VAR [VAR ...]``: no model is run."""
    from ..model.params import ParameterError

    runs = [Path(a) for a in args.items if _is_run_folder(a)]
    names = [a for a in args.items if not _is_run_folder(a)]
    if not runs:
        missing = next((a for a in names if Path(a).is_dir()), None)
        why = f" ({missing} has no run.json)" if missing else ""
        raise ParameterError(f"no run folder given{why}: pass folders written by clutchjax simulate --out DIR")
    from ..io.export import plottable

    if args.list:
        if names:
            raise ParameterError(f"--list takes run folders only, not {names[0]!r}")
        for run in runs:
            if len(runs) > 1:
                print(f"{run}:")
            for name, unit in _name_unit_pairs(plottable(run)):
                print(f"{name}  {unit}")
        return 0
    if not names:
        raise ParameterError("no variable given: name one or more after the run folders (--list shows them)")
    png = Path(args.png) if args.png else runs[0] / f"plot_{'_'.join(names)}.png"
    if not png.resolve().parent.is_dir():
        raise ParameterError(f"--png {str(png)!r}: the folder {str(png.resolve().parent)!r} does not exist")
    from ..report.run_plots import plot_variables

    written = plot_variables(runs, names, png)
    print(f"clutchjax plot: wrote {written}")
    return 0


# The self-check case: the paper's sigmoid engagement at 6000 r/min, thermal grid 21 x 11,
# 1.5 s. Reference values measured in float64 on x86-64 CPU with jax 0.10 (2026-12-13).
_SELF_CHECK = {"friction_work_J": 141148.3757, "engagement_time_s": 1.1106535, "peak_temperature_C": 130.30550}


def _cmd_doctor(args, x64_before: bool):
    import importlib.metadata
    import platform

    import jax

    print(f"clutchjax {importlib.metadata.version('clutchjax')}  python {platform.python_version()}  {platform.platform()}")
    for pkg in ("jax", "jaxlib", "optax", "numpy", "scipy", "matplotlib"):
        try:
            version = importlib.metadata.version(pkg)
        except importlib.metadata.PackageNotFoundError:
            version = "not installed"
        print(f"  {pkg:<11} {version}")
    print(f"  backend     {jax.default_backend()}; devices: {', '.join(str(d) for d in jax.devices())}")
    hint = "the CLI turns it on; in scripts: jax.config.update('jax_enable_x64', True)"
    print(f"  x64         {'on' if x64_before else 'off'} in this process before the check ({hint})")
    print(f"  cache       {_cache_line(args.no_cache)}")
    from ..model.config import SimConfig
    from ..model.params import default_params
    from ..sim.simulate import simulate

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
    from ..io.compile_cache import NO_CACHE_ENV, cache_info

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
    "plot": _cmd_plot,
}


_NO_MODEL = ("params", "plot")  # commands that run no model: no x64 switch needed, no compilation cache


def _prog(argv) -> str:
    """``clutchjax <command>`` for a known command in ``argv``, else ``clutchjax``: the prefix
    of every error line (``clutchjax <command>: error: <message>``)."""
    command = _command_name(argv)
    return f"clutchjax {command}" if command in _COMMANDS or command == "doctor" else "clutchjax"


def main(argv=None, defaults=None) -> int:
    """Run ``clutchjax`` with the arguments ``argv`` (default: ``sys.argv[1:]``) in this
    process; returns the exit status (0, 1 for a failed self-check, 2 for bad input, 130
    for an interrupt). ``defaults`` (command -> {option dest: value}) replaces option
    defaults (see :func:`_build_parser`). float64 is switched on here, once, after the
    arguments are parsed and before any command runs, and so is the persistent compilation
    cache (:func:`enable_cache`) for every command that runs the model, unless ``--no-cache``.
    Every bad input, of the parser or of the command, is one line ``clutchjax <command>:
    error: <message>``."""
    argv = sys.argv[1:] if argv is None else list(argv)
    prog = _prog(argv)

    def dispatch():
        try:
            args = _build_parser(defaults).parse_args(argv)
        except UsageError as e:  # the top-level parser's own (unrecognized arguments) under the command's name too
            text = str(e)
            if prog != "clutchjax" and text.startswith("clutchjax: error: "):
                text = f"{prog}: error: " + text[len("clutchjax: error: ") :]
            raise UsageError(text) from None
        args.argv = list(argv)
        x64_before = enable_x64()
        runs_model = args.command not in _NO_MODEL and not getattr(args, "print_example", False)
        if runs_model and not args.no_cache:
            enable_cache()
        if args.command == "doctor":
            return _cmd_doctor(args, x64_before)
        return _COMMANDS[args.command](args)

    return guarded(dispatch, prog, interrupt_note(_command_name(argv)))


def _wait_for_sigint(note):
    """The SIGINT watcher: a thread of its own, so that Ctrl-C is honoured at once even
    while the main thread is inside XLA (compiling or running), where a Python signal
    handler would wait for the call to return, and where unwinding the interpreter around
    a running compilation crashed (exit 139). It removes the temporary files and folders
    of writes in progress, prints one line and ends the process with status 130."""
    signal.sigwait({signal.SIGINT})
    try:
        files = sys.modules.get("clutchjax.io.files")  # not loaded: nothing is being written (and no import to wait for)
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
        from ..io.compile_cache import cache_dir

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
