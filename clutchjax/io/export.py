"""A run folder: one simulation's histories, thermal field, metrics and exact inputs on disk.

:func:`write_run` writes (docs/OUTPUTS.md lists every file and variable with its unit):

- ``history.csv``, ``history.npz``: the saved histories, one row per saved time, columns
  named like the metrics, unit last (``time_s``, ``speed_engine_rad_s``, ...); with the
  thermal field also its scalar histories (``peak_temperature_C``, ...);
- ``thermal.npz`` (with the thermal field): the radial and the axial line over time, the
  field snapshots and their times, the field at t_end, the node coordinates ``r_m``, ``z_m``
  [m]; ``thermal_lines.csv``, the lines in long form, only with ``lines_csv``;
- ``metrics.json``; the inputs ``params.toml``, ``profile.json`` (when the profile can be
  written: not a plain callable), ``config.json``, ``initial_state.npz`` (when given);
  ``run.mat`` (``mat=True``);
- ``run.json`` last: the manifest (version, time, every file with its SHA-256, every
  variable with its unit, shape and file). A folder without a valid ``run.json`` is an
  incomplete run.

:func:`load_run` reads a folder back after checking every checksum; :func:`plottable`
lists its variables. Every file is written atomically (:mod:`clutchjax.io.files`).
"""

from __future__ import annotations

import dataclasses
import datetime
import hashlib
import json
import math
import zipfile
from pathlib import Path
from typing import Any

import jax
import numpy as np

from ..model.config import SimConfig
from ..model.params import ParameterError, Params, short_repr, validate
from ..model.pressure import as_profile
from ..model.state import State
from ..sim.results import HISTORY_FIELDS, THERMAL_ARRAYS, THERMAL_HISTORY_FIELDS, VARIABLE_UNITS, Result
from .files import (
    atomic_save_npz,
    atomic_write,
    atomic_write_text,
    check_input_file,
    json_ready,
    load_params,
    load_profile,
    read_data_file,
    remove_stale_temporaries,
    save_params,
    save_profile,
)
from .state_files import load_state, save_state
from .version import package_version

__all__ = ["write_run", "load_run", "plottable", "Run", "RUN_FORMAT", "RUN_FILES", "LINE_VARIABLES"]

RUN_FORMAT = "clutchjax-run/1"

# Every file a run folder may hold (force=True replaces these and nothing else).
RUN_FILES = (
    "history.csv",
    "history.npz",
    "thermal_lines.csv",
    "thermal.npz",
    "metrics.json",
    "params.toml",
    "profile.json",
    "config.json",
    "initial_state.npz",
    "run.mat",
    "run.json",
)

# The thermal histories that are lines (one value per node and saved time): in thermal.npz.
LINE_VARIABLES = ("radial_line_C", "axial_line_C")

_CHUNK = 1 << 20


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with path.open("rb") as fh:
        for block in iter(lambda: fh.read(_CHUNK), b""):
            h.update(block)
    return h.hexdigest()


def _csv_number(x) -> str:
    # 17 significant digits: the float64 value reads back exactly; NaN/inf as pandas reads them
    x = float(x)
    return repr(x) if math.isfinite(x) else ("nan" if math.isnan(x) else ("inf" if x > 0 else "-inf"))


def _csv(columns: dict) -> str:
    names = list(columns)
    cols = [np.asarray(columns[n], dtype=float) for n in names]
    lines = [",".join(names)]
    lines += [",".join(_csv_number(c[i]) for c in cols) for i in range(len(cols[0]))]
    return "\n".join(lines) + "\n"


def _lines_csv(thermal: dict, time_s: np.ndarray) -> str:
    """The two lines in long form: one row per (line, node, saved time)."""
    rows = ["line,node,time_s,r_m,z_m,temperature_C"]
    r, z = thermal["r_m"], thermal["z_m"]
    for line, values, coord in (("radial", thermal["radial_line_C"], "r"), ("axial", thermal["axial_line_C"], "z")):
        for node in range(values.shape[1]):
            # the radial line runs along r at z = radial_line_z_m; the axial line along z at r = axial_line_r_m
            rr = _csv_number(r[node]) if coord == "r" else _csv_number(thermal["axial_line_r_m"])
            zz = _csv_number(thermal["radial_line_z_m"]) if coord == "r" else _csv_number(z[node])
            rows += [f"{line},{node},{_csv_number(t)},{rr},{zz},{_csv_number(v)}" for t, v in zip(time_s, values[:, node])]
    return "\n".join(rows) + "\n"


def _config_dict(config: SimConfig) -> dict:
    return json_ready(dataclasses.asdict(config))


def config_from_dict(data: dict, source: str = "config.json") -> SimConfig:
    """The :class:`SimConfig` that ``config.json`` describes (lists become the tuples
    SimConfig takes; unknown keys are an error naming the key)."""
    if not isinstance(data, dict):
        raise ParameterError(f"{source}: expected a JSON object of SimConfig fields, got {type(data).__name__}")
    names = {f.name for f in dataclasses.fields(SimConfig)}
    unknown = sorted(set(data) - names)
    if unknown:
        raise ParameterError(f"{source}: unknown key {unknown[0]!r}; valid keys: {', '.join(sorted(names))}")
    return SimConfig(**{k: tuple(v) if isinstance(v, list) else v for k, v in data.items()})


def _matlab(x):
    # savemat: None has no MATLAB value (a NaN metric); bools become logical-like uint8
    if x is None:
        return np.nan
    if isinstance(x, list):
        return np.asarray([np.nan if v is None else v for v in x])
    return x


def _prepare_folder(out: Path, force: bool) -> None:
    if out.exists() and not out.is_dir():
        raise ParameterError(f"out_dir {str(out)!r} exists and is not a folder")
    if out.is_dir() and any(out.iterdir()):
        if not force:
            raise ParameterError(f"out_dir {str(out)!r} exists and is not empty; pass force=True to replace its run files")
        # the manifest goes first: until the new one is written the folder is an incomplete run,
        # never the old run's manifest over new files
        (out / "run.json").unlink(missing_ok=True)
        remove_stale_temporaries(out)
    out.mkdir(parents=True, exist_ok=True)


def write_run(
    out_dir,
    result: Result,
    *,
    params: Params,
    profile,
    config: SimConfig,
    initial_state=None,
    mat: bool = False,
    force: bool = False,
    metadata: dict | None = None,
    lines_csv: bool = False,
) -> list[Path]:
    """Write one run's folder (module docstring; docs/OUTPUTS.md) and return the paths
    written, ``run.json`` last.

    Args:
        out_dir: the folder; created (with its parents). An existing non-empty folder is
            refused unless ``force``, which replaces the files of :data:`RUN_FILES` there
            (removing those this run does not write) and leaves any other file alone.
        result: the :class:`Result` of one run (not a batch) of ``params``, ``profile``,
            ``config`` (from ``initial_state`` when given).
        params, profile, config, initial_state: the run's exact inputs, written so that the
            folder reproduces it (:func:`load_run`'s ``params``, ``profile``, ``config``).
            ``profile`` is a profile pytree or a strategy name; a plain callable cannot be
            written (``run.json`` records that, and ``profile.json`` is skipped).
        mat: also write ``run.mat`` (MATLAB: ``load run.mat``) with the same arrays and a
            ``metrics`` struct (scipy.io.savemat).
        metadata: a JSON-ready dict stored in ``run.json`` under ``metadata`` (the command line, ...).
        lines_csv: also write the thermal lines as CSV (``thermal_lines.csv``, long form: about
            80 MB for the paper case); they are always in ``thermal.npz``.

    Raises:
        ParameterError: a bad argument (named), an existing non-empty folder without
            ``force``, a batched result, before anything is written.
    """
    data, metadata_text = _checked_run(result, params, config, initial_state, metadata)
    # a strategy name is written as its profile; a callable is kept as given (as_profile would
    # warn that it recompiles, which is no concern here: it is only recorded as not writable)
    profile = as_profile(profile) if isinstance(profile, str) else profile

    out = Path(out_dir)
    _prepare_folder(out, force)
    written, variables = _write_results(out, data, lines_csv)
    inputs, profile_note = _write_inputs(out, params, profile, config, initial_state)
    written += inputs
    if mat:
        written.append(_write_mat(out, data))
    _remove_stale(out, written)
    manifest = _run_manifest(data, written, variables, profile_note, initial_state is not None, metadata_text)
    written.append(atomic_write_text(out / "run.json", json.dumps(manifest, indent=1, allow_nan=False) + "\n"))
    return written


def _checked_run(result, params, config, initial_state, metadata) -> tuple[dict, str]:
    """The checks of :func:`write_run`'s arguments, before anything is written: returns
    ``(result.to_dict(), metadata as JSON text)``; raises :class:`ParameterError`."""
    if not isinstance(result, Result):
        raise ParameterError(f"result must be a clutchjax.Result, got {type(result).__name__}")
    if not isinstance(config, SimConfig):
        raise ParameterError(f"config must be a clutchjax.SimConfig, got {type(config).__name__}")
    validate(params)
    if initial_state is not None and not isinstance(initial_state, State):
        raise ParameterError(f"initial_state must be a clutchjax.State or None, got {type(initial_state).__name__}")
    if metadata is not None and not isinstance(metadata, dict):
        raise ParameterError(f"metadata must be a dict or None, got {type(metadata).__name__}")
    data = result.to_dict()
    time_s = data["history"]["time_s"]
    if time_s.ndim != 1:
        raise ParameterError(f"result.history.time_s has shape {time_s.shape}: write_run takes one run, not a batch (index one member first)")
    if (data["thermal"] is not None) != bool(config.thermal):
        raise ParameterError(f"config.thermal = {config.thermal} does not match the result (thermal part {'present' if data['thermal'] else 'absent'})")
    try:
        metadata_text = json.dumps(json_ready(metadata or {}), allow_nan=False)
    except (TypeError, ValueError) as e:
        raise ParameterError(f"metadata must be JSON-ready: {e}") from None
    return data, metadata_text


def _series(data: dict) -> dict:
    """The histories at the saved times: the driveline's and, with the thermal field, its
    scalar histories (the lines go to ``thermal.npz``)."""
    series = dict(data["history"])
    thermal = data["thermal"]
    if thermal is not None:
        series.update({k: thermal[k] for k in THERMAL_HISTORY_FIELDS if k not in LINE_VARIABLES})
    return series


def _write_results(out: Path, data: dict, lines_csv: bool = False) -> tuple[list[Path], dict[str, dict]]:
    """Write the results (``history.csv``, ``history.npz``; with the thermal field
    ``thermal.npz``, and ``thermal_lines.csv`` with ``lines_csv``; ``metrics.json``), in that order. Returns the
    paths written and the manifest's entry of every variable (unit, shape, file, dtype)."""
    written: list[Path] = []
    variables: dict[str, dict] = {}
    thermal = data["thermal"]
    series = _series(data)
    written.append(atomic_write_text(out / "history.csv", _csv(series)))
    written.append(atomic_save_npz(out / "history.npz", **series))
    for name, v in series.items():
        variables[name] = {"unit": VARIABLE_UNITS[name], "shape": list(v.shape), "file": "history.npz", "dtype": v.dtype.name}
    if thermal is not None:
        arrays = {k: thermal[k] for k in (*LINE_VARIABLES, *THERMAL_ARRAYS) if k in thermal}
        if lines_csv:
            written.append(atomic_write_text(out / "thermal_lines.csv", _lines_csv(thermal, data["history"]["time_s"])))
        written.append(atomic_save_npz(out / "thermal.npz", **arrays))
        for name, v in arrays.items():
            variables[name] = {"unit": VARIABLE_UNITS[name], "shape": list(v.shape), "file": "thermal.npz", "dtype": v.dtype.name}
    written.append(atomic_write_text(out / "metrics.json", json.dumps(data["metrics"], indent=1, allow_nan=False) + "\n"))
    return written, variables


def _write_inputs(out: Path, params: Params, profile, config: SimConfig, initial_state) -> tuple[list[Path], dict]:
    """Write the run's exact inputs (``params.toml``, ``profile.json`` when the profile can
    be written, ``config.json``, ``initial_state.npz`` when given), in that order. Returns
    the paths written and the manifest's note on the profile (saved or why not)."""
    written = [save_params(params, out / "params.toml")]
    profile_note = {"saved": True, "type": type(profile).__name__}
    try:
        written.append(save_profile(profile, out / "profile.json", pressure_max_Pa=float(params.clutch.pressure_max_Pa)))
    except ParameterError as e:
        profile_note = {"saved": False, "type": type(profile).__name__, "reason": str(e)}
    written.append(atomic_write_text(out / "config.json", json.dumps(_config_dict(config), indent=1, allow_nan=False) + "\n"))
    if initial_state is not None:
        written.append(save_state(initial_state, out / "initial_state.npz"))
    return written, profile_note


def _write_mat(out: Path, data: dict) -> Path:
    """Write ``run.mat``: the histories and thermal arrays, a ``metrics`` struct and the units."""
    from scipy.io import savemat  # scipy comes with jax; only a MATLAB export needs it

    thermal = data["thermal"]
    contents = {**_series(data), **({k: thermal[k] for k in (*LINE_VARIABLES, *THERMAL_ARRAYS) if k in thermal} if thermal else {})}
    contents["metrics"] = {k: _matlab(v) for k, v in data["metrics"].items()}
    contents["units"] = {k: VARIABLE_UNITS[k] for k in contents if k in VARIABLE_UNITS}
    return atomic_write(out / "run.mat", lambda fh: savemat(fh, contents, oned_as="column"))


def _remove_stale(out: Path, written: list[Path]) -> None:
    """Remove the run files of an earlier run in this folder that this run did not write
    (they would not be this run's); ``run.json`` is written next."""
    names = {p.name for p in written}
    for stale in RUN_FILES:
        if stale not in names and stale != "run.json":
            (out / stale).unlink(missing_ok=True)


def _run_manifest(data: dict, written: list[Path], variables: dict, profile_note: dict, initial_state: bool, metadata_text: str) -> dict:
    """The contents of ``run.json``: the format, the versions, the time, every file written
    with its SHA-256 and size, every variable with its unit, shape and file, the metadata."""
    version = package_version()
    time_s = data["history"]["time_s"]
    return {
        "format": RUN_FORMAT,
        "clutchjax_version": version,
        "jax_version": jax.__version__,
        "created_utc": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "dtype": time_s.dtype.name,
        "thermal": data["thermal"] is not None,
        "n_saved": int(time_s.shape[0]),
        "profile": profile_note,
        "initial_state": initial_state,
        "files": {p.name: {"sha256": _sha256(p), "bytes": p.stat().st_size} for p in written},
        "variables": variables,
        "units": {name: v["unit"] for name, v in variables.items()},
        "metadata": json.loads(metadata_text),
    }


@dataclasses.dataclass(frozen=True)
class Run:
    """A run folder read back and verified by :func:`load_run`.

    Attributes:
        path: the folder.
        manifest: ``run.json`` as a dict.
        variables: every saved array by name (histories (n_saved,), lines (n_saved, nodes),
            snapshots, final field, coordinates), in :data:`~clutchjax.sim.results.VARIABLE_UNITS` order.
        units: the unit of each variable.
        metrics: ``metrics.json`` (NaN as None).
        time_s: the saved times [s] (``variables["time_s"]``).
    """

    path: Path
    manifest: dict
    variables: dict
    units: dict
    metrics: dict
    time_s: Any

    @property
    def params(self) -> Params:
        """The run's parameters (``params.toml``)."""
        return load_params(self.path / "params.toml")

    @property
    def profile(self):
        """The run's profile (``profile.json``); ParameterError when it was not saved."""
        if not self.manifest["profile"]["saved"]:
            raise ParameterError(f"{self.path}: the profile ({self.manifest['profile']['type']}) was not saved: {self.manifest['profile'].get('reason', '')}")
        return load_profile(self.path / "profile.json")

    @property
    def config(self) -> SimConfig:
        """The run's :class:`SimConfig` (``config.json``)."""
        return config_from_dict(read_data_file(self.path / "config.json", "configuration file", "json", needs=2), source=str(self.path / "config.json"))

    @property
    def initial_state(self):
        """The run's initial state (``initial_state.npz``), or None (the default start)."""
        return load_state(self.path / "initial_state.npz") if self.manifest.get("initial_state") else None


MAX_RUN_FILE_BYTES = 8 * 2**30  # the largest file of a run folder read back: a one-hour run's histories are well below


def _manifest(folder: Path) -> dict:
    """``run.json`` of ``folder``, read through the checked reader (size, nesting, integers)
    and checked for its layout: every ``files`` entry a run file with its SHA-256 and size,
    every ``variables`` entry a unit, a shape and the ``.npz`` file that holds it."""
    path = folder / "run.json"
    if not folder.is_dir():
        raise ParameterError(f"run folder {str(folder)!r} does not exist or is not a folder")
    if not path.exists():
        raise ParameterError(f"{str(path)!r} is missing: {str(folder)!r} is not a finished run folder (clutchjax simulate --out writes run.json last)")
    manifest = read_data_file(path, "run manifest", "json", needs=4)
    where = repr(str(path))
    if not isinstance(manifest, dict) or manifest.get("format") != RUN_FORMAT:
        got = manifest.get("format") if isinstance(manifest, dict) else type(manifest).__name__
        raise ParameterError(f"{where} is not a run manifest of format {RUN_FORMAT!r} (format {short_repr(got)})")
    for key in ("files", "variables", "units"):
        if not isinstance(manifest.get(key), dict):
            raise ParameterError(f"{where} lacks its {key!r} table")
    n_saved = manifest.get("n_saved")
    if not isinstance(n_saved, int) or isinstance(n_saved, bool) or n_saved < 1:
        raise ParameterError(f"{where}: n_saved = {short_repr(n_saved)} must be a whole number of saved times, at least 1")
    for name, entry in manifest["files"].items():
        if Path(name).name != name or name not in RUN_FILES:
            raise ParameterError(f"{where} lists {short_repr(name)}, which is not a run file")
        sha, size = (entry.get("sha256"), entry.get("bytes")) if isinstance(entry, dict) else (None, None)
        if not (isinstance(sha, str) and len(sha) == 64 and isinstance(size, int) and not isinstance(size, bool) and size >= 0):
            raise ParameterError(f"{where}: files.{name} = {short_repr(entry)} must be a table of its sha256 (64 hex digits) and its size in bytes")
    for name, entry in manifest["variables"].items():
        ok = isinstance(entry, dict) and isinstance(entry.get("unit"), str) and entry["unit"] and entry.get("file") in ("history.npz", "thermal.npz")
        shape = entry.get("shape") if isinstance(entry, dict) else None
        ok = ok and isinstance(shape, list) and all(isinstance(n, int) and not isinstance(n, bool) and n >= 0 for n in shape)
        if not ok:
            raise ParameterError(
                f"{where}: variables.{short_repr(name)} = {short_repr(entry)} must be a table of its unit, its shape (whole numbers) and its file (history.npz or thermal.npz)"
            )
    return manifest


def _check_files(folder: Path, manifest: dict) -> None:
    """Every file ``run.json`` lists: a regular file of the size listed (at most
    :data:`MAX_RUN_FILE_BYTES`, checked before it is read) with the SHA-256 listed."""
    for name, entry in manifest["files"].items():
        path = folder / name
        label = repr(str(path))
        try:
            size = check_input_file(path, label, MAX_RUN_FILE_BYTES).st_size
        except FileNotFoundError:
            raise ParameterError(f"{label} is missing (listed in run.json)") from None
        if size != entry["bytes"]:
            raise ParameterError(f"{label} is {size} bytes, run.json lists {entry['bytes']}: it was altered or is another run's")
        if _sha256(path) != entry["sha256"]:
            raise ParameterError(f"{label} does not match its checksum in run.json: it was altered or is another run's")


def _arrays(folder: Path, file: str) -> dict:
    """The arrays of one ``.npz`` of a run folder, each a real number array (a checksum
    proves the file is the one listed, not that a tool other than clutchjax wrote numbers)."""
    label = repr(str(folder / file))
    try:
        with open(folder / file, "rb") as fh, np.load(fh, allow_pickle=False) as npz:  # closed also when NumPy refuses it
            arrays = {k: npz[k] for k in npz.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as e:
        raise ParameterError(f"{label} cannot be read as NumPy arrays: {str(e).splitlines()[0] if str(e) else type(e).__name__}") from None
    for k, a in arrays.items():
        if a.dtype.kind not in "fiub" or a.dtype.itemsize > 8:
            raise ParameterError(f"{label}: {k} holds {a.dtype} values, not real numbers")
    return arrays


def load_run(run_dir) -> Run:
    """Read a run folder written by :func:`write_run`, after checking it is whole and this
    run's: ``run.json`` is there and of this format, every file it lists exists with its
    size and SHA-256, and every variable it lists is in its file with the listed shape;
    then that what it holds is a run (the checksum proves only that each file is the one
    listed): real numbers, the saved times finite and increasing, every history as long as
    the saved times, ``metrics.json`` a table.

    Raises:
        ParameterError: naming the folder or the file that is missing, altered or not a run's.
    """
    folder = Path(run_dir)
    manifest = _manifest(folder)
    _check_files(folder, manifest)
    arrays = {}
    for file in sorted({v["file"] for v in manifest["variables"].values()}):
        if file not in manifest["files"]:
            raise ParameterError(f"{str(folder / file)!r} holds variables but is not listed with a checksum in run.json")
        arrays[file] = _arrays(folder, file)
    variables, units = {}, {}
    order = {name: i for i, name in enumerate(VARIABLE_UNITS)}
    for name in sorted(manifest["variables"], key=lambda n: (order.get(n, len(order)), n)):
        entry = manifest["variables"][name]
        held = arrays[entry["file"]]
        if name not in held or list(held[name].shape) != list(entry["shape"]):
            raise ParameterError(f"{str(folder / entry['file'])!r} lacks {name!r} of shape {tuple(entry['shape'])} listed in run.json")
        variables[name], units[name] = held[name], entry["unit"]
    if "time_s" not in variables:
        raise ParameterError(f"{str(folder / 'history.npz')!r} lacks time_s")
    _check_histories(folder, manifest["n_saved"], variables)
    metrics_path = folder / "metrics.json"
    if "metrics.json" not in manifest["files"]:
        raise ParameterError(f"{str(metrics_path)!r} is not listed in run.json")
    metrics = read_data_file(metrics_path, "metrics file", "json", needs=2)
    if not isinstance(metrics, dict):
        raise ParameterError(f"{str(metrics_path)!r} holds {type(metrics).__name__}, not a table of metrics")
    return Run(folder, manifest, variables, units, metrics, variables["time_s"])


def _check_histories(folder: Path, n_saved: int, variables: dict) -> None:
    """The saved times: ``n_saved`` finite, increasing values; every history and line as many rows."""
    t = variables["time_s"]
    label = repr(str(folder / "history.npz"))
    if t.shape != (n_saved,) or not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
        raise ParameterError(f"{label}: time_s must be {n_saved} finite, increasing saved times (run.json's n_saved); it holds shape {t.shape}")
    for name in (*HISTORY_FIELDS, *THERMAL_HISTORY_FIELDS, *LINE_VARIABLES):
        if name in variables and variables[name].shape[:1] != (n_saved,):
            raise ParameterError(f"{label}: {name} has {variables[name].shape[:1] or 'no'} rows, time_s {n_saved}: not one run's histories")


def plottable(run_dir) -> dict[str, str]:
    """The variables of a run folder that ``clutchjax plot`` can draw against time, name →
    unit, in a stable order (the histories as in :data:`~clutchjax.sim.results.HISTORY_FIELDS`,
    then the thermal histories, lines included). Reads and verifies ``run.json`` only (the
    files' checksums too), not the arrays."""
    folder = Path(run_dir)
    manifest = _manifest(folder)
    _check_files(folder, manifest)
    n_saved = manifest["n_saved"]
    time_series = [n for n in (*HISTORY_FIELDS, *THERMAL_HISTORY_FIELDS) if n != "time_s" and n in manifest["variables"]]
    return {n: manifest["variables"][n]["unit"] for n in time_series if manifest["variables"][n]["shape"][:1] == [n_saved]}
