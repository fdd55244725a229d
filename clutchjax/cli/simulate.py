"""``clutchjax simulate``: one engagement, its metrics as a table or JSON, and with ``--out``
the run written to a folder (:func:`clutchjax.io.export.write_run`)."""

from __future__ import annotations

import os
import time
from pathlib import Path

from .common import Compiling, command_line, print_json, profile_label, run_config, run_params, run_profile
from .parser import DEFAULT_STRATEGY, JSON_HELP, HelpFormatter, add_profile_options, add_run_options, positive_float

__all__ = ["add_parser", "run", "simulate_inputs"]


def add_parser(sub):
    """``simulate``'s options."""
    s = sub.add_parser("simulate", help="simulate one engagement and print its metrics", formatter_class=HelpFormatter)
    add_profile_options(s, controller=True)
    add_run_options(s)
    s.add_argument("--no-thermal", action="store_true", help="skip the friction disc's temperature field (driveline only)")
    s.add_argument(
        "--thermal-dt", type=positive_float("--thermal-dt"), default=None, metavar="SECONDS", help="thermal step [s] (default: the largest stable one)"
    )
    s.add_argument("--initial-state", metavar="FILE", help="start from this saved state (from --save-state) (default: the steady pre-engagement state)")
    s.add_argument(
        "--save-state", metavar="FILE", help="write the state at t_end (speeds, twists, the temperature field) to FILE (.npz) (default: not written)"
    )
    s.add_argument("--out", metavar="DIR", default=None, help="write the run (histories, metrics, inputs) into the folder DIR (default: not written)")
    s.add_argument("--mat", action="store_true", help="with --out: also write a MATLAB .mat file")
    s.add_argument(
        "--lines-csv",
        action="store_true",
        help="with --out: also write the thermal lines as CSV (thermal_lines.csv, about 80 MB for the paper case; always in thermal.npz)",
    )
    s.add_argument("--force", action="store_true", help="with --out: overwrite an existing, non-empty folder")
    s.add_argument("--json", action="store_true", help=JSON_HELP)
    return s


# The result table: which metrics, in which order (labels, units and formats from the one
# metric table, clutchjax.sim.metric_table); a time printed right after its metric reads "  at".
_TABLE = (
    "engagement_time_s",
    "response_time_s",
    "initial_torque_Nm",
    "peak_torque_Nm",
    "peak_torque_time_s",
    "friction_work_J",
    "peak_jerk_rad_s3",
    "peak_jerk_time_s",
    "final_fan_speed_rad_s",
    "min_engine_speed_rad_s",
    "energy_residual_J",
)
_THERMAL_TABLE = (
    "peak_temperature_C",
    "peak_temperature_time_s",
    "max_axial_delta_C",
    "max_axial_delta_time_s",
    "max_radial_delta_C",
    "max_radial_delta_time_s",
    "uniformity_radial_max",
    "uniformity_axial_max",
    "final_peak_temperature_C",
    "thermal_node_updates",
)


def _table_rows(names):
    """``(name, label, unit, format)`` per metric, the times of a peak as "  at"."""
    from ..sim.metric_table import table_rows

    def at(i, n):
        return i > 0 and n.endswith("_time_s") and names[i - 1].startswith(n[: -len("_time_s")] + "_")

    return [(n, "  at" if at(i, n) else label, unit, fmt) for i, (n, label, unit, fmt) in enumerate(table_rows(names))]


def simulate_inputs(args):
    """The parameters, configuration, profile and initial state of ``clutchjax simulate``,
    each checked before any work (the step against the shafts when the Simulation is
    built): ``(params, config, profile, start)``."""
    from ..model.config import SimConfig
    from ..model.params import ParameterError
    from ..io.files import check_output_file
    from ..io.state_files import load_state
    from ..model.state import check_state

    params = run_params(args)
    config = run_config(args, SimConfig(), params)
    profile = run_profile(args)
    if args.save_state:
        check_output_file(args.save_state, "--save-state")
    start = load_state(args.initial_state) if args.initial_state else None
    if start is not None:
        check_state(start, config, name=f"--initial-state {args.initial_state}")
    if getattr(args, "out", None):
        _check_run_folder(args.out, args.force)
    elif getattr(args, "mat", False) or getattr(args, "force", False) or getattr(args, "lines_csv", False):
        raise ParameterError(f"{'--mat' if args.mat else '--force' if args.force else '--lines-csv'} needs --out DIR")
    return params, config, profile, start


def _check_run_folder(out, force):
    """``simulate --out DIR``, before the run: DIR's parent exists, DIR is not a file, and
    an existing, non-empty DIR needs ``--force``. Nothing is created here."""
    from ..io.files import output_folder

    output_folder(out, force, "clutchjax-simulate", "use --force to overwrite it", empty_ok=True, option="--out")


def _print_simulate(args, out, config, plan):
    """The table ``clutchjax simulate`` prints without ``--json``."""
    grid = f", thermal grid {config.n_radial} x {config.n_axial}, thermal dt {plan.dt_s:g} s" if config.thermal else ", no thermal field"
    print(
        f"clutchjax simulate: {profile_label(args)}, {out['speed_rpm']:g} r/min, engine {out['engine_model']}, dt {config.dt_s:g} s, {config.t_end_s:g} s{grid}"
    )
    print(f"  {'locked':<44} {'yes' if out['locked'] else 'NO'}")
    for key, label, unit, fmt in _table_rows(_TABLE + (_THERMAL_TABLE if config.thermal else ())):
        value = out[key]
        shown = "n/a" if value is None else fmt.format(value)
        print(f"  {label:<44} {shown:>14} {unit}")
    print(f"  {'compile / run time':<44} {out['compile_time_s']:>6.2f} / {out['run_time_s']:.2f} s")
    if args.save_state:
        print(f"  final state written to {args.save_state}")
    if out.get("out"):
        print(f"  run written to {out['out']}/")


def run(args):
    """``clutchjax simulate``: every input checked, then the run (compiled first), then its outputs."""
    import jax

    from ..sim import limits
    from ..model.params import ParameterError
    from ..sim.simulate import Simulation
    from ..io.state_files import save_state

    params, config, profile, start = simulate_inputs(args)
    sim = Simulation(params, config)
    step_option = "--thermal-dt" if args.thermal_dt is not None else None
    limits.check_budget(config, sim.plan, step_option=step_option, grid_option="--n-radial", duration_option="--t-end")
    if args.out:
        from ..io.export import write_run  # the writer is there before the run starts
    with Compiling("simulate") as compiling:
        compiled = sim.compile(profile, initial_state=start)
    t1 = time.perf_counter()
    result = jax.block_until_ready(compiled(profile, initial_state=start))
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
            lines_csv=args.lines_csv,
            force=args.force,
            metadata={"command": command_line(args)},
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
        print_json(out)
    else:
        _print_simulate(args, out, config, sim.plan)
    return 0
