"""Command line: ``clutchjax params``, ``simulate``, ``cycle``, ``reproduce``, ``calibrate``,
``optimize``, ``sweep``, ``sensitivity``, ``plot`` and ``doctor``.

Bad input of any kind ends with exit status 2 and one line on stderr, ``clutchjax <command>:
error: <message>`` (the parser's errors and the library's alike), before any computation and
without traceback; an interrupt with status 130 and one line. Every command that runs one
profile takes ``--strategy NAME | --profile FILE`` (default: the sigmoid strategy); every
command that runs the model takes the same run options (:func:`.parser.add_run_options`, read
by :func:`.common.run_params` and :func:`.common.run_config`); stdout holds only the table or,
with ``--json``, the JSON (:func:`.common.json_value`: counts as integers, NaN as null);
progress and the compiling lines go to stderr. What every command-line entry point shares
(the ``clutchjax`` command and the scripts of the repository's ``optimize/`` studies): the
argument parser :class:`Parser`, the error handling :func:`guarded`, the interrupt notes
:func:`interrupt_note`, and :func:`enable_x64` and :func:`enable_cache`, called once per entry
point (the second skipped with ``--no-cache``).

The modules: :mod:`.main` (:func:`main`, :func:`run`), :mod:`.parser` (the parser, the shared
options and value parsers), :mod:`.errors` (:func:`guarded`), :mod:`.common` (what the
commands that run the model share), :mod:`.commands` (the registry) and one module per
command (``params``, ``simulate``, ``cycle``, ``reproduce``, ``calibrate``, ``optimize``,
``sweep``, ``doctor``, ``sensitivity``, ``plot``: each ``add_parser`` and ``run``). None of
them imports JAX when imported.
"""

from .common import enable_cache, enable_x64, json_value, profile_label, run_config, run_params, run_profile
from .errors import RESUME_FROM_CHECKPOINT, RESUME_FROM_CHUNKS, guarded, interrupt_note
from .main import command_name, main, run
from .commands import build_parser
from .parser import Parser, UsageError
from .sensitivity import SENSITIVITY_GRID
from .simulate import simulate_inputs
from .sweep import speed_range

__all__ = [
    "Parser",
    "UsageError",
    "guarded",
    "interrupt_note",
    "enable_x64",
    "enable_cache",
    "RESUME_FROM_CHECKPOINT",
    "RESUME_FROM_CHUNKS",
    "SENSITIVITY_GRID",
    "main",
    "run",
    "build_parser",
    "command_name",
    "run_params",
    "run_config",
    "run_profile",
    "profile_label",
    "simulate_inputs",
    "speed_range",
    "json_value",
]
