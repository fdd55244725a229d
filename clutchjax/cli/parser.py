"""The ``clutchjax`` argument parser: :class:`Parser` (whose errors are one line, exit status
2, through :func:`~clutchjax.cli.errors.guarded`), the value parsers of the numeric options,
the options several commands share (:func:`add_profile_options`, :func:`add_run_options`,
:func:`add_out_options`, ``--no-cache``) and :func:`build_parser`, which adds each command's
own options (its module's ``add_parser``). Nothing here imports JAX at import time."""

from __future__ import annotations

import argparse
import math
import sys

__all__ = [
    "UsageError",
    "ParserExit",
    "Parser",
    "HelpFormatter",
    "add_profile_options",
    "add_run_options",
    "add_out_options",
    "positive_float",
    "step_option",
    "count_option",
    "float_option",
    "spread_option",
    "error_line",
    "DEFAULT_STRATEGY",
    "JSON_HELP",
    "NO_CACHE_HELP",
]


class UsageError(Exception):
    """A command-line usage error: its text is the one line to print (exit status 2)."""


class ParserExit(SystemExit):
    """argparse is done (``--help``, ``--version``): :func:`~clutchjax.cli.errors.guarded` returns its status
    (outside it, it is the ``SystemExit`` argparse would raise)."""


class Parser(argparse.ArgumentParser):
    """argparse whose errors raise :class:`UsageError` (one line, ``prog: error: ...``)
    instead of printing the usage and exiting, so that :func:`~clutchjax.cli.errors.guarded`
    reports them; its ``--help`` and ``--version`` end with a status it returns, not an exit."""

    def error(self, message):
        raise UsageError(f"{self.prog}: error: {message}")

    def exit(self, status=0, message=None):
        if message:
            error_line(message.rstrip("\n"))
        raise ParserExit(status)


def error_line(text: str) -> None:
    """``text`` as one line on stderr (the form of every error the command line prints)."""
    print(text.replace("\n", " "), file=sys.stderr)


def positive_float(name):
    def parse(text):
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} = {text!r} is not a number") from None
        if not math.isfinite(value) or value <= 0:
            raise argparse.ArgumentTypeError(f"{name} = {text} must be a finite number > 0")
        return value

    return parse


def step_option(text):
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


def count_option(name, lo=1, hi=None):
    """A whole-number option: at least ``lo``, and at most ``hi`` when given (each refusal
    then states the range)."""
    shown = "" if hi is None else f" (valid range [{lo}, {hi}])"

    def parse(text):
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} = {text!r} must be a whole number{shown}") from None
        if value < lo:
            raise argparse.ArgumentTypeError(f"{name} = {value} must be at least {lo}{shown}")
        if hi is not None and value > hi:
            raise argparse.ArgumentTypeError(f"{name} = {value} must be at most {hi}{shown}")
        return value

    return parse


def float_option(text):
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None


def spread_option(text):
    """``--spread``: a relative spread in (0, 0.5]."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--spread = {text!r} is not a number") from None
    if not (math.isfinite(value) and 0 < value <= 0.5):
        raise argparse.ArgumentTypeError(f"--spread = {text} is outside the valid range (0, 0.5]")
    return value


NO_CACHE_HELP = (
    "do not use the persistent compilation cache (otherwise on: $CLUTCHJAX_CACHE_DIR, else $XDG_CACHE_HOME/clutchjax/jax-cache, "
    "else ~/.cache/clutchjax/jax-cache; CLUTCHJAX_NO_CACHE=1 also turns it off; clutchjax doctor shows it)"
)
_DT_HELP = "driveline time step [s], at most 5e-4 (default 1e-4, or smaller where the parameter set's shafts need it; stderr says so)"
_FORCE_HELP = "recompute: write into an existing --out folder, discarding every result stored there (chunks and outputs)"
_RESUME_HELP = (
    "reuse: continue an interrupted run in an existing --out folder from the stored results that are verifiably this run's "
    "(same inputs, code and checksum); recompute the rest"
)
JSON_HELP = "print one JSON object on stdout instead of a table (progress and notes stay on stderr)"
DEFAULT_STRATEGY = "sigmoid"


class HelpFormatter(argparse.HelpFormatter):
    """Wide enough for the long option texts (argparse wraps at the terminal's width)."""

    def __init__(self, prog):
        super().__init__(prog, max_help_position=32)


def add_profile_options(p, controller=False):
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


def add_run_options(p, *, speed=True, t_end="3", grid="401 x 61", grid_note="", params_help=None):
    """The options that mean the same on every command that runs the model: ``--params``,
    ``--engine``, ``--dt``, ``--thermal-solver``, ``--t-end`` (unless ``t_end`` is None: the
    command's cases fix their length), ``--n-radial``, ``--n-axial`` (unless ``grid`` is None; ``grid`` is the
    command's default grid, ``grid_note`` what the options do there) and ``--speed-rpm``
    (one input speed, where ``speed``). :func:`~clutchjax.cli.common.run_params` and
    :func:`~clutchjax.cli.common.run_config` read them."""
    from ..model.params import ENGINE_MODELS

    p.add_argument("--params", metavar="FILE", help=params_help or "parameter file (.toml or .json) over the defaults (default: the built-in calibrated set)")
    if speed:
        p.add_argument(
            "--speed-rpm", type=positive_float("--speed-rpm"), default=None, metavar="RPM", help="input speed [r/min] (default: the parameter set's, 6000)"
        )
    p.add_argument("--engine", choices=ENGINE_MODELS, default=None, help=f"engine model: {' or '.join(ENGINE_MODELS)} (default: the parameter set's, governed)")
    p.add_argument("--dt", type=step_option, default=None, metavar="SECONDS", help=_DT_HELP)
    if t_end is not None:
        p.add_argument("--t-end", type=positive_float("--t-end"), default=None, metavar="SECONDS", help=f"simulated duration of each run [s] (default {t_end})")
    p.add_argument(
        "--thermal-solver",
        choices=("modal", "explicit"),
        default=None,
        help="thermal field solver: modal (exact in time, in the disc's eigen-modes) or explicit (the paper's stencil, the reference) (default: modal)",
    )
    if grid is not None:
        nr, nz = (g.strip() for g in grid.split("x"))
        note = f"; {grid_note}" if grid_note else ""
        p.add_argument("--n-radial", type=int, default=None, metavar="N", help=f"thermal grid nodes in r (default {nr}{note})")
        p.add_argument("--n-axial", type=int, default=None, metavar="N", help=f"thermal grid nodes in z (default {nz}{note})")


def add_out_options(p, prefix, what):
    """``--out DIR`` and ``--force | --resume`` of a command that stores resumable results."""
    p.add_argument("--out", metavar="DIR", default=None, help=f"{what} (default: {prefix})")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--force", action="store_true", help=_FORCE_HELP)
    g.add_argument("--resume", action="store_true", help=_RESUME_HELP)
