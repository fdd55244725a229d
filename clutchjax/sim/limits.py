"""Bounds before work: memory and time estimates of a run, checked before anything is
allocated or compiled.

Every size a user chooses (thermal grid nodes, simulated duration, thermal sub-steps,
samples per compiled call, number of runs) multiplies memory or time. :func:`check_budget`
estimates both from the configuration alone and raises :class:`~clutchjax.model.params.ParameterError`
naming the option, its value and the largest value that fits this machine, instead of
letting NumPy or XLA fail with a traceback after minutes of work.

The estimates are measured, not derived (``python benchmarks/limits_estimate.py`` prints
the measurement beside the estimate and writes ``benchmarks/results/limits_estimate.json``):
per sample of a vmapped batch of 4, XLA's temporaries (``compiled.memory_analysis()``) were
0.32 MB with the field off and 3.6 / 13.1 MB on the 101 × 16 / 401 × 61 grids at 3 s and
1 ms saving, which :func:`run_bytes` bounds from above (by about 2×); run times on the
2-core development machine were 0.5 µs per driveline step (1.5 µs unbatched) and 2.0 ns per
thermal node update on 401 × 61 (:data:`SECONDS_PER_STEP`, :data:`SECONDS_PER_NODE_UPDATE`
are set above them).
"""

from __future__ import annotations

import dataclasses
import math
import os
import warnings

from ..model.config import SimConfig
from ..model.driveline import StepWarning, check_step
from ..model.params import ParameterError, is_real_number
from .results import HISTORY_FIELDS

__all__ = ["memory_available_bytes", "run_bytes", "run_seconds", "check_grid", "check_budget", "choose_step", "with_step", "MAX_ESTIMATED_S"]

BYTES_PER_NODE = 8 * 32  # float64 field, its update, coefficient arrays and XLA temporaries (measured 9-30 copies)
BYTES_PER_RUN = 1 << 16  # scalars, carries and metrics
SECONDS_PER_STEP = 2e-6  # one driveline step (measured 0.5 µs per sample in a batch of 4, 1.5 µs unbatched; 2 CPU cores)
SECONDS_PER_NODE_UPDATE = 3.5e-9  # one thermal node update (measured 2.0-3.5 ns)
MAX_ESTIMATED_S = 24 * 3600.0  # one command's estimated computing time: beyond a day, a typo is likelier than a plan
MEMORY_FRACTION = 0.75  # of the memory available now: room for XLA's own buffers and host copies


def memory_available_bytes() -> int:
    """Memory available to this process now [bytes]: ``MemAvailable`` of /proc/meminfo
    (Linux), else the physical memory; ``CLUTCHJAX_MEMORY_BYTES`` overrides both."""
    override = os.environ.get("CLUTCHJAX_MEMORY_BYTES")
    if override:
        try:
            value = float(override)
        except ValueError:
            value = math.nan
        if not (math.isfinite(value) and value > 0):
            raise ParameterError(f"CLUTCHJAX_MEMORY_BYTES = {override!r} must be a finite number of bytes > 0")
        return int(value)
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return 8 << 30


def _budget_bytes() -> float:
    return MEMORY_FRACTION * memory_available_bytes()


def _bytes(n_saved: int, n_radial: int, n_axial: int, thermal: bool, n_snapshots: int) -> float:

    cols = len(HISTORY_FIELDS) + ((5 + n_radial + n_axial) if thermal else 0)
    nodes = n_radial * n_axial if thermal else 0
    # the history rows twice: the scan's stacked output and its concatenation with row 0
    return BYTES_PER_RUN + 16.0 * n_saved * cols + nodes * (BYTES_PER_NODE + 8.0 * n_snapshots)


def _shape(config):
    snaps = len(config.snapshot_times_s) if config.thermal else 0
    return config.n_steps // config.save_every + 1, config.n_radial, config.n_axial, bool(config.thermal), snaps


def run_bytes(config) -> int:
    """Upper estimate of the memory one run of ``config`` needs [bytes]: the saved
    histories (``t_end_s/save_dt_s`` rows of the driveline variables and the two temperature
    lines), the thermal field's working set and its snapshots."""
    return int(_bytes(*_shape(config)))


def run_seconds(config, plan=None) -> float:
    """Estimated computing time of one run [s] on the development machine (2 CPU cores)."""
    seconds = config.n_steps * SECONDS_PER_STEP
    if config.thermal and plan is not None and plan.substeps > 0:
        thermal_steps = config.n_steps / plan.every * plan.substeps
        seconds += thermal_steps * config.n_radial * config.n_axial * SECONDS_PER_NODE_UPDATE
    return seconds


def _gb(x):
    return f"{x / 1e9:.3g} GB"


def _hours(s):
    return f"{s / 3600:.3g} h" if s >= 3600 else f"{s:.3g} s"


def check_grid(config, *, grid_option="config.n_radial", duration_option="config.t_end_s") -> int:
    """One run of ``config`` must fit in memory; returns :func:`run_bytes`. Call it before
    :func:`~clutchjax.model.thermal.thermal_plan` (which builds the grid). Raises
    :class:`ParameterError` naming the option that is too large and the largest value that
    fits (the estimate is linear in each of them)."""
    budget = _budget_bytes()
    n_saved, nr, nz, thermal, snaps = _shape(config)
    need = _bytes(n_saved, nr, nz, thermal, snaps)
    if need <= budget:
        return int(need)
    if thermal and need - _bytes(n_saved, 0, 0, False, 0) >= need / 2:  # the grid's share is the larger
        per_radial = _bytes(n_saved, 1, nz, True, snaps) - _bytes(n_saved, 0, nz, True, snaps)
        largest = int((budget - _bytes(n_saved, 0, nz, True, snaps)) // per_radial)
        if largest < 3:  # the axial count alone is too large
            raise ParameterError(f"{nr} x {nz} thermal grid nodes need about {_gb(need)} per run; {_gb(budget)} is available here: reduce the axial nodes")
        raise ParameterError(
            f"{grid_option} = {nr} with {nz} axial nodes needs about {_gb(need)} per run; "
            f"{_gb(budget)} is available here; at {nz} axial nodes at most {largest} radial nodes fit"
        )
    per_row = _bytes(1, nr, nz, thermal, snaps) - _bytes(0, nr, nz, thermal, snaps)
    rows = (budget - _bytes(0, nr, nz, thermal, snaps)) // per_row
    raise ParameterError(
        f"{duration_option} = {config.t_end_s:g} s saves {n_saved} history points and needs about {_gb(need)} per run; "
        f"{_gb(budget)} is available here; at most {max(rows - 1, 0) * config.save_every * config.dt_s:.4g} s fits at this save interval"
    )


def check_budget(
    config,
    plan=None,
    *,
    runs: int = 1,
    chunk: int = 1,
    chunk_option="chunk_size",
    runs_option=None,
    runs_per_unit: int = 1,
    step_option=None,
    grid_option="config.n_radial",
    duration_option="config.t_end_s",
):
    """Check that ``runs`` runs of ``config``, ``chunk`` at a time, fit this machine's
    memory and :data:`MAX_ESTIMATED_S` of estimated computing time; returns the estimate
    ``{"runs", "bytes_per_run", "seconds_per_run", "seconds"}``.

    Args:
        chunk_option: the name of the chunk size in messages (``--chunk``).
        runs_option: the name of what sets the number of runs (``--samples``, ``--speed-rpm``);
            the largest value reported is the number of runs that fits, divided by
            ``runs_per_unit`` (runs per sample).
        step_option: the name of the thermal step (``--thermal-dt``), when the user chose it.
        grid_option, duration_option: the names of the grid size and the duration.
    """
    per_run = check_grid(config, grid_option=grid_option, duration_option=duration_option)
    budget = _budget_bytes()
    if chunk * per_run > budget:
        raise ParameterError(
            f"{chunk_option} = {chunk} needs about {_gb(chunk * per_run)} ({_gb(per_run)} per sample); "
            f"{_gb(budget)} is available here; at most {int(budget // per_run)} fits"
        )
    seconds = run_seconds(config, plan)
    if seconds > MAX_ESTIMATED_S:
        if step_option and config.thermal and plan is not None:
            fits = plan.dt_s * seconds / MAX_ESTIMATED_S
            raise ParameterError(
                f"{step_option} = {plan.dt_s:g} s means {plan.substeps} thermal steps per driveline step, an estimated {_hours(seconds)} for one run "
                f"(at most {_hours(MAX_ESTIMATED_S)}); the smallest that fits is about {fits:.3g} s"
            )
        raise ParameterError(
            f"one run of this configuration is estimated at {_hours(seconds)} of computing here (at most {_hours(MAX_ESTIMATED_S)}): "
            f"reduce the thermal grid, the duration or the thermal step count"
        )
    total = runs * seconds
    if total > MAX_ESTIMATED_S:
        largest = max(0, int(MAX_ESTIMATED_S // seconds) // runs_per_unit)
        name = runs_option or "the number of runs"
        raise ParameterError(
            f"{name} asks for {runs} runs, an estimated {_hours(total)} of computing here ({_hours(seconds)} each; at most {_hours(MAX_ESTIMATED_S)}); "
            f"at most {largest} {'samples' if runs_per_unit > 1 else 'runs'} fit"
        )
    return {"runs": runs, "bytes_per_run": per_run, "seconds_per_run": seconds, "seconds": total}


def runs_in_range(start: float, stop: float, step: float) -> int:
    """How many values ``start, start + step, ...`` up to ``stop`` (inclusive, half-step
    tolerance) there are, computed without building them."""
    if not all(math.isfinite(x) for x in (start, stop, step)) or step <= 0 or stop < start:
        return 0
    ratio = (stop - start) / step
    if not ratio < 1e15:  # more values than any run takes (and an inf ratio would not floor)
        return 10**15
    return int(math.floor(ratio + 0.5)) + 1


MAX_STEP_S = SimConfig.jerk_filter_s / 2  # the jerk is read through a 1 ms speed sensor filter, which needs at least two steps
MIN_STEP_S = 1e-8  # below it, any run longer than 0.5 s exceeds SimConfig's 5e7 steps


def check_step_option(dt_s, option="--dt") -> float:
    """A driveline step given by the user: a finite number in [:data:`MIN_STEP_S`, :data:`MAX_STEP_S`] s."""
    if not is_real_number(dt_s) or not math.isfinite(float(dt_s)) or not MIN_STEP_S <= float(dt_s) <= MAX_STEP_S:
        raise ParameterError(
            f"{option} = {dt_s!r} is outside the valid range [{MIN_STEP_S:g}, {MAX_STEP_S:g}] s "
            "(the jerk's 1 ms speed-sensor filter needs at least two steps; at most 5e7 steps per run)"
        )
    return float(dt_s)


def with_step(config, dt_s: float):
    """``config`` with the driveline step ``dt_s`` (its save interval no shorter than the
    step); ``config`` itself when that is its step already."""
    if dt_s == config.dt_s:
        return config
    return dataclasses.replace(config, dt_s=dt_s, save_dt_s=max(config.save_dt_s, dt_s))


def choose_step(params, dt_s=None, *, option="--dt", default_s: float = SimConfig.dt_s):
    """The driveline step for ``params``: ``dt_s`` when given (checked against the set's
    shaft periods and dampers by :func:`~clutchjax.model.driveline.check_step`), else the default
    ``default_s`` when it resolves the set with at least 30 steps per shortest period, else
    the largest of ``default_s/k`` (k = 2, 4, 5, 10, 20, 25, 50, ...) that does. Returns
    ``(dt_s, note)``: ``note`` says why a step other than the default was chosen (or ``""``)."""
    if dt_s is not None:
        dt_s = check_step_option(dt_s, option)
        check_step(params, dt_s)
        return dt_s, ""
    first = None
    for k in (1, 2, 4, 5, 10, 20, 25, 40, 50, 100, 200, 250, 500, 1000):
        dt = default_s / k
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("error", StepWarning)
                check_step(params, dt)
        except (ParameterError, StepWarning) as e:
            first = first or str(e)
            continue
        if k == 1:
            return dt, ""
        return dt, f"dt {dt:g} s chosen for this parameter set, since at the default {default_s:g} s: {first}"
    raise ParameterError(f"no driveline step down to {default_s / 1000:g} s resolves this parameter set: {first}")
