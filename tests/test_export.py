"""Run folders (clutchjax.io.export): what is written is the in-memory Result, read back
independently (csv, hashlib, scipy.io); the folder reproduces the run; a damaged folder is
refused; the plots of clutchjax.report.run_plots."""

import csv
import dataclasses
import hashlib
import json
import math

import jax
import numpy as np
import pytest

import clutchjax as cj
from clutchjax.io import files
from clutchjax.model.config import SimConfig
from clutchjax.io.export import RUN_FILES, load_run, plottable, write_run
from clutchjax.model.params import ParameterError
from clutchjax.sim.results import HISTORY_FIELDS, THERMAL_HISTORY_FIELDS, VARIABLE_UNITS, History, ThermalHistory

THERMAL = SimConfig(n_radial=21, n_axial=11, t_end_s=1.5, save_dt_s=1e-2)
DRIVELINE = SimConfig(thermal=False, t_end_s=0.3, save_dt_s=1e-2)


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    params = cj.Params()
    result = cj.simulate(params, "sigmoid", THERMAL)
    folder = tmp_path_factory.mktemp("runs") / "sigmoid"
    written = write_run(folder, result, params=params, profile="sigmoid", config=THERMAL, mat=True, metadata={"argv": ["simulate"]}, lines_csv=True)
    return folder, result, written, params


@pytest.fixture(scope="module")
def driveline():
    """One driveline-only run (compiled once for the tests that need one), from an explicit
    initial state: a run continued from its final state is then the same program."""
    params = cj.Params()
    start = jax.tree_util.tree_map(np.asarray, cj.Simulation(params, DRIVELINE).initial_state())  # strong dtypes, as a final state has
    return cj.simulate(params, "sigmoid", DRIVELINE, initial_state=start)


def _read_csv(path):
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    return rows[0], rows[1:]


def test_to_dict_is_the_result_with_a_unit_for_every_array(run, driveline):
    _, result, _, _ = run
    d = result.to_dict()
    assert set(d) == {"metrics", "history", "thermal", "units"}
    assert d["metrics"] == result.metrics_dict()
    for f in dataclasses.fields(History):
        np.testing.assert_array_equal(d["history"][f.name], np.asarray(getattr(result.history, f.name)))
    for f in dataclasses.fields(ThermalHistory):
        np.testing.assert_array_equal(d["thermal"][f.name], np.asarray(getattr(result.thermal.history, f.name)))
    np.testing.assert_array_equal(d["thermal"]["final_field_C"], np.asarray(result.final_state.field_C))
    np.testing.assert_array_equal(d["thermal"]["field_C"], np.asarray(result.thermal.field_C))
    assert d["thermal"]["radial_line_C"].shape == (151, 21) and d["thermal"]["axial_line_C"].shape == (151, 11)
    assert set(d["units"]) == set(d["history"]) | set(d["thermal"])
    assert all(isinstance(v, np.ndarray) for v in d["history"].values())
    # every History and ThermalHistory field has its unit, once
    assert set(HISTORY_FIELDS) == {f.name for f in dataclasses.fields(History)}
    assert set(THERMAL_HISTORY_FIELDS) == {f.name for f in dataclasses.fields(ThermalHistory)}
    none = driveline.to_dict()
    assert none["thermal"] is None and set(none["units"]) == set(HISTORY_FIELDS)


def test_the_written_files_are_the_result(run):
    folder, result, written, _ = run
    assert [p.name for p in written][-1] == "run.json"
    assert {p.name for p in written} == set(RUN_FILES) - {"initial_state.npz"}
    header, rows = _read_csv(folder / "history.csv")
    scalars = [n for n in THERMAL_HISTORY_FIELDS if n not in ("radial_line_C", "axial_line_C")]
    assert header == list(HISTORY_FIELDS) + scalars and header[0] == "time_s"
    table = np.array(rows, dtype=float)
    for i, name in enumerate(header):
        source = result.history if name in HISTORY_FIELDS else result.thermal.history
        np.testing.assert_array_equal(table[:, i], np.asarray(getattr(source, name)), err_msg=name)  # exact: 17 digits
    with np.load(folder / "thermal.npz") as npz:
        np.testing.assert_array_equal(npz["radial_line_C"], np.asarray(result.thermal.history.radial_line_C))
        np.testing.assert_array_equal(npz["field_C"], np.asarray(result.thermal.field_C))
        np.testing.assert_array_equal(npz["snapshot_times_s"], np.asarray(result.thermal.snapshot_times_s))
        np.testing.assert_array_equal(npz["final_field_C"], np.asarray(result.final_state.field_C))
        np.testing.assert_array_equal(npz["r_m"], np.asarray(result.thermal.r_m))
    # the lines in long form: node j of the radial line at r_m[j] and the line's z
    header, rows = _read_csv(folder / "thermal_lines.csv")
    assert header == ["line", "node", "time_s", "r_m", "z_m", "temperature_C"]
    radial = [r for r in rows if r[0] == "radial" and r[1] == "3"]
    t = np.asarray(result.history.time_s)
    assert [float(r[2]) for r in radial] == t.tolist()
    assert {float(r[3]) for r in radial} == {float(result.thermal.r_m[3])}
    assert [float(r[5]) for r in radial] == np.asarray(result.thermal.history.radial_line_C)[:, 3].tolist()
    assert len(rows) == t.size * (21 + 11)
    metrics = json.loads((folder / "metrics.json").read_text())
    assert metrics == result.metrics_dict() and metrics["params_valid"] is True
    manifest = json.loads((folder / "run.json").read_text())
    for name, entry in manifest["files"].items():
        assert entry["sha256"] == hashlib.sha256((folder / name).read_bytes()).hexdigest(), name
    assert manifest["units"]["jerk_rad_s3"] == "rad/s³" and manifest["variables"]["axial_line_C"]["shape"] == [151, 11]
    assert set(manifest["units"]) == set(manifest["variables"]) and all(manifest["units"][k] == VARIABLE_UNITS[k] for k in manifest["units"])
    assert manifest["metadata"] == {"argv": ["simulate"]} and manifest["profile"]["saved"]


def test_the_mat_file_holds_the_same_arrays(run):
    from scipy.io import loadmat

    folder, result, _, _ = run
    mat = loadmat(folder / "run.mat", squeeze_me=True)
    np.testing.assert_array_equal(mat["speed_driven_rad_s"], np.asarray(result.history.speed_driven_rad_s))
    np.testing.assert_array_equal(mat["axial_line_C"], np.asarray(result.thermal.history.axial_line_C))
    np.testing.assert_array_equal(mat["field_C"], np.asarray(result.thermal.field_C))
    m = mat["metrics"]
    assert float(m["friction_work_J"]) == result.metrics_dict()["friction_work_J"]
    assert bool(m["locked"]) == result.metrics_dict()["locked"]
    assert all(k.isidentifier() and len(k) <= 63 for k in mat if not k.startswith("__"))


def test_the_folder_reproduces_the_run_exactly(run):
    folder, result, _, _ = run
    params = files.load_params(folder / "params.toml")
    profile = files.load_profile(folder / "profile.json")
    data = json.loads((folder / "config.json").read_text())
    # JSON has no tuples: snapshot_times_s comes back as a list
    config = SimConfig(**{k: tuple(v) if isinstance(v, list) else v for k, v in data.items()})
    assert config == THERMAL
    again = cj.simulate(params, profile, config)
    assert again.metrics_dict() == result.metrics_dict()
    loaded = load_run(folder)
    assert loaded.config == THERMAL and loaded.params == params and loaded.initial_state is None
    np.testing.assert_array_equal(loaded.time_s, np.asarray(result.history.time_s))
    assert loaded.metrics == result.metrics_dict()


def test_an_initial_state_and_a_callable_profile(tmp_path, driveline):
    params = cj.Params()
    first = driveline
    start = first.final_state
    later = cj.simulate(params, "sigmoid", DRIVELINE, initial_state=start)
    folder = tmp_path / "later"
    write_run(folder, later, params=params, profile="sigmoid", config=DRIVELINE, initial_state=start)
    loaded = load_run(folder)
    assert "thermal.npz" not in loaded.manifest["files"] and "radial_line_C" not in loaded.variables
    again = cj.simulate(loaded.params, loaded.profile, loaded.config, initial_state=loaded.initial_state)
    assert again.metrics_dict() == later.metrics_dict()
    # a plain callable cannot be written: recorded, and profile.json skipped (the result is
    # another profile's: write_run cannot tell, and running a callable would compile again)
    p_max = float(params.clutch.pressure_max_Pa)
    folder = tmp_path / "fn"
    names = [p.name for p in write_run(folder, first, params=params, profile=lambda t: 0.5 * p_max + 0.0 * t, config=DRIVELINE)]
    assert "profile.json" not in names and not (folder / "profile.json").exists()
    loaded = load_run(folder)
    assert loaded.manifest["profile"]["saved"] is False and "cannot write" in loaded.manifest["profile"]["reason"]
    with pytest.raises(ParameterError, match="not saved"):
        _ = loaded.profile


def test_a_damaged_or_incomplete_folder_is_refused_naming_the_file(run, tmp_path):
    import shutil

    folder = tmp_path / "copy"
    shutil.copytree(run[0], folder)
    load_run(folder)
    original = (folder / "history.npz").read_bytes()
    data = bytearray(original)
    data[len(data) // 2] ^= 1
    (folder / "history.npz").write_bytes(bytes(data))
    with pytest.raises(ParameterError, match=r"history\.npz.*checksum"):
        load_run(folder)
    with pytest.raises(ParameterError, match=r"history\.npz"):
        plottable(folder)
    (folder / "history.npz").write_bytes(original)
    load_run(folder)
    (folder / "metrics.json").unlink()
    with pytest.raises(ParameterError, match=r"metrics\.json.*missing"):
        load_run(folder)
    (folder / "run.json").unlink()
    with pytest.raises(ParameterError, match=r"run\.json.*missing"):
        load_run(folder)


def test_an_existing_folder_needs_force_and_force_replaces_only_run_files(run, driveline, tmp_path):
    folder, result, _, params = run
    target = tmp_path / "out"
    target.mkdir()
    (target / "notes.txt").write_text("mine")
    with pytest.raises(ParameterError, match="not empty"):
        write_run(target, result, params=params, profile="sigmoid", config=THERMAL)
    assert sorted(p.name for p in target.iterdir()) == ["notes.txt"]
    write_run(target, result, params=params, profile="sigmoid", config=THERMAL, force=True)
    assert (target / "thermal.npz").exists()
    # rewritten with a driveline-only run: the thermal files of the earlier run go
    small = driveline
    write_run(target, small, params=params, profile="sigmoid", config=DRIVELINE, force=True)
    assert not (target / "thermal.npz").exists() and not (target / "thermal_lines.csv").exists()
    assert (target / "notes.txt").read_text() == "mine"
    assert load_run(target).config == DRIVELINE
    with pytest.raises(ParameterError, match="config.thermal"):
        write_run(tmp_path / "mismatch", small, params=params, profile="sigmoid", config=THERMAL)


def test_plottable_lists_the_time_series_in_order(run):
    folder = run[0]
    names = plottable(folder)
    assert list(names)[:3] == ["pressure_Pa", "speed_engine_rad_s", "speed_driving_rad_s"]
    assert "time_s" not in names and "field_C" not in names and names["radial_line_C"] == "°C"
    assert list(names) == [n for n in VARIABLE_UNITS if n in names]


def test_plot_variables_one_panel_per_unit(run, tmp_path, monkeypatch):
    from clutchjax.report import run_plots

    folder, result, _, params = run
    other = tmp_path / "later"
    # another sigmoid: the same pytree type, so the same compiled program
    later = cj.Sigmoid(rate_per_s=8.0, midpoint_s=0.6)
    write_run(other, cj.simulate(params, later, THERMAL), params=params, profile=later, config=THERMAL)
    png = tmp_path / "fig.png"
    with pytest.raises(ParameterError, match="valid names: pressure_Pa, speed_engine_rad_s"):
        run_plots.plot_variables([folder, other], ["speed_driven_rad_s", "no_such_variable"], png)
    assert not png.exists()
    captured = {}
    save = run_plots.atomic_save_figure

    def keep(fig, path):
        captured["axes"] = [(ax.get_ylabel(), [(ln.get_label(), ln.get_linestyle(), ln.get_ydata().copy()) for ln in ax.get_lines()]) for ax in fig.axes]
        captured["markevery"] = [ln.get_markevery() for ln in fig.axes[0].get_lines()]
        return save(fig, path)

    monkeypatch.setattr(run_plots, "atomic_save_figure", keep)
    names = ["speed_engine_rad_s", "jerk_rad_s3", "speed_driven_rad_s", "radial_line_C"]
    assert run_plots.plot_variables([folder, other], names, png, labels=["S", "L"]) == png
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    axes = captured["axes"]
    assert [a[0] for a in axes] == ["speed [rad/s]", "sensor jerk [rad/s³]", "hottest node of the radial line [°C]"]  # quantity and unit
    speeds = axes[0][1]
    # both engines hold ~628 rad/s: the later curve would hide the first, and its label says so
    d = np.max(np.abs(speeds[1][2] - speeds[0][2]))
    assert d < 0.01 * 630
    assert [label for label, _, _ in speeds] == [
        "S: engine speed",
        f"L: engine speed (coincides with S: engine speed: max |Δ| {d:.2g} rad/s)",
        "S: driven-disc speed",
        "L: driven-disc speed",
    ]
    assert captured["markevery"][1] == (0.05, 0.1) and captured["markevery"][0] != (0.05, 0.1)  # its markers fall between the other's
    assert speeds[0][1] != speeds[1][1]  # runs differ in line style
    np.testing.assert_array_equal(speeds[2][2], np.asarray(result.history.speed_driven_rad_s))
    # a line is drawn as its hottest node per saved time
    np.testing.assert_array_equal(axes[2][1][0][2], np.asarray(result.thermal.history.radial_line_C).max(axis=1))
    assert math.isclose(axes[2][1][0][2].max(), result.metrics_dict()["peak_temperature_C"], rel_tol=0.05)
    # units on request (r/min, and pressure in MPa by default), legends beside the panels, off the data
    captured.clear()
    run_plots.plot_variables([folder], ["speed_driven_rad_s", "pressure_Pa"], png, units=["rpm"])
    (speed_label, (speed_line,)), (pressure_label, (pressure_line,)) = captured["axes"]
    assert (speed_label, pressure_label) == ("driven-disc speed [r/min]", "pressure [MPa]")
    np.testing.assert_allclose(speed_line[2], np.asarray(result.history.speed_driven_rad_s) * 30 / math.pi, rtol=1e-15)
    np.testing.assert_allclose(pressure_line[2], np.asarray(result.history.pressure_Pa) * 1e-6, rtol=1e-15)
    with pytest.raises(ParameterError, match="units: 'furlongs' is not a unit plot can show; valid: rad/s, rpm"):
        run_plots.plot_variables([folder], ["speed_driven_rad_s"], png, units=["furlongs"])


# -- A folder whose checksums were recomputed after its contents were replaced (by another
# tool, or by hand): the checksum proves only that each file is the one listed, so what the
# files hold is checked too, and `clutchjax plot` refuses it in one line.


def _resealed(folder, change):
    """``change(folder, manifest)`` applied, then every listed file's SHA-256 and size recomputed."""
    manifest = json.loads((folder / "run.json").read_text())
    change(folder, manifest)
    for name, entry in manifest["files"].items():
        if isinstance(entry, dict) and (folder / name).is_file():
            size = (folder / name).stat().st_size
            # a file beyond the reader's size limit is refused before it is hashed: no need to hash it here either
            entry["sha256"] = hashlib.sha256((folder / name).read_bytes()).hexdigest() if size < 2**30 else "0" * 64
            entry["bytes"] = size
    (folder / "run.json").write_text(json.dumps(manifest))


def _npz(folder, file, **changes):
    with np.load(folder / file) as z:
        arrays = {k: z[k] for k in z.files} | changes
    np.savez(folder / file, **{k: v for k, v in arrays.items() if v is not None})


def _sparse(folder, manifest):
    with open(folder / "history.csv", "r+b") as fh:
        fh.truncate(9 * 2**30)  # 9 GiB, sparse: refused by its size before it is read


HOSTILE_FOLDERS = [
    ("garbage-npz", lambda f, m: (f / "history.npz").write_bytes(b"PK\x03\x04" + bytes(range(256)) * 8), "history.npz' cannot be read as NumPy arrays"),
    ("short-time", lambda f, m: (_npz(f, "history.npz", time_s=np.arange(5.0)), m["variables"]["time_s"].__setitem__("shape", [5])), "time_s must be"),
    ("nan-time", lambda f, m: _npz(f, "history.npz", time_s=np.full(m["n_saved"], np.nan)), "time_s must be"),
    ("strings", lambda f, m: _npz(f, "history.npz", jerk_rad_s3=np.array(["x"] * m["n_saved"])), "jerk_rad_s3 holds <U1 values, not real numbers"),
    ("file-entry-a-string", lambda f, m: m["files"].__setitem__("history.npz", "abc"), "files.history.npz = 'abc' must be a table"),
    ("no-unit", lambda f, m: m["variables"]["jerk_rad_s3"].pop("unit"), "variables.'jerk_rad_s3'"),
    ("deep", lambda f, m: m.__setitem__("metadata", json.loads("[" * 200 + "]" * 200)), "nested"),
    ("n-saved-string", lambda f, m: m.__setitem__("n_saved", "many"), "n_saved = 'many'"),
    ("sparse-9-GiB", _sparse, "the limit is 8192 MiB"),
    ("metrics-a-list", lambda f, m: (f / "metrics.json").write_text("[1, 2]"), "not a table of metrics"),
]


@pytest.mark.parametrize("change, match", [c[1:] for c in HOSTILE_FOLDERS], ids=[c[0] for c in HOSTILE_FOLDERS])
def test_a_resealed_folder_with_contents_that_are_not_a_run_is_refused(run, tmp_path, capsys, change, match):
    import shutil

    from cli_helpers import assert_one_line_error
    from cli_helpers import run as cli

    folder = tmp_path / "copy"
    shutil.copytree(run[0], folder)
    _resealed(folder, change)
    assert_one_line_error(*cli(capsys, "plot", folder, "jerk_rad_s3", "--png", tmp_path / "p.png"), match)
    assert not (tmp_path / "p.png").exists()


def test_a_listed_file_that_is_a_fifo_is_refused_without_blocking(run, tmp_path):
    import os
    import shutil

    folder = tmp_path / "copy"
    shutil.copytree(run[0], folder)
    (folder / "history.csv").unlink()
    os.mkfifo(folder / "history.csv")
    with pytest.raises(ParameterError, match="history.csv' is a FIFO"):
        load_run(folder)
    with pytest.raises(ParameterError, match="history.csv' is a FIFO"):
        plottable(folder)


def test_the_lines_csv_is_written_only_on_request(run, tmp_path):
    """The long-form CSV of the thermal lines is about 80 MB for the paper case: by default the
    lines are in thermal.npz alone (simulate --lines-csv, write_run(lines_csv=True) add it)."""
    folder, result, _, params = run
    written = write_run(tmp_path / "plain", result, params=params, profile="sigmoid", config=THERMAL)
    names = {p.name for p in written}
    assert "thermal.npz" in names and "thermal_lines.csv" not in names and not (tmp_path / "plain" / "thermal_lines.csv").exists()
    assert "thermal_lines.csv" in json.loads((folder / "run.json").read_text())["files"]
    load_run(tmp_path / "plain")
