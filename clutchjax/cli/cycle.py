"""``clutchjax cycle``: the phases of a schedule in order, the state carried through
(:class:`clutchjax.studies.cycle.Cycle`), with ``--out`` one resumable record per phase."""

from __future__ import annotations

import dataclasses
import math
import time

from .common import chosen_step, clear_outputs, input_files, inputs_changed, keep_inputs, out_folder, print_json, print_progress, run_params
from .parser import JSON_HELP, HelpFormatter, add_run_options, positive_float

__all__ = ["add_parser", "run"]

_OUTPUTS = ("engagements.csv", "engagements.md", "phases.csv", "history.npz", "history.csv", "summary.json")


def add_parser(sub):
    """``cycle``'s options."""
    c = sub.add_parser(
        "cycle",
        help="run a duty cycle (engagements, holds, releases, coasts) with the state carried through, temperature fade and wear",
        description="Run the phases of a schedule file in order, each from the state the last one ended in. "
        "Without --schedule, the built-in example: three sigmoid engagements at 6000 r/min, each held 2 s, released, then a 60 s coast. "
        "Temperature fade (the two-way μ(T) coupling) is on unless the schedule says fade = false. "
        "The schedule sets each phase's duration and speed: cycle has no --t-end or --speed-rpm.",
        formatter_class=HelpFormatter,
    )
    c.add_argument("--schedule", metavar="FILE", help="schedule file (TOML, [[phase]] tables; default: the built-in example, see --print-example)")
    c.add_argument("--print-example", action="store_true", help="print the built-in example schedule as TOML and exit")
    add_run_options(c, speed=False, t_end=None)
    c.add_argument("--no-thermal", action="store_true", help="skip the temperature field (driveline only; no fade)")
    c.add_argument("--coast-dt", type=positive_float("--coast-dt"), default=None, metavar="SECONDS", help="cool-down step of the coasts [s] (default 0.1)")
    c.add_argument("--out", metavar="DIR", help="write the tables, histories and figures, and one resumable record per phase, into DIR (default: not written)")
    g = c.add_mutually_exclusive_group()
    g.add_argument("--resume", action="store_true", help="reuse: continue the run stored in --out DIR after its last finished phase")
    g.add_argument("--force", action="store_true", help="recompute: overwrite an existing --out DIR, discarding its stored phases")
    c.add_argument("--json", action="store_true", help=JSON_HELP)
    return c


def run(args):
    """``clutchjax cycle``: the schedule and every grid checked, the stored phases reused
    with ``--resume``, then the remaining phases and the summary."""
    import jax
    import numpy as np

    from ..studies.cycle import Cycle
    from ..report.cycle_outputs import run_identity, summary_dict, write_cycle_outputs
    from ..model.params import ParameterError
    from ..studies.schedule import example_schedule, load_schedule, schedule_to_toml

    if args.print_example:
        print(schedule_to_toml(example_schedule()), end="")
        return 0
    with input_files() as files:
        schedule = load_schedule(args.schedule) if args.schedule else example_schedule()
        params = run_params(args)
    config = _cycle_config(args, params, schedule)
    cycle = Cycle(params, schedule, config)
    out = out_folder(args.out, args.force, args.resume, "clutchjax-cycle") if (args.out or args.force or args.resume) else None
    if args.resume and inputs_changed(out, files, "cycle"):
        args.force, args.resume = True, False
    ident = run_identity(cycle.params, schedule, config)
    done = [] if out is None else _stored_phases(args, out, ident, len(schedule.phases))
    keep_inputs(out, files)
    n = len(schedule.phases)
    print_progress(f"clutchjax cycle: {n} phases, {schedule.duration_s:g} s; compiling each kind of phase on first use")
    t_start = time.perf_counter()
    result = cycle(done=tuple(done), on_phase=_phase_reporter(schedule, out, ident))
    summary = summary_dict(result, schedule)
    if not all(np.isfinite(float(v)) for v in jax.tree_util.tree_leaves(result.energy)):
        raise ParameterError("the cycle produced non-finite values; check the parameters and the time steps")
    if out is not None:
        write_cycle_outputs(result, schedule, cycle.params, out)
    summary["run_time_s"] = time.perf_counter() - t_start
    summary["out"] = None if out is None else str(out)
    if args.json:
        print_json(summary)
        return 0
    _print_summary(args, summary, config, cycle.params, out, n)
    return 0


def _cycle_config(args, params, schedule):
    """The cycle's configuration from the run options, each pressed phase checked to fit in
    memory as one run of its length."""
    from ..sim import limits
    from ..model.config import SimConfig
    from ..studies.cycle import CycleConfig

    options = (("n_radial", args.n_radial), ("n_axial", args.n_axial), ("thermal_solver", args.thermal_solver))
    sim = SimConfig(**{k: v for k, v in options if v is not None}, thermal=not args.no_thermal, snapshot_times_s=(), dt_s=chosen_step(params, args.dt))
    for i, phase in enumerate(schedule.phases):
        if phase.kind != "coast":  # each pressed phase is one run of its length: it must fit in memory
            limits.check_grid(dataclasses.replace(sim, t_end_s=phase.duration_s), grid_option="--n-radial", duration_option=f"phase {i + 1} duration_s")
    return CycleConfig(sim=sim, **({} if args.coast_dt is None else {"coast_dt_s": args.coast_dt, "coast_substep_s": min(args.coast_dt, 1e-2)}))


def _stored_phases(args, out, ident, n):
    """The ``--out`` folder made ready: its phase records (removed with ``--force``) and its
    finished outputs (always removed, rewritten at the end); with ``--resume`` the phases
    stored there that are this run's, in order."""
    from ..report.cycle_outputs import load_phases

    records = out / "phases"
    if args.force and records.exists():
        for f in records.glob("phase_*.npz"):
            f.unlink()
    records.mkdir(exist_ok=True)
    clear_outputs(out, _OUTPUTS, chunks=False)
    done = []
    if args.resume:
        done = load_phases(records, ident, n, log=lambda m: print_progress(f"clutchjax cycle: {m}"))
        if done:
            print_progress(f"clutchjax cycle: resuming after phase {len(done)} of {n} (stored in {records})")
    return done


def _phase_reporter(schedule, out, ident):
    """The cycle's ``on_phase``: each finished phase stored (with ``--out``) and one line on
    stderr (its kind, length, the disc's temperature and the time it took)."""
    import jax

    from ..report.cycle_outputs import save_phase

    n = len(schedule.phases)
    clock = [time.perf_counter()]

    def on_phase(i, summary, history, state):
        jax.block_until_ready(state)
        if out is not None:
            save_phase(out / "phases", ident, i, summary, history, state)
        now = time.perf_counter()
        hot = float(summary.end_temperature_max_C)
        shown = "" if math.isnan(hot) else f", disc {hot:.1f} °C"
        print_progress(f"clutchjax cycle: phase {i + 1}/{n} ({schedule.phases[i].kind}, {float(summary.duration_s):g} s) done{shown} [{now - clock[0]:.1f} s]")
        clock[0] = now

    return on_phase


def _print_summary(args, summary, config, params, out, n):
    """The table ``clutchjax cycle`` prints without ``--json``."""
    sim = config.sim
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
        + (f"; {limit:.0f} such engagements to the {float(params.clutch.wear_limit_m) * 1e3:g} mm wear limit" if limit else "")
    )
    if sim.thermal:
        print(f"  peak disc temperature {summary['peak_temperature_C']:.2f} °C")
    print(
        f"  energy residual {summary['energy']['energy_residual_J']:.3g} J of {summary['energy']['engine_work_J']:.6g} J; run {summary['run_time_s']:.1f} s"
        + (f"; wrote {out}/" if out else "")
    )
