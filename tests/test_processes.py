"""The command line's options for several processes (clutchjax/cli/processes.py): every bad
combination is one line and exit status 2 before any process is joined, and a launcher's task
count is read as JAX's cluster detection reads it. The runs across two processes themselves are
in tests/test_distributed.py (slow)."""

import pytest
from cli_helpers import assert_one_line_error, run

from clutchjax.cli.processes import launcher_tasks

SWEEP = ("sweep", "--speed-rpm", "2000:3000:1000", "--no-thermal", "--t-end", "0.1")


@pytest.mark.parametrize(
    "options, match",
    [
        (("--coordinator", "localhost:12345"), "--coordinator localhost:12345 needs --num-processes and --process-id too"),
        (("--num-processes", "2", "--process-id", "0"), "needs --coordinator too"),
        (("--coordinator", "localhost:1", "--num-processes", "2", "--process-id", "2"), "--process-id = 2 must be below --num-processes = 2 (valid range [0, 1])"),
        (("--coordinator", "localhost", "--num-processes", "2", "--process-id", "0"), "--coordinator = 'localhost' must be HOST:PORT with a port in [1, 65535]"),
        (("--coordinator", "localhost:70000", "--num-processes", "2", "--process-id", "0"), "must be HOST:PORT with a port in [1, 65535]"),
        (("--coordinator", "h:1", "--num-processes", "70000", "--process-id", "0"), "--num-processes = 70000 must be at most 65536 (valid range [1, 65536])"),
        (("--num-processes", "0"), "--num-processes = 0 must be at least 1 (valid range [1, 65536])"),
        (("--process-id", "-1"), "--process-id = -1 must be at least 0 (valid range [0, 65535])"),
    ],
)
def test_bad_process_options_are_one_line(capsys, options, match):
    assert_one_line_error(*run(capsys, *SWEEP, *options), match)


def test_sensitivity_checks_the_process_options_too(capsys):
    assert_one_line_error(*run(capsys, "sensitivity", "--samples", "8", "--process-id", "0"), "needs --coordinator and --num-processes too")


@pytest.mark.parametrize(
    "argv, match",
    [
        (("optimize", "--coordinator", "h:1", "--num-processes", "2", "--process-id", "0"), "--coordinator needs --controller NAME"),
        (("optimize", "--controller", "slip-pi", "--num-processes", "2"), "--num-processes needs --robust"),
    ],
)
def test_optimize_takes_the_process_options_for_the_robust_monte_carlo_only(capsys, argv, match):
    assert_one_line_error(*run(capsys, *argv), match)


def test_one_process_of_one_is_the_plain_run(capsys):
    """--num-processes 1 joins nothing: the sweep runs as without the options."""
    rc, out, err = run(capsys, *SWEEP, "--coordinator", "localhost:1", "--num-processes", "1", "--process-id", "0", "--json")
    assert rc == 0, err
    assert '"speed_rpm": 2000.0' in out and '"speed_rpm": 3000.0' in out


@pytest.mark.parametrize(
    "environ, tasks",
    [
        ({}, 1),
        ({"SLURM_NTASKS": "4"}, 4),
        ({"SLURM_STEP_NUM_TASKS": "2", "SLURM_NTASKS": "8"}, 2),  # the step's own count first, as JAX reads it
        ({"SLURM_NTASKS": "1"}, 1),  # a one-task batch job runs as one process
        ({"OMPI_COMM_WORLD_SIZE": "3"}, 3),
        ({"SLURM_NTASKS": "many"}, 1),
        ({"SLURM_NTASKS": "0"}, 1),
    ],
)
def test_a_launchers_task_count_is_read_from_its_environment(environ, tasks):
    assert launcher_tasks(environ) == tasks
