"""``clutchjax sweep``: a range of input speeds in batched calls (:func:`clutchjax.io.batch.run_batch`),
resumable chunk by chunk in ``--out``; with ``--posterior`` the error bands of a calibration."""

from __future__ import annotations

import dataclasses
import math

from .common import (
    clear_outputs,
    input_files,
    inputs_changed,
    json_value,
    keep_inputs,
    max_speed_rpm,
    out_folder,
    print_json,
    print_progress,
    profile_label,
    run_config,
    run_params,
    run_profile,
)
from .parser import DEFAULT_STRATEGY, HelpFormatter, add_out_options, add_profile_options, add_run_options, count_option
from .processes import add_process_options, start_processes

__all__ = ["add_parser", "run", "speed_range", "MAX_SPEEDS"]


def add_parser(sub):
    """``sweep``'s options."""
    w = sub.add_parser("sweep", help="simulate a range of input speeds in one batched call", formatter_class=HelpFormatter)
    w.add_argument("--speed-rpm", required=True, metavar="START:STOP:STEP", help="inclusive range of input speeds [r/min], e.g. 1500:6000:500 (required)")
    add_profile_options(w)
    add_run_options(w, speed=False)
    w.add_argument("--no-thermal", action="store_true", help="skip the friction disc's temperature field (driveline only)")
    w.add_argument("--chunk", type=count_option("--chunk"), default=16, metavar="N", help="samples per compiled call (default 16; never more than the speeds)")
    w.add_argument(
        "--posterior",
        metavar="FILE",
        default=None,
        help="posterior.json from clutchjax calibrate --targets --out: run at its fitted parameters and add error bands "
        "(linearised and sampled) to the table, sweep.csv and the figure; not with --params (default: no bands)",
    )
    w.add_argument(
        "--samples", type=count_option("--samples", lo=2), default=32, metavar="N", help="with --posterior: posterior draws for the sampled bands (default 32)"
    )
    w.add_argument("--seed", type=count_option("--seed", lo=0), default=0, metavar="S", help="with --posterior: seed of the posterior draws (default 0)")
    w.add_argument("--json", action="store_true", help="print a JSON list of per-speed objects instead of a table")
    add_out_options(w, "not written", "write sweep.csv and figures; per-chunk results there let --resume continue an interrupted run")
    add_process_options(w)
    return w


MAX_SPEEDS = 10000  # the most speeds one sweep runs (--speed-rpm)


def speed_range(text):
    """The speeds of ``--speed-rpm START:STOP:STEP`` (inclusive), each checked against
    engine.speed_rpm's range and their count against :data:`MAX_SPEEDS`, before any is made."""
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
    if start <= 0 or start + (count - 1) * step > max_speed_rpm():
        raise ParameterError(f"--speed-rpm = {text!r} leaves the valid range (0, {max_speed_rpm():g}] r/min")
    if count > MAX_SPEEDS:
        raise ParameterError(
            f"--speed-rpm = {text!r} has {count} speeds; at most {MAX_SPEEDS}: a STEP of at least {(stop - start) / (MAX_SPEEDS - 1):.6g} r/min"
        )
    speeds = start + step * np.arange(count)
    if speeds[-1] > max_speed_rpm():
        raise ParameterError(f"--speed-rpm = {text!r} leaves the valid range (0, {max_speed_rpm():g}] r/min")
    return speeds


def _with_band(row, key):
    """A sweep table cell: the value in the metric's own format, and ± the sampled (or
    linearised) posterior std when the row has one."""
    from ..sim.metric_table import METRICS

    if row[key] is None:
        return "n/a"
    std = row.get(f"{key}_std_sampled", row.get(f"{key}_std_linear"))
    return METRICS[key].fmt.format(row[key]) + ("" if std is None else f" ± {std:.2g}")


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


def run(args):
    """``clutchjax sweep``: every input checked, then the batched runs (chunk by chunk,
    resumable in ``--out``), the posterior bands with ``--posterior``, the files and the table.
    Across several processes (:mod:`clutchjax.cli.processes`) process 0 alone writes ``--out``
    and prints; the others compute their shards of every chunk."""
    from ..model.config import SimConfig

    lead = start_processes(args) == 0
    speeds = speed_range(args.speed_rpm)
    with input_files() as files:
        posterior = _sweep_posterior(args)
        params = run_params(args) if posterior is None else _with_run_options(args, posterior.params)
        config = run_config(args, SimConfig(snapshot_times_s=()), params)
        profile = run_profile(args)
    label = args.profile or args.strategy or DEFAULT_STRATEGY
    out = out_folder(args.out, args.force, args.resume, "clutchjax-sweep", lead) if (args.out or args.force or args.resume) else None
    if args.resume and lead and inputs_changed(out, files, "sweep"):
        args.force, args.resume = True, False
    res = _run_speeds(args, params, profile, config, speeds, out, files)
    rows = _rows(args, res, params, config, label)
    bands = None if posterior is None else _add_bands(args, rows, posterior, params, profile, config, speeds, out)
    if out is not None and lead:
        _write_outputs(out, rows, res, label, bands, args.samples)
    if args.json:
        print_json(rows)
    else:
        _print_table(args, rows, res, speeds, config, out)
    return 0


def _run_speeds(args, params, profile, config, speeds, out, files):
    """The batched runs, one per speed (chunks stored in ``out/chunks``, reused with ``--resume``
    when the input ``files`` are the ones the stored run read)."""
    from ..io.batch import run_batch

    def on_start():  # every input checked: nothing was refused
        if out is not None:
            clear_outputs(out, ("sweep.csv", "sweep.png"), chunks=args.force)
            keep_inputs(out, files)
        print_progress(f"clutchjax sweep: {speeds.size} speeds; the first chunk compiles the batched model...")

    res = run_batch(
        params,
        profile,
        config,
        {"engine.speed_rpm": speeds},
        args.chunk,
        out=None if out is None else out / "chunks",
        progress=print_progress,
        chunk_option="--chunk",
        runs_option="--speed-rpm",
        on_start=on_start,
    )
    if res.compile_time_s > 0:  # nothing compiled when every chunk was reused (--resume)
        print_progress(f"clutchjax sweep: compiled in {res.compile_time_s:.1f} s")
    return res


def _rows(args, res, params, config, label):
    """One row per speed: what ran, its metrics and the times."""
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
    return rows


def _add_bands(args, rows, posterior, params, profile, config, speeds, out):
    """The posterior bands of every speed (:func:`clutchjax.studies.posterior.sweep_bands`),
    their statistics added to the rows; returns the bands."""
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
        progress=print_progress,
        params=params,
    )
    for i, r in enumerate(rows):
        for key, band in bands.items():
            if key != "draws":
                r.update({f"{key}_{stat}": float(v[i]) for stat, v in band.items() if stat != "value"})
    return bands


def _write_outputs(out, rows, res, label, bands, samples):
    """``out/sweep.csv`` and ``out/sweep.png``."""
    import csv
    import io

    from ..io.files import atomic_write_text
    from ..report import plots

    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(rows[0]), lineterminator="\n")
    writer.writeheader()
    writer.writerows([{k: ("" if v is None else json_value(v, k)) for k, v in r.items()} for r in rows])
    atomic_write_text(out / "sweep.csv", buf.getvalue())
    title = f"Speed sweep, {label} loading" + ("" if bands is None else f", posterior bands ({samples} draws)")
    plots.sweep(res, out / "sweep.png", title=title, bands=bands)


def _print_table(args, rows, res, speeds, config, out):
    """The table ``clutchjax sweep`` prints without ``--json``."""
    print(
        f"clutchjax sweep: {profile_label(args)}, {speeds.size} speeds in {res.run_time_s:.2f} s (+ {res.compile_time_s:.2f} s compile)"
        + (f"; wrote {out}/sweep.csv, sweep.png" if out is not None else "")
    )
    from ..sim.metric_table import METRICS

    keys = ["engagement_time_s", "friction_work_J", "peak_jerk_rad_s3"] + (["peak_temperature_C"] if config.thermal else [])
    header = ["speed [r/min]", "locked"] + [METRICS[k].axis_label for k in keys]
    cells = [[f"{r['speed_rpm']:.0f}", "yes" if r["locked"] else "NO"] + [_with_band(r, k) for k in keys] for r in rows]
    widths = [max(len(h), *(len(c[i]) for c in cells)) for i, h in enumerate(header)]
    print("  " + "  ".join(h.rjust(w) for h, w in zip(header, widths)))
    for c in cells:
        print("  " + "  ".join(v.rjust(w) for v, w in zip(c, widths)))
