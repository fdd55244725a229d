"""The outputs of a sensitivity study (``clutchjax sensitivity``): local elasticities and
global Sobol' indices of the main metrics, written into one folder.

:func:`run_sensitivity` checks every input and size first (the ranges, the metrics, the
Sobol' budget), then computes the elasticities (one reverse pass, :func:`clutchjax.studies.sensitivity.elasticities`)
and the Sobol' indices (:func:`clutchjax.studies.sensitivity.sobol_study`) and writes, atomically:

- ``elasticities.md``, ``elasticities.json``, ``elasticities.png``;
- ``sobol.json`` (indices, intervals, the ranges used, the case, N, seed, warnings),
  ``sobol.md`` (a table with the intervals), ``sobol.png`` and ``sobol_convergence.png``.

Every text names the case that was run (the loading, the actual input speed, the parameter
file, the time step and the thermal grid). The elasticities are stored as a record
(``elasticities.npz``, :mod:`clutchjax.io.store`) with the run's identity, and the Sobol' runs
as chunks (``chunks/``): ``resume=True`` reuses what belongs to this run, ``force=True``
recomputes everything.
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from . import sensitivity_plots
from ..io.batch import clear_chunks
from ..model.config import SimConfig
from ..model.driveline import check_step
from ..io.files import atomic_write_text, json_ready, remove_stale_temporaries
from ..model.params import ParameterError, Params, validate
from ..model.pressure import as_profile
from ..studies.sensitivity import (
    MAIN_METRICS,
    check_metrics,
    check_ranges,
    check_spread,
    elasticity_pass,
    relative_ranges,
    scalar_parameter_paths,
    sobol_budget,
    sobol_study,
)
from ..io.store import RecordError, identity, load_record, save_record
from ..model.thermal import thermal_plan

__all__ = ["run_sensitivity", "OUTPUT_FILES", "ELASTICITY_RECORD"]

OUTPUT_FILES = ("elasticities.md", "elasticities.json", "elasticities.png", "sobol.json", "sobol.md", "sobol.png", "sobol_convergence.png")
ELASTICITY_RECORD = "elasticities.npz"
ELASTICITY_KIND = "sensitivity-elasticities"
SOBOL_CHUNK = 32  # runs per compiled Sobol' call


def _check_case(case):
    if case is None or isinstance(case, str):
        return case
    if not isinstance(case, dict):
        raise ParameterError(f"case = {case!r} must be None, a string or a dict describing the run")
    try:
        json.dumps(case)
    except (TypeError, ValueError):
        raise ParameterError(f"case = {case!r} must hold only JSON values (strings, numbers, lists, dicts)") from None
    return case


def case_text(case, params: Params, profile, config: SimConfig) -> str:
    """One line naming the case: the loading (``case['strategy']``, else ``case['profile_file']``
    or ``case['profile']``, else the profile's type), the actual input speed, the parameter
    file (``params_file``), the engine model, the driveline step, the duration and the
    thermal grid, the last four from ``config`` (any other entry of ``case`` as ``key value``)."""
    case = dict(case) if isinstance(case, dict) else ({"case": case} if isinstance(case, str) else {})
    strategy, profile_file, named = case.pop("strategy", None), case.pop("profile_file", None), case.pop("profile", None)
    if strategy:
        loading = f"{strategy} loading"
    elif profile_file or named:
        loading = f"pressure profile {profile_file or named}"
    else:
        loading = f"{type(profile).__name__.lower()} loading"
    source = case.pop("params_file", None) or case.pop("params", None)
    model = case.pop("engine_model", None)
    parts = [loading, f"{float(params.engine.speed_rpm):g} r/min input speed"]
    parts.append(f"parameters from {source}" if source else "built-in parameters")
    if model:
        parts.append(f"engine model {model}")
    parts.append(f"dt {config.dt_s:g} s, {config.t_end_s:g} s simulated")
    parts.append(f"thermal grid {config.n_radial} x {config.n_axial}" if config.thermal else "no thermal field")
    for key in ("speed_rpm", "dt", "dt_s", "t_end_s", "n_radial", "n_axial", "grid"):  # stated above from what was actually run
        case.pop(key, None)
    label = case.pop("case", None)
    parts += [f"{k} {v}" for k, v in case.items() if v is not None]
    return (f"{label}: " if label else "") + ", ".join(parts)


def _elasticities_md(table, values, text):
    metrics = list(table)
    lines = ["| parameter | " + " | ".join(f"`{m}`" for m in metrics) + " |", "|---|" + "---|" * len(metrics)]
    for path in next(iter(table.values())):
        lines.append(f"| `{path}` | " + " | ".join(f"{table[m][path]:+.4f}" for m in metrics) + " |")
    base = ", ".join(f"{m} = {values[m]:.6g}" for m in metrics) if values else ""
    return f"# Elasticities ∂ln m/∂ln p\n\nCase: {text}.\n\n" + (f"Base point: {base}.\n\n" if base else "") + "\n".join(lines) + "\n"


def _interval(v, ci):
    if v is None or not math.isfinite(v):
        return "–"
    return f"{v:.3f} [{ci[0]:.3f}, {ci[1]:.3f}]"


def _sobol_md(study, text):
    level = f"{100 * study['confidence']:g} %"
    out = [
        "# Sobol' indices",
        "",
        f"Case: {text}.",
        "",
        f"N = {study['n']} base samples ({study['sampling']} design, seed {study['seed']}), {study['runs']} runs; "
        f"intervals: {level} bootstrap percentile intervals from {study['resamples']} resamples of the base rows.",
        "",
        "## Ranges",
        "",
        "| parameter | low | high | why |",
        "|---|---|---|---|",
    ]
    out += [f"| `{p}` | {lo:.6g} | {hi:.6g} | {why} |" for p, (lo, hi, why) in study["ranges"].items()]
    if study["warnings"]:
        out += ["", "## Warnings", ""] + [f"- **warning:** {w}" for w in study["warnings"]]
    for name, s in study["metrics"].items():
        out += ["", f"## `{name}`", "", f"| parameter | first order S_i [{level}] | total ST_i [{level}] |", "|---|---|---|"]
        for j, p in enumerate(study["parameters"]):
            out.append(f"| `{p}` | {_interval(s['first'][j], s['first_ci'][j])} | {_interval(s['total'][j], s['total_ci'][j])} |")
    return "\n".join(out) + "\n"


def _load_elasticities(path, ident, metrics, paths, say):
    """The stored elasticity table of this run, or None (a progress line says why it is not reused)."""
    try:
        stored = load_record(path, ELASTICITY_KIND, ident)
    except FileNotFoundError:
        return None
    except RecordError as e:
        say(f"elasticities: {path} {e.reason}; recomputing them")
        return None
    matrix, values = stored.get("elasticities"), stored.get("values")
    if matrix is None or values is None or matrix.shape != (len(metrics), len(paths)) or values.shape != (len(metrics),):
        say(f"elasticities: {path} holds another layout; recomputing them")
        return None
    say(f"elasticities: reused {path.name} (verified: this run's inputs and code)")
    table = {m: {p: float(matrix[i, j]) for j, p in enumerate(paths)} for i, m in enumerate(metrics)}
    return {m: float(values[i]) for i, m in enumerate(metrics)}, table


def run_sensitivity(
    params: Params,
    profile,
    config: SimConfig,
    out,
    *,
    samples: int,
    spread: float = 0.1,
    ranges=None,
    case=None,
    progress=None,
    force: bool = False,
    resume: bool = False,
    metrics=MAIN_METRICS,
    seed: int = 0,
    chunk_size: int = SOBOL_CHUNK,
) -> dict:
    """Elasticities and Sobol' indices of ``metrics`` for the case ``(params, profile,
    config)``, written into the folder ``out`` (created if need be; see the module
    docstring for the files).

    Args:
        samples: Sobol' base samples N (N·(d + 2) runs; a power of two keeps the Sobol'
            sequence balanced).
        spread: relative spread of the default ranges (:func:`~clutchjax.studies.sensitivity.relative_ranges`
            around ``params``) when ``ranges`` is None.
        ranges: ``{path: (lo, hi, why)}``, e.g. from :func:`~clutchjax.studies.sensitivity.load_ranges`.
        case: what the texts call the run: a string, or a dict such as ``{"strategy":
            "sigmoid", "params_file": "my.toml"}`` (stored in sobol.json as given).
        progress: callable receiving progress lines (the warnings go through :mod:`warnings`).
        force: recompute everything (stored elasticities and chunks are deleted first).
        resume: reuse the stored elasticities and Sobol' chunks that belong to this run.

    Returns:
        A JSON-ready summary: ``case``, ``case_text``, ``out``, ``elasticities``
        ({metric: {path: value}}), ``base_values``, ``elasticities_reused``,
        ``elasticity_wall_s``, ``sobol`` ({"n", "runs", "seed", "sampling", "confidence",
        "ranges", "metrics": {metric: {path: {"first", "first_ci", "total", "total_ci"}}}}),
        ``sobol_wall_s``, ``warnings`` and ``files`` (the names written).
    """
    say = progress or (lambda m: None)
    if force and resume:
        raise ParameterError("force and resume exclude each other: force recomputes everything, resume reuses what is stored")
    run = _checked_run(params, profile, config, out, samples=samples, spread=spread, ranges=ranges, case=case, metrics=metrics, chunk_size=chunk_size)
    record = _prepare_folder(run.out, force)
    say(f"case: {run.text}")
    values, table, reused, elasticity_s = _write_elasticities(run, params, config, record, resume, say)
    study, sobol_s = _write_sobol(run, params, config, samples, seed, chunk_size, say)
    return _summary(run, values, table, reused, elasticity_s, study, sobol_s)


class _Checked(NamedTuple):
    """The inputs of :func:`run_sensitivity` once checked, and what they determine."""

    profile: Any  #: the profile pytree
    case: Any  #: the case as given (checked to be JSON-ready)
    metrics: tuple  #: the metric names
    ranges: dict  #: the Sobol' ranges {path: (lo, hi, why)}
    runs: int  #: the Sobol' runs, N·(d + 2)
    paths: list  #: the scalar parameter paths of the elasticities
    ident: Any  #: the identity of the elasticity record
    out: Path  #: the output folder
    text: str  #: the case's line (:func:`case_text`)


def _checked_run(params, profile, config, out, *, samples, spread, ranges, case, metrics, chunk_size) -> _Checked:
    """Every check of :func:`run_sensitivity` (its arguments, the ranges, the metrics, the
    Sobol' budget, the output folder) before any work; raises :class:`ParameterError`."""
    if not isinstance(config, SimConfig):
        raise ParameterError(f"config = {config!r} must be a clutchjax.SimConfig")
    validate(params)
    check_step(params, config)
    profile = as_profile(profile)
    case = _check_case(case)
    spread = check_spread(spread)
    metrics = check_metrics(metrics, config)
    ranges = relative_ranges(params, spread) if ranges is None else ranges
    ranges = check_ranges(params, ranges, profile, config)
    budget = sobol_budget(params, config, samples, ranges, chunk_size, runs_option="samples", chunk_option=f"the Sobol' chunk ({chunk_size} runs)")
    plan = thermal_plan(params, config)
    paths = scalar_parameter_paths(params)
    try:
        ident = identity(kind=ELASTICITY_KIND, params=params, profile=profile, config=config, plan=plan, metrics=list(metrics), paths=paths)
    except TypeError:
        raise ParameterError(f"a profile of type {type(profile).__name__} cannot be stored and resumed; use a profile pytree") from None
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ParameterError(f"out {str(out)!r} exists and is not a folder")
    text = case_text(case, params, profile, config)
    return _Checked(profile, case, metrics, ranges, budget["runs"], paths, ident, out, text)


def _prepare_folder(out: Path, force: bool) -> Path:
    """Create the folder ``out`` and remove its finished outputs (rewritten at the end) and
    any stale temporary; with ``force`` also the stored results (the elasticity record and
    the Sobol' chunks). Returns the path of the elasticity record."""
    out.mkdir(parents=True, exist_ok=True)
    remove_stale_temporaries(out)  # left by a run that was killed while writing
    for name in OUTPUT_FILES:
        (out / name).unlink(missing_ok=True)
    record = out / ELASTICITY_RECORD
    if force:
        record.unlink(missing_ok=True)
        clear_chunks(out / "chunks")
    return record


def _write_elasticities(run: _Checked, params, config, record: Path, resume: bool, say):
    """The elasticities (one reverse pass, or with ``resume`` this run's stored record,
    which a new pass is saved as) and their files ``elasticities.md``, ``.json``, ``.png``.
    Returns ``(values, table, reused, wall time [s])``."""
    t0 = time.perf_counter()
    stored = _load_elasticities(record, run.ident, run.metrics, run.paths, say) if resume else None
    reused = stored is not None
    if reused:
        values, table = stored
    else:
        values, table, _ = elasticity_pass(params, run.profile, config, run.metrics, say)
        matrix = np.array([[table[m][p] for p in run.paths] for m in run.metrics])
        save_record(record, ELASTICITY_KIND, run.ident, elasticities=matrix, values=np.array([values[m] for m in run.metrics]))
    elasticity_s = time.perf_counter() - t0
    atomic_write_text(run.out / "elasticities.md", _elasticities_md(table, values, run.text))
    el_json = {"case": run.case, "case_text": run.text, "base_values": values, "elasticities": table}
    atomic_write_text(run.out / "elasticities.json", json.dumps(json_ready(el_json), indent=2) + "\n")
    sensitivity_plots.elasticity_bars(table, run.out / "elasticities.png", title=f"Elasticities ∂ln m/∂ln p: {run.text}")
    return values, table, reused, elasticity_s


def _write_sobol(run: _Checked, params, config, samples, seed, chunk_size, say):
    """The Sobol' study (its runs stored as chunks in ``chunks/``) and its files
    ``sobol.json``, ``sobol.md``, ``sobol.png``, ``sobol_convergence.png``. Returns
    ``(study with the case, wall time [s])``."""
    out, text = run.out, run.text
    d = len(run.ranges)
    say(f"Sobol': {samples} base samples x {d + 2} = {run.runs} runs over {d} inputs")
    t0 = time.perf_counter()
    kw = dict(n=samples, ranges=run.ranges, metrics=run.metrics, seed=seed, chunk_size=chunk_size, progress=say, out=out / "chunks", runs_option="samples")
    study = sobol_study(params, run.profile, config, **kw)  # its warnings also go through warnings.warn (one line each on the command line)
    sobol_s = time.perf_counter() - t0
    study = {**study, "case": run.case, "case_text": text}
    atomic_write_text(out / "sobol.json", json.dumps(json_ready(study), indent=2) + "\n")
    atomic_write_text(out / "sobol.md", _sobol_md(study, text))
    sensitivity_plots.sobol_bars(study, out / "sobol.png")
    sensitivity_plots.sobol_convergence(study, out / "sobol_convergence.png")
    return study, sobol_s


def _summary(run: _Checked, values, table, reused, elasticity_s, study, sobol_s) -> dict:
    """The JSON-ready summary that :func:`run_sensitivity` returns."""
    indices = {
        name: {p: {k: s[k][j] for k in ("first", "first_ci", "total", "total_ci")} for j, p in enumerate(study["parameters"])}
        for name, s in study["metrics"].items()
    }
    sobol = {k: study[k] for k in ("n", "runs", "seed", "sampling", "confidence", "resamples", "ranges")}
    summary = {
        "case": run.case,
        "case_text": run.text,
        "out": str(run.out),
        "elasticities": table,
        "base_values": values,
        "elasticities_reused": reused,
        "elasticity_wall_s": elasticity_s,
        "sobol": {**sobol, "metrics": indices},
        "sobol_wall_s": sobol_s,
        "warnings": list(study["warnings"]),
        "files": list(OUTPUT_FILES) + [ELASTICITY_RECORD, "chunks/"],
    }
    return json_ready(summary)
