"""What a duty cycle leaves on disk: the per-engagement and per-phase tables (CSV and
Markdown), the whole-cycle histories (CSV and NPZ), the summary (JSON), and one resumable
record per finished phase.

Each finished phase is written as a :func:`clutchjax.io.store.save_record` record
(``phases/phase_NNN.npz``: its summary, its history rows and the state it ended in) under
the identity of the run (:func:`run_identity`: parameters, schedule with the profiles'
contents, configuration, code). A rerun with ``resume`` reads back the unbroken run of
phases from the first whose records are this run's, whole and unaltered, and continues
after them; a record of another run, a damaged or a missing one ends the reading there
(the phase is recomputed, and the reason is said in one line).
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import math
from pathlib import Path

import jax.numpy as jnp
import numpy as np

from ..studies.cycle import KIND_CODES, PHASE_FIELDS, CycleHistory, CycleResult, PhaseSummary
from ..io.files import atomic_save_npz, atomic_write_text, params_to_dict, profile_to_dict
from ..model.state import DrivelineState, State
from ..io.store import RecordError, identity, load_record, save_record
from .cycle_plots import write_cycle_figures

__all__ = ["run_identity", "summary_dict", "write_cycle_outputs", "save_phase", "load_phases", "PHASE_RECORD"]

PHASE_RECORD = "cycle-phase"
_KIND_NAMES = {v: k for k, v in KIND_CODES.items()}
_HISTORY_FIELDS = tuple(f.name for f in dataclasses.fields(CycleHistory))
_DRIVELINE_FIELDS = tuple(f.name for f in dataclasses.fields(DrivelineState))


def run_identity(params, schedule, config) -> str:
    """Identity of a cycle run: everything its numbers depend on (the parameters, every
    phase with its profile's contents, the configuration) and the code."""
    phases = []
    for p in schedule.phases:
        entry = {"kind": p.kind, "duration_s": p.duration_s, "speed_rpm": p.speed_rpm, "ramp_s": p.ramp_s if p.kind == "release" else None}
        if p.kind == "engage":
            entry["profile"] = profile_to_dict(p.profile, samples=2)
        phases.append(entry)
    return identity(kind="cycle", params=params_to_dict(params), phases=phases, fade=schedule.fade, config=dataclasses.asdict(config))


def _phase_path(folder: Path, index: int) -> Path:
    return folder / f"phase_{index:03d}.npz"


def save_phase(folder, ident: str, index: int, summary: PhaseSummary, history: CycleHistory, state: State) -> Path:
    """Write one finished phase as a record (atomically)."""
    arrays = {f"summary.{k}": np.asarray(getattr(summary, k)) for k in PHASE_FIELDS}
    arrays.update({f"history.{k}": np.asarray(getattr(history, k)) for k in _HISTORY_FIELDS})
    arrays.update({f"state.{k}": np.asarray(getattr(state.driveline, k)) for k in _DRIVELINE_FIELDS})
    if state.field_C is not None:
        arrays["state.field_C"] = np.asarray(state.field_C)
    arrays["state.wear_depth_m"] = np.asarray(state.wear_depth_m)
    arrays["index"] = np.asarray(index)
    return save_record(_phase_path(Path(folder), index), PHASE_RECORD, f"{ident}:{index}", **arrays)


def load_phases(folder, ident: str, n_phases: int, log=print) -> list:
    """The ``(summary, history, state)`` of the first phases whose records in ``folder``
    are this run's, in order; stops at the first that is missing, damaged or another
    run's (``log`` says why, for a file that is there)."""
    done = []
    for i in range(n_phases):
        path = _phase_path(Path(folder), i)
        try:
            a = load_record(path, PHASE_RECORD, f"{ident}:{i}")
        except FileNotFoundError:
            break
        except RecordError as e:
            log(f"{path}: {e.reason}; recomputing from phase {i + 1}")
            break
        try:
            summary = PhaseSummary(**{k: jnp.asarray(a[f"summary.{k}"]) for k in PHASE_FIELDS})
            history = CycleHistory(**{k: jnp.asarray(a[f"history.{k}"]) for k in _HISTORY_FIELDS})
            driveline = DrivelineState(**{k: jnp.asarray(a[f"state.{k}"]) for k in _DRIVELINE_FIELDS})
            field = jnp.asarray(a["state.field_C"]) if "state.field_C" in a else None
            state = State(driveline, field, jnp.asarray(a["state.wear_depth_m"]))
        except KeyError as e:
            log(f"{path}: no {e.args[0]}; recomputing from phase {i + 1}")
            break
        done.append((summary, history, state))
    return done


def _float_or_none(x):
    v = float(np.asarray(x))
    return None if math.isnan(v) else v


def summary_dict(result: CycleResult, schedule) -> dict:
    """The numbers ``clutchjax cycle --json`` prints (NaN as null)."""
    engagements = []
    for e in result.engagements:
        row = {"phase": int(e["index"]) + 1}
        row.update({k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in e.items() if k not in ("index",)})
        row["locked"] = bool(row["locked"])
        engagements.append(row)
    energy = {f.name: _float_or_none(getattr(result.energy, f.name)) for f in dataclasses.fields(result.energy)}
    limit = float(np.asarray(result.engagements_to_wear_limit))
    return {
        "engagements": engagements,
        "wear_depth_max_m": _float_or_none(result.wear_depth_m[-1]),
        "engagements_to_wear_limit": None if math.isinf(limit) else limit,
        "peak_temperature_C": _float_or_none(result.peak_temperature_C),
        "duration_s": _float_or_none(jnp.sum(result.phases.duration_s)),
        "fade": bool(schedule.fade) and result.final_state.field_C is not None,  # the fade reads the field
        "phases": len(schedule.phases),
        "energy": energy,
    }


# key, Markdown heading, format, scale of the shown value
_ENGAGEMENT_COLUMNS = (
    ("phase", "phase", "{:.0f}", 1.0),
    ("start_time_s", "start [s]", "{:.3f}", 1.0),
    ("speed_rpm", "speed [r/min]", "{:.0f}", 1.0),
    ("engagement_time_s", "lock-up [s]", "{:.4f}", 1.0),
    ("friction_work_J", "W_f [J]", "{:.1f}", 1.0),
    ("peak_torque_Nm", "peak torque [N·m]", "{:.1f}", 1.0),
    ("peak_jerk_rad_s3", "peak jerk [rad/s³]", "{:.4g}", 1.0),
    ("start_temperature_max_C", "T_max at start [°C]", "{:.2f}", 1.0),
    ("peak_temperature_C", "T_peak [°C]", "{:.2f}", 1.0),
    ("peak_temperature_time_s", "T_peak at [s]", "{:.3f}", 1.0),
    ("wear_depth_max_m", "wear at r2 [µm]", "{:.4f}", 1e6),
)


def _csv(rows: list[dict]) -> str:
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(rows[0]), lineterminator="\n")
    writer.writeheader()
    writer.writerows([{k: ("" if v is None else v) for k, v in r.items()} for r in rows])
    return buf.getvalue()


def _phase_rows(result: CycleResult, schedule) -> list[dict]:
    rows = []
    for i, phase in enumerate(schedule.phases):
        row = {"phase": i + 1, "kind": phase.kind, "note": phase.note}
        for name in PHASE_FIELDS:
            if name in ("index", "kind_code"):
                continue
            row[name] = _float_or_none(getattr(result.phases, name)[i])
        rows.append(row)
    return rows


def write_cycle_outputs(result: CycleResult, schedule, params, out, figures: bool = True) -> list[Path]:
    """Write the tables, histories, summary and (``figures``) the figures into ``out``;
    returns the files written."""
    out = Path(out)
    summary = summary_dict(result, schedule)
    written = []
    engagements = summary["engagements"]
    table = [{k: e.get(k) for k, _, _, _ in _ENGAGEMENT_COLUMNS} for e in engagements]
    written.append(atomic_write_text(out / "engagements.csv", _csv(table)))
    lines = ["| " + " | ".join(label for _, label, _, _ in _ENGAGEMENT_COLUMNS) + " |", "|" + "---|" * len(_ENGAGEMENT_COLUMNS)]
    for e in table:
        lines.append("| " + " | ".join("n/a" if e[k] is None else fmt.format(e[k] * scale) for k, _, fmt, scale in _ENGAGEMENT_COLUMNS) + " |")
    limit = summary["engagements_to_wear_limit"]
    notes = [
        "",
        f"Cycle of {summary['phases']} phases, {summary['duration_s']:g} s; temperature fade (two-way μ(T) coupling) {'on' if summary['fade'] else 'off'}.",
        ("No temperature field (driveline only)" if summary["peak_temperature_C"] is None else f"Peak disc temperature {summary['peak_temperature_C']:.2f} °C")
        + f"; wear at r2 {summary['wear_depth_max_m'] * 1e6:.4f} µm per face"
        + (f", {limit:.0f} such engagements to the wear limit of {float(params.clutch.wear_limit_m) * 1e3:g} mm." if limit is not None else "."),
        f"Energy residual of the cycle {summary['energy']['energy_residual_J']:.3g} J of {summary['energy']['engine_work_J']:.6g} J engine work.",
    ]
    written.append(atomic_write_text(out / "engagements.md", "\n".join(lines + notes) + "\n"))
    written.append(atomic_write_text(out / "phases.csv", _csv(_phase_rows(result, schedule))))
    history = {k: np.asarray(getattr(result.history, k)) for k in _HISTORY_FIELDS}
    written.append(atomic_save_npz(out / "history.npz", **history, wear_r_m=np.asarray(result.wear_r_m), wear_depth_m=np.asarray(result.wear_depth_m)))
    buf = io.StringIO()
    np.savetxt(buf, np.column_stack([history[k] for k in _HISTORY_FIELDS]), delimiter=",", header=",".join(_HISTORY_FIELDS), comments="", fmt="%.10g")
    written.append(atomic_write_text(out / "history.csv", buf.getvalue()))
    written.append(atomic_write_text(out / "summary.json", json.dumps(summary, indent=2) + "\n"))
    if figures:
        written += write_cycle_figures(result, out, float(params.clutch.wear_limit_m))
    return written
