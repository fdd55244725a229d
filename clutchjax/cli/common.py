"""What the commands that run the model share: float64 and the compilation cache
(:func:`enable_x64`, :func:`enable_cache`, called once per entry point), the parameter set,
configuration and profile of the run options (:func:`run_params`, :func:`run_config`,
:func:`run_profile`), the ``--out`` folders, the progress lines on stderr and the JSON on
stdout (:func:`json_value`: counts as integers, NaN as null)."""

from __future__ import annotations

import dataclasses
import json
import math
import sys
import time
from pathlib import Path

from .parser import DEFAULT_STRATEGY
from .processes import reporting, scratch_folder

__all__ = [
    "enable_x64",
    "enable_cache",
    "print_progress",
    "print_note",
    "hold_notes",
    "release_notes",
    "input_files",
    "inputs_changed",
    "keep_inputs",
    "run_params",
    "run_config",
    "run_profile",
    "profile_label",
    "json_value",
    "print_json",
    "Compiling",
    "first_line_before",
    "command_line",
    "max_speed_rpm",
    "out_folder",
    "clear_outputs",
    "chosen_step",
    "out_dir",
]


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


# The notes of a command's checks (a step chosen for the parameters, fields of a file left
# unused, a stored run that starts afresh), held until its work begins: a command refused by
# a later check prints its error line alone (the rule of the README's "Errors").
_held: list[str] | None = None


def hold_notes() -> None:
    """From now on, :func:`print_note` holds its lines until :func:`release_notes`."""
    global _held
    _held = []


def release_notes(keep: bool = True) -> None:
    """The held notes printed (``keep``) or dropped (the command was refused), and no more held."""
    global _held
    held, _held = _held or [], None
    if keep:
        for line in held:
            print_progress(line)


def print_note(message: str) -> None:
    """A note of the command's checks: on stderr with the first progress line (or at the
    end of a command that prints none), never when the command is then refused."""
    if _held is None:
        print_progress(message)
    else:
        _held.append(message)


def print_progress(message: str) -> None:
    """Progress goes to stderr, one line each, at once (from process 0 alone of a run across
    several: :func:`~clutchjax.cli.processes.reporting`); the work has begun, so the notes
    held until now come first."""
    if _held:
        release_notes()
    if reporting():
        print(message, file=sys.stderr, flush=True)


def run_params(args, base=None):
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
        if speed > max_speed_rpm():
            raise ParameterError(f"--speed-rpm = {speed:g} is outside the valid range (0, {max_speed_rpm():g}] r/min")
        engine = dataclasses.replace(engine, speed_rpm=speed)
    if getattr(args, "engine", None) is not None:
        engine = dataclasses.replace(engine, model=args.engine)
    return validate(dataclasses.replace(params, engine=engine))


def run_config(args, base_config, params):
    """``base_config`` (the command's own configuration) with the run options applied, the
    same way on every command: ``--dt`` (or the step ``params`` needs), ``--t-end``,
    ``--n-radial``, ``--n-axial``, ``--thermal-dt``, ``--thermal-solver``, ``--no-thermal`` where the command
    has them; one run of it checked to fit in memory before the thermal plan builds the grid."""
    from ..sim import limits

    dt = chosen_step(params, getattr(args, "dt", None))
    options = (("t_end_s", "t_end"), ("n_radial", "n_radial"), ("n_axial", "n_axial"), ("thermal_dt_s", "thermal_dt"), ("thermal_solver", "thermal_solver"))
    overrides = {field: getattr(args, dest) for field, dest in options if getattr(args, dest, None) is not None}
    if getattr(args, "no_thermal", False):
        overrides["thermal"] = False
    config = dataclasses.replace(base_config, **overrides, dt_s=dt, save_dt_s=max(base_config.save_dt_s, dt))
    limits.check_grid(config, grid_option="--n-radial", duration_option="--t-end")
    return config


def run_profile(args):
    """The pressure profile of ``--profile FILE`` or ``--strategy NAME`` (default sigmoid)."""
    from ..io.files import load_profile
    from ..model.pressure import strategy

    if getattr(args, "controller", None):
        from ..io.controller_files import load_controller

        return load_controller(args.controller)
    return load_profile(args.profile) if args.profile else strategy(args.strategy or DEFAULT_STRATEGY)


def profile_label(args) -> str:
    """What runs, as the tables' first line names it: ``strategy NAME``, ``profile FILE`` or ``controller FILE``."""
    if getattr(args, "controller", None):
        return f"controller {args.controller}"
    return f"profile {args.profile}" if args.profile else f"strategy {args.strategy or DEFAULT_STRATEGY}"


# Counts among the metrics and summaries the commands print: whole numbers in JSON, even
# where the library hands them over as floats (Result.metrics_dict makes every number a float).
_COUNT_KEYS = frozenset(
    {"thermal_steps", "thermal_node_updates", "n_radial", "n_axial", "runs", "n", "samples", "chunks", "chunk_length", "padding", "steps", "within_5pct"}
)


def json_value(value, key=None):
    """``value`` ready for ``json.dumps``: dicts and lists walked, a float under one of the
    count keys (:data:`_COUNT_KEYS`) that is a whole number written as an int, NumPy scalars
    and arrays made plain, NaN and infinities as None (invalid JSON otherwise)."""
    import numpy as np

    if isinstance(value, dict):
        return {k: json_value(v, k) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_value(v, key) for v in value]
    if isinstance(value, np.ndarray):
        return json_value(value.tolist(), key)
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


def print_json(value) -> None:
    """``value`` (:func:`json_value`) as one JSON object on stdout."""
    print(json.dumps(json_value(value)))


class Compiling:
    """The stderr lines around a command's first compilation: ``clutchjax <command>:
    compiling ...`` before it, ``clutchjax <command>: compiled in 12.3 s`` after it (stdout
    stays clean for ``--json``)."""

    def __init__(self, command, what="the model"):
        self.command, self.what = command, what

    def __enter__(self):
        print_progress(f"clutchjax {self.command}: compiling {self.what}...")
        self.t0 = time.perf_counter()
        return self

    def __exit__(self, kind, value, tb):
        self.elapsed = time.perf_counter() - self.t0
        if kind is None:
            print_progress(f"clutchjax {self.command}: compiled in {self.elapsed:.1f} s")
        return False


def first_line_before(progress, line):
    """``progress`` that prints ``line`` before its first message (a command's compiling line
    where the library checks its inputs before it reports anything)."""
    pending = [line]

    def say(message):
        while pending:
            progress(pending.pop())
        progress(message)

    return say


def command_line(args) -> str:
    """The command line that is running, as a shell would take it (stored with the results)."""
    import shlex

    return shlex.join(["clutchjax", *getattr(args, "argv", [args.command])])


def max_speed_rpm():
    """The upper end of engine.speed_rpm's documented range (clutchjax/model/params.py)."""
    from ..model.params import parameter_ranges

    return parameter_ranges()["engine.speed_rpm"]["hi"]


def out_folder(out, force, resume, prefix, lead=True):
    """The ``--out`` folder of a resumable command: a new one, or an existing one with
    ``--force`` (overwrite) or ``--resume``; nothing in it is removed here. On a process
    other than 0 of a run across several (``lead`` false), a scratch folder of its own
    instead (:func:`~clutchjax.cli.processes.scratch_folder`): process 0 alone writes ``--out``."""
    from ..io.files import output_folder, remove_stale_temporaries
    from ..model.params import ParameterError

    if (force or resume) and not out:
        raise ParameterError(f"{'--force' if force else '--resume'} needs --out DIR")
    if not lead:
        return scratch_folder(prefix)
    out = output_folder(out, force or resume, prefix, "use --resume to continue the run stored there, or --force to overwrite it", option="--out")
    out.mkdir(exist_ok=True)
    remove_stale_temporaries(out)  # left by a run that was killed while writing
    return out


def clear_outputs(out, names, chunks):
    """Before a run writes into an existing folder: its finished outputs go (they are
    rewritten at the end, and must not outlive an interruption beside another run's
    chunks); with ``chunks`` (``--force``) the stored chunks too. Called once every input
    has been checked, so that a refused command deletes nothing."""
    from ..io.batch import clear_chunks

    for name in names:
        (out / name).unlink(missing_ok=True)
    if chunks:
        for folder in ("chunks", "posterior_chunks"):
            clear_chunks(out / folder)


def chosen_step(params, dt):
    """The driveline step that ``--dt`` gives or the parameter set needs (stderr says which
    and why when it is not the default)."""
    from ..sim.limits import choose_step

    dt, note = choose_step(params, dt)
    if note:
        print_note(f"clutchjax: note: {note}")
    return dt


def out_dir(out: Path) -> Path:
    """``--out`` of a checkpointing command: a folder, new or existing (it resumes there),
    where files can be created (:func:`~clutchjax.io.files.output_folder`, which refuses a
    file, a missing parent and a folder that takes nothing)."""
    from ..io.files import output_folder

    return output_folder(out, True, "clutchjax", option="--out")


def input_files():
    """``with input_files() as files:`` around the reading of a command's inputs collects
    every file it reads, nested ones included (:func:`clutchjax.io.input_log.recording`)."""
    from ..io.input_log import recording

    return recording()


def inputs_changed(out, files, command: str) -> bool:
    """Whether the run stored in ``out`` read other input files than ``files`` (or their
    record there cannot be read): then one note names the first file that differs, and the
    command starts afresh. A folder without the record (nothing stored yet) is not changed."""
    from ..io.inputs import changed_input

    why = None if out is None else changed_input(out, files)
    if why:
        print_note(f"clutchjax {command}: note: {why}; starting afresh")
    return why is not None


def keep_inputs(out, files) -> None:
    """``files`` recorded in ``out`` (once every input is checked, before the first result is
    stored), for the check of a later run that resumes there (:func:`inputs_changed`)."""
    from ..io.inputs import save_inputs

    if out is not None:
        Path(out).mkdir(exist_ok=True)  # a checkpointing command's new folder (out_dir checked where it goes)
        save_inputs(out, files)
