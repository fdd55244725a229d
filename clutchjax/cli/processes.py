"""Several processes or hosts for the batched commands (``sweep``, ``sensitivity``, the robust
Monte Carlo of ``optimize --controller --robust``): :func:`add_process_options` (``--coordinator
HOST:PORT``, ``--num-processes N``, ``--process-id I``) and :func:`start_processes`, which joins
the processes through ``jax.distributed.initialize`` before the command touches JAX.

Without the options, a launcher that started more than one task is detected from its
environment as JAX detects it (SLURM: ``SLURM_STEP_NUM_TASKS`` or ``SLURM_NTASKS``; Open MPI:
``OMPI_COMM_WORLD_SIZE``), and JAX reads the coordinator and the process id from there; one
task, or none of them, is one process, as before. Every process runs the same command on the
same inputs; the batched runs are sharded over the devices of all of them
(:func:`clutchjax.io.batch.run_batch`). Process 0 alone writes the output folder and prints the
results: the others' standard output is discarded and their files go to a scratch folder of
their own, removed when they end (:func:`scratch_folder`)."""

from __future__ import annotations

import atexit
import os
import shutil
import sys
import tempfile
from pathlib import Path

from .parser import count_option

__all__ = ["add_process_options", "start_processes", "launcher_tasks", "reporting", "scratch_folder", "MAX_PROCESSES"]

MAX_PROCESSES = 65536  # the most processes one run joins (--num-processes)

# The variables a launcher sets to the number of tasks it started, in the order JAX's cluster
# detection tries them (jax._src.clusters: SLURM, then Open MPI).
_TASK_VARIABLES = ("SLURM_STEP_NUM_TASKS", "SLURM_NTASKS", "OMPI_COMM_WORLD_SIZE")

_reporting = [True]  # false on a process other than 0 (start_processes): its progress lines are dropped


def add_process_options(p) -> None:
    """``--coordinator``, ``--num-processes`` and ``--process-id`` (all three, or none)."""
    g = p.add_argument_group(
        "several processes or hosts",
        "all three options together, the same on every process but --process-id; without them, a SLURM or Open MPI launch "
        "of more than one task is detected from its environment, and anything else runs as one process",
    )
    g.add_argument("--coordinator", metavar="HOST:PORT", default=None, help="the address at which process 0 serves the others (default: one process)")
    g.add_argument(
        "--num-processes",
        type=count_option("--num-processes", hi=MAX_PROCESSES),
        default=None,
        metavar="N",
        help=f"how many processes take part, at most {MAX_PROCESSES} (default: one)",
    )
    g.add_argument(
        "--process-id",
        type=count_option("--process-id", lo=0, hi=MAX_PROCESSES - 1),
        default=None,
        metavar="I",
        help="this process's number, 0 to N - 1 (default: 0)",
    )


def launcher_tasks(environ=None) -> int:
    """The number of tasks a SLURM or Open MPI launch reports in ``environ`` (default: this
    process's environment), 1 when none does (or its value is not a whole number)."""
    environ = os.environ if environ is None else environ
    for name in _TASK_VARIABLES:
        text = environ.get(name, "").strip()
        if text.isdigit():
            return max(1, int(text))
    return 1


def _coordinator(text: str) -> str:
    from ..model.params import ParameterError

    host, sep, port = text.rpartition(":")
    if not sep or not host or not port.isdigit() or not 1 <= int(port) <= 65535:
        raise ParameterError(f"--coordinator = {text!r} must be HOST:PORT with a port in [1, 65535], e.g. node001:12345")
    return text


def start_processes(args) -> int:
    """Join the run's processes (before any JAX computation of the command) and return this
    process's index: 0 on a single process. Checks the three options first (all or none; the
    process id below the number of processes); a launch of one process is left alone."""
    import jax

    from ..model.params import ParameterError

    given = {
        name: getattr(args, dest, None)
        for name, dest in (("--coordinator", "coordinator"), ("--num-processes", "num_processes"), ("--process-id", "process_id"))
    }
    missing = [name for name, value in given.items() if value is None]
    if len(missing) == 3:
        if launcher_tasks() == 1:
            return 0
        kwargs = {}  # JAX reads the coordinator, the count and the id from the launcher's environment
        where = "the launcher's environment"
    elif missing:
        shown = ", ".join(f"{name} {value}" for name, value in given.items() if value is not None)
        raise ParameterError(f"{shown} needs {' and '.join(missing)} too: the three options go together")
    else:
        coordinator, count, pid = _coordinator(args.coordinator), args.num_processes, args.process_id
        if pid >= count:
            raise ParameterError(f"--process-id = {pid} must be below --num-processes = {count} (valid range [0, {count - 1}])")
        if count == 1:
            return 0
        kwargs = dict(coordinator_address=coordinator, num_processes=count, process_id=pid)
        where = f"--coordinator {coordinator}"
    try:
        jax.distributed.initialize(**kwargs)
    except (RuntimeError, ValueError) as e:  # an unreachable coordinator, a port in use, a launch JAX cannot read
        raise ParameterError(f"could not join the processes through {where}: {str(e).splitlines()[0] if str(e) else type(e).__name__}") from None
    index = jax.process_index()
    # What native code prints on the standard output (gloo's "[Gloo] Rank 0 is connected to 1
    # peer ranks" at the first collective) goes to stderr, so that stdout holds the results
    # alone (a --json reader gets JSON); process 0 alone prints them, the others' go nowhere.
    results = os.dup(1) if index == 0 else None
    sys.stdout.flush()
    os.dup2(2, 1)
    sys.stdout = os.fdopen(results, "w", buffering=1) if results is not None else open(os.devnull, "w")  # noqa: SIM115 - for the rest of the process
    _reporting[0] = index == 0
    return index


def reporting() -> bool:
    """Whether this process prints progress lines (process 0 of a run across several, or the
    only one; :func:`clutchjax.cli.common.print_progress` asks)."""
    return _reporting[0]


def scratch_folder(prefix: str) -> Path:
    """A fresh folder of this process's own for what a command would write into its output
    folder on a process other than 0 (the stored runs it keeps while it works, the figures it
    draws), removed when the process ends."""
    folder = Path(tempfile.mkdtemp(prefix=f"{prefix}-process-"))
    atexit.register(shutil.rmtree, folder, ignore_errors=True)
    return folder
