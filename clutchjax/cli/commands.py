"""The commands of ``clutchjax``, in the order ``clutchjax --help`` lists them: each a module
with ``add_parser(sub)`` (its options) and ``run(args)`` (``doctor``: ``run(args,
x64_before)``), which returns the exit status. The command modules import the library inside
``run`` (and ``add_parser``), so that importing them stays light. :func:`build_parser` builds
the ``clutchjax`` parser from them (here, above the command modules, which import
:mod:`clutchjax.cli.parser` for the shared options)."""

from __future__ import annotations

import argparse

from . import calibrate, cycle, design, doctor, optimize, params, plot, reproduce, sensitivity, simulate, sweep
from .parser import NO_CACHE_HELP, HelpFormatter, Parser

__all__ = ["COMMANDS", "build_parser"]

COMMANDS = {
    "params": params,
    "simulate": simulate,
    "cycle": cycle,
    "reproduce": reproduce,
    "calibrate": calibrate,
    "optimize": optimize,
    "design": design,
    "sweep": sweep,
    "doctor": doctor,
    "sensitivity": sensitivity,
    "plot": plot,
}


def _version() -> str:
    from ..io.version import package_version

    return f"clutchjax {package_version()}"


def build_parser(defaults=None):
    """The ``clutchjax`` parser; ``defaults`` (command -> {option dest: value}) replaces
    option defaults of subcommands (the ``optimize/`` studies point ``--out`` at their
    committed results). Each command of :data:`COMMANDS` adds its own
    options (its ``add_parser``), in that order, and ``--no-cache``."""
    parser = Parser(prog="clutchjax", description="Differentiable dry friction clutch engagement model (JAX).", formatter_class=HelpFormatter)
    parser.add_argument("--version", action="version", version=_version(), help="print the version (clutchjax X.Y.Z) and exit")
    parser.add_argument("--no-cache", action="store_true", help=NO_CACHE_HELP)
    sub = parser.add_subparsers(dest="command", required=True, parser_class=Parser, metavar="command")
    for name, command in COMMANDS.items():
        parser_of_command = command.add_parser(sub)
        _add_no_cache(parser_of_command, shown=name not in NO_MODEL)
        parser_of_command.set_defaults(**(defaults or {}).get(name, {}))
    return parser


# The commands that run no model: they compile nothing, so their help does not offer --no-cache
# (they still accept it, as every command does, for scripts that pass it to all).
NO_MODEL = ("params", "plot")


def _add_no_cache(command_parser, shown=True):
    """``--no-cache``, which every command accepts, before or after its name (the default
    SUPPRESS: a command line without it after the name keeps the top level's value)."""
    command_parser.add_argument("--no-cache", action="store_true", default=argparse.SUPPRESS, help=NO_CACHE_HELP if shown else argparse.SUPPRESS)
