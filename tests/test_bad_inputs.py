"""Inputs that are wrong on purpose, through the command line: each ends with exit status 2
and one line on stderr naming the problem, before any computation, and writes nothing.

(More cases of the same kind: tests/test_cli.py, test_batch.py::test_sweep_bad_ranges,
test_optimize.py; this module covers the rest of the list in issue 8.) Also: the status
flag for a run that goes non-finite, in the CLI and in a batch, and ``clutchjax doctor``.
"""

import json
import os
from pathlib import Path

import numpy as np
import pytest
from cli_helpers import assert_one_line_error, run

import clutchjax as cj
from clutchjax.cli import doctor

PARAM_FILES = [
    # unknown keys
    ("[engine]\nspeed = 6000\n", ".toml", "unknown key engine.speed"),
    ("[gearbox]\nratio = 2\n", ".toml", "unknown table [gearbox]"),
    ('{"fan": {"inertia": 0.6}}', ".json", "unknown key fan.inertia"),
    # wrong types
    ('[fan]\ninertia_kg_m2 = "heavy"\n', ".toml", "fan.inertia_kg_m2 = 'heavy' must be a number"),
    ("[clutch]\nn_pairs = true\n", ".toml", "clutch.n_pairs = True must be a number"),
    ("[clutch]\nmu_static = [0.3]\n", ".toml", "clutch.mu_static = [0.3] must be a number"),
    ("[engine]\nmodel = 3\n", ".toml", "engine.model = 3 must be a string"),
    ('[engine]\nmodel = "diesel"\n', ".toml", "engine.model = 'diesel' is not valid"),
    ('{"fan": 0.6}', ".json", "[fan] must be a table"),
    ("[1, 2]", ".json", "expected a table of subsystems"),
    ('[thermal]\nfade_factors = ["a", "b"]\n', ".toml", "thermal.fade_factors"),
    # NaN / inf
    ("[fan]\ninertia_kg_m2 = nan\n", ".toml", "fan.inertia_kg_m2 = nan is not finite"),
    ("[engine]\npower_limit_W = inf\n", ".toml", "engine.power_limit_W = inf is not finite"),
    ('{"clutch": {"mu_static": NaN}}', ".json", "clutch.mu_static = nan is not finite"),
    ('{"clutch": {"mu_static": -Infinity}}', ".json", "clutch.mu_static = -inf is not finite"),
    ("[clutch]\nmu_static = 1e999\n", ".toml", "clutch.mu_static = inf is not finite"),
    # negative or zero
    ("[fan]\ninertia_kg_m2 = -0.6\n", ".toml", "fan.inertia_kg_m2 = -0.6 is outside the valid range [0.05, 10]"),
    ("[clutch]\ninertia_driven_kg_m2 = 0\n", ".toml", "clutch.inertia_driven_kg_m2 = 0 is outside the valid range"),
    ("[engine]\nspeed_rpm = 0\n", ".toml", "engine.speed_rpm = 0 is outside the valid range (0, 12000]"),
    ("[clutch]\npressure_max_Pa = -1e6\n", ".toml", "clutch.pressure_max_Pa = -1e+06 is outside"),
    ("[thermal]\nconductivity_W_m_K = 0\n", ".toml", "thermal.conductivity_W_m_K = 0 is outside"),
    ("[thermal]\ninitial_temperature_C = -5\n", ".toml", "thermal.initial_temperature_C = -5 is outside"),
    # outside the documented range, above
    ("[shafts]\ninput_stiffness_Nm_rad = 1e10\n", ".toml", "shafts.input_stiffness_Nm_rad = 1e+10 is outside the valid range [1000, 1e+09]"),
    # swapped radii, and cross-field rules
    ("[clutch]\nradius_inner_m = 0.1\nradius_outer_m = 0.05\n", ".toml", "clutch.radius_outer_m = 0.05 must be greater than clutch.radius_inner_m = 0.1"),
    ("[thermal]\nfade_temperatures_C = [0, 300, 250, 400]\n", ".toml", "must be strictly increasing"),
    ("[thermal]\nfade_factors = [1, 1, 0.8]\n", ".toml", "thermal.fade_factors has 3 values"),
    ("[clutch]\nn_pairs = 3\n", ".toml", "clutch.n_pairs = 3 must be an even whole number"),
    # malformed files
    ("[engine\nspeed_rpm = 1\n", ".toml", "malformed"),
    ('{"engine": {"speed_rpm": 1}', ".json", "malformed"),
    (b"\xff\xfe[engine]", ".toml", "p.toml"),
    ("", ".yaml", "unknown extension"),
]


@pytest.mark.parametrize("content,suffix,match", PARAM_FILES, ids=[m for _, _, m in PARAM_FILES])
def test_bad_parameter_file(capsys, tmp_path, content, suffix, match):
    path = tmp_path / f"p{suffix}"
    path.write_bytes(content if isinstance(content, bytes) else content.encode())
    assert_one_line_error(*run(capsys, "simulate", "--params", path, "--t-end", "0.1"), match)


def test_parameter_file_that_is_a_folder(capsys, tmp_path):
    assert_one_line_error(*run(capsys, "simulate", "--params", tmp_path), "is not a file")


@pytest.mark.parametrize(
    "argv,match",
    [
        (["--n-radial", "2"], "config.n_radial = 2 must be an integer in [3, 20001]"),
        (["--n-axial", "1"], "config.n_axial = 1 must be an integer in [3, 20001]"),
        (["--n-radial", "ten"], "invalid int value: 'ten'"),
        (["--thermal-dt", "0.01", "--thermal-solver", "explicit"], "thermal_dt_s = 0.01 s exceeds the stable explicit step"),
        (["--thermal-dt", "0.01"], "thermal_dt_s = 0.01 s must divide the save interval"),
        (["--thermal-solver", "implicit"], "argument --thermal-solver: invalid choice: 'implicit'"),
        (["--thermal-dt", "-1"], "--thermal-dt = -1 must be a finite number > 0"),
        (["--thermal-dt", "3.3e-4"], "whole multiple"),
        (["--dt", "2e-3"], "--dt = 2e-3 is outside the valid range [1e-08, 0.0005] s"),
        (["--t-end", "inf"], "--t-end = inf must be a finite number > 0"),
    ],
)
def test_bad_grid_and_steps(capsys, argv, match):
    assert_one_line_error(*run(capsys, "simulate", *argv), match)


PROFILES = [
    ("{", "malformed"),
    ("[]", "must hold a JSON object"),
    ('{"family": "spline"}', "'family' = 'spline' must be one of"),
    ('{"family": "bernstein", "t_span_s": 1}', "needs the key 'coefficients'"),
    ('{"family": "bernstein", "coefficients": "0.5", "t_span_s": 1}', "'coefficients' must be a non-empty list of numbers"),
    ('{"family": "bernstein", "coefficients": [0.5, NaN], "t_span_s": 1}', "'coefficients' must be finite"),
    ('{"family": "bernstein", "coefficients": [0.5, 1], "t_span_s": -1}', "t_span_s = -1.0 must be in (0, 3600] s"),
    ('{"family": "tabulated", "times_s": [0, 1, 0.5], "pressures_Pa": [0, 1e6, 1e6]}', "times_s must be finite and strictly increasing"),
    ('{"family": "tabulated", "times_s": [0, 1], "pressures_Pa": [0, 1e6, 1e6]}', "pressures_Pa must have shape (2,)"),
    ('{"family": "monotone", "increments": [0.5, -0.2, 0.7], "t_span_s": 1}', "'increments'[1] = -0.2 is negative"),
    ('{"family": "monotone", "increments": [0.5], "t_span_s": 1, "rate_limit_Pa_s": 0}', "rate_limit_Pa_s = 0.0 must be a finite number > 0"),
    ('{"family": "sigmoid", "rate_per_s": "fast", "midpoint_s": 0.5}', "'rate_per_s' = 'fast' must be a number"),
]


@pytest.mark.parametrize("content,match", PROFILES, ids=[m for _, m in PROFILES])
def test_bad_profile_file(capsys, tmp_path, content, match):
    path = tmp_path / "profile.json"
    path.write_text(content)
    assert_one_line_error(*run(capsys, "simulate", "--profile", path, "--no-thermal"), match)


def test_missing_profile_file(capsys, tmp_path):
    assert_one_line_error(*run(capsys, "simulate", "--profile", tmp_path / "nope.json"), "does not exist or is not a file")


@pytest.mark.parametrize(
    "rng,match",
    [
        ("", "START:STOP:STEP"),
        ("1500:6000:0", "STEP must be a finite number > 0"),
        ("1500:6000:nan", "STEP must be a finite number > 0"),
        ("6000:1500:500", "is reversed"),
        ("-1000:1500:500", "leaves the valid range (0, 12000]"),
        ("1:100000:0.001", "leaves the valid range"),
        ("1:12000:0.5", "at most 10000"),
    ],
)
def test_bad_sweep_range(capsys, rng, match):
    assert_one_line_error(*run(capsys, "sweep", f"--speed-rpm={rng}"), match)


def test_bad_sweep_chunk_and_samples(capsys):
    assert_one_line_error(*run(capsys, "sweep", "--speed-rpm", "1500:3000:500", "--chunk", "0"), "--chunk = 0 must be at least 1")
    assert_one_line_error(*run(capsys, "sensitivity", "--samples", "2"), "--samples = 2 must be at least 8")


OUT_COMMANDS = {
    "reproduce": ["reproduce"],
    "sweep": ["sweep", "--speed-rpm", "1500:3000:500", "--no-thermal"],
    "sensitivity": ["sensitivity", "--samples", "8"],
}


@pytest.mark.parametrize("command", list(OUT_COMMANDS))
def test_output_folder_that_exists_is_a_file_or_has_no_parent(capsys, tmp_path, command):
    argv = OUT_COMMANDS[command]
    folder = tmp_path / "exists"
    folder.mkdir()
    (folder / "keep.txt").write_text("mine")
    assert_one_line_error(*run(capsys, *argv, "--out", folder), "already exists; use --resume" if command != "reproduce" else "already exists; use --force")
    assert [p.name for p in folder.iterdir()] == ["keep.txt"]
    file = tmp_path / "file.txt"
    file.write_text("mine")
    assert_one_line_error(*run(capsys, *argv, "--out", file, "--force"), "exists and is not a folder")
    assert file.read_text() == "mine"
    assert_one_line_error(*run(capsys, *argv, "--out", tmp_path / "no" / "such" / "place"), "does not exist")


@pytest.mark.parametrize("command", list(OUT_COMMANDS))
def test_output_folder_that_is_not_writable(capsys, tmp_path, monkeypatch, command):
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    if os.access(locked, os.W_OK):  # root ignores the mode bits: let os.access say what the mode says
        real = os.access
        monkeypatch.setattr(os, "access", lambda p, mode, **kw: False if (mode & os.W_OK and os.fspath(p) == str(locked)) else real(p, mode, **kw))
    try:
        assert_one_line_error(*run(capsys, *OUT_COMMANDS[command], "--out", locked / "new"), "is not writable")
        assert_one_line_error(*run(capsys, *OUT_COMMANDS[command], "--out", locked, "--force"), "is not writable")
    finally:
        locked.chmod(0o700)
    assert list(locked.iterdir()) == []


def test_optimize_and_calibrate_out_is_a_file(capsys, tmp_path):
    file = tmp_path / "file.txt"
    file.write_text("mine")
    assert_one_line_error(*run(capsys, "optimize", "--out", file), "exists and is not a folder")
    assert_one_line_error(*run(capsys, "calibrate", "--out", file), "is not a folder")
    assert file.read_text() == "mine"


@pytest.mark.skipif(not Path("/proc/self").is_dir(), reason="needs /proc, a folder that takes no new file")
@pytest.mark.parametrize("argv", [*OUT_COMMANDS.values(), ["simulate", "--no-thermal"], ["optimize", "--steps", "1"], ["calibrate", "--steps", "1"]], ids=lambda a: a[0])
def test_an_output_folder_where_nothing_can_be_created_is_refused_before_any_work(capsys, argv):
    """/proc passes every permission check for root, and takes no new folder: the command
    creates (and removes) one there first, and says so in one line before compiling
    (it had compiled, run, and then failed in three lines)."""
    rc, out, err = run(capsys, *argv, "--out", "/proc/clutchjax-out")
    assert_one_line_error(rc, out, err, "--out '/proc/clutchjax-out': nothing can be created in '/proc'")
    assert "compil" not in out + err


@pytest.mark.parametrize("family, field", [("monotone", "increments"), ("bernstein", "coefficients")])
def test_profile_values_whose_sums_overflow_are_refused_before_compiling(capsys, tmp_path, family, field):
    """Increments of 1e308 passed the finiteness check, and their knots (sums, times P_max)
    overflowed: the run compiled and failed in three lines. Now the profile file is refused."""
    path = tmp_path / "p.json"
    path.write_text(json.dumps({"format": "clutchjax-profile/1", "family": family, field: [1e308, 1e308, 0.1], "t_span_s": 1.0}))
    rc, out, err = run(capsys, "simulate", "--profile", path, "--no-thermal", "--t-end", 0.5)
    assert_one_line_error(rc, out, err, f"{field}[0] = 1e+308 is beyond ±1e+06 (fractions of P_max")
    assert "compil" not in out + err
    with pytest.raises(cj.ParameterError, match="beyond"):
        (cj.Monotone if family == "monotone" else cj.Bernstein)(np.array([0.2, -2e6]), 1.0)


# ---- a run that goes non-finite ------------------------------------------------------------


def test_cli_turns_a_non_finite_run_into_a_clear_error(capsys, monkeypatch):
    """The status flag of a run (Metrics.finite) becomes exit status 2 and one line, not a
    table of NaNs. (Validated inputs do not go non-finite: the flag is forced here.)"""
    real = cj.Result.metrics_dict
    monkeypatch.setattr(cj.Result, "metrics_dict", lambda self: {**real(self), "finite": False})
    rc, out, err = run(capsys, "simulate", "--no-thermal", "--t-end", "0.2")
    # after the run: the compiling lines come first, then the one error line
    lines = err.splitlines()
    assert lines[:1] == ["clutchjax simulate: compiling the model..."] and lines[1].startswith("clutchjax simulate: compiled in ")
    assert_one_line_error(rc, out, "\n".join(lines[2:]) + "\n", "clutchjax simulate: error: the simulation produced non-finite values")
    assert out == ""


def test_a_run_that_blows_up_is_flagged_and_a_batch_marks_only_its_bad_members(params):
    """A thermal step (given explicitly) above the stable limit (Eq. 18) for one member's
    diffusivity: that member's field blows up and is flagged (finite = False); the others
    are fine. (The default plan is always stable: only an explicit one can do this; the modal
    solver is exact for any step and cannot.)"""
    config = cj.SimConfig(t_end_s=1.2, n_radial=21, n_axial=9, save_dt_s=1e-2, snapshot_times_s=(), thermal_solver="explicit")
    plan = cj.thermal_plan(params, config)  # stable for the default disc, not for a copper-like one
    hot = {"conductivity_W_m_K": 400.0, "density_kg_m3": 1000.0, "specific_heat_J_kg_K": 300.0}  # 100 × the diffusivity
    assert cj.thermal_plan(dataclass_replace(params, "thermal", **hot), config).stable_dt_s < plan.dt_s
    one = cj.rollout(dataclass_replace(params, "thermal", **hot), cj.strategy("sigmoid"), config, plan)
    assert not bool(one.metrics.finite)
    th = params.thermal
    samples = {f"thermal.{k}": np.array([getattr(th, k), v, getattr(th, k)]) for k, v in hot.items()}
    samples["engine.speed_rpm"] = np.array([5000.0, 6000.0, 6000.0])
    res = cj.run_batch(params, "sigmoid", config, samples, plan=plan)
    assert res.metrics["finite"].tolist() == [True, False, True]
    good = res.metrics["friction_work_J"][[0, 2]]
    assert np.all(np.isfinite(good)) and np.all(good > 5e4)
    rows = res.rows()
    assert rows[1]["finite"] is False and rows[0]["finite"] is True


def dataclass_replace(params, sub, **kw):
    import dataclasses

    return dataclasses.replace(params, **{sub: dataclasses.replace(getattr(params, sub), **kw)})


# ---- clutchjax doctor -------------------------------------------------------------------------


def test_doctor_reports_versions_devices_precision_and_passes_its_self_check(capsys):
    import jax

    rc, out, err = run(capsys, "doctor")
    assert rc == 0, err
    for word in ("jax ", "jaxlib", "optax", "numpy", "devices:", "x64", "self-check", "all good"):
        assert word in out, word
    assert jax.__version__ in out
    assert out.count(" ok") == 3


def test_doctor_fails_when_the_self_check_disagrees(capsys, monkeypatch):
    monkeypatch.setitem(doctor.SELF_CHECK, "friction_work_J", 1.0)
    rc, out, err = run(capsys, "doctor")
    assert rc == 1 and "MISMATCH" in out and "friction_work_J" in err


def test_json_output_of_a_simulation_is_valid_json_with_no_nan(capsys):
    rc, out, _ = run(capsys, "simulate", "--no-thermal", "--t-end", "0.3", "--json")
    assert rc == 0
    d = json.loads(out)  # NaN would be invalid JSON for other readers: it is written as null
    assert d["engagement_time_s"] is None and d["locked"] is False


def _not_a_file(tmp_path, kind):
    """A path of ``kind`` that exists and is not a regular file."""
    import os

    path = tmp_path / kind
    if kind == "fifo":
        os.mkfifo(path)
    elif kind == "folder":
        path.mkdir()
    elif kind == "symlink":
        (tmp_path / "target.npz").write_bytes(b"kept")
        path.symlink_to(tmp_path / "target.npz")
    elif kind == "device":
        path = Path("/dev/null")
    return path


@pytest.mark.parametrize("kind, said", [("fifo", "is a FIFO"), ("folder", "is a folder"), ("symlink", "is a symbolic link"), ("device", "is a character device")])
def test_an_output_file_that_is_not_a_regular_file_is_refused_and_left_alone(capsys, tmp_path, kind, said):
    """--save-state and --png pointed at a FIFO, a folder, a symbolic link or a device: one
    line before any work, and the thing pointed at is still what it was (the rename of an
    atomic write would have replaced it, as root /dev/null itself)."""
    import os
    import stat

    from clutchjax.io.files import atomic_write_text

    path = _not_a_file(tmp_path, kind)
    before = os.lstat(path)
    rc, out, err = run(capsys, "simulate", "--n-radial", 21, "--n-axial", 11, "--t-end", 0.1, "--save-state", path)
    assert_one_line_error(rc, out, err, f"--save-state '{path}' {said}, not a regular file")
    assert "compil" not in out + err  # refused before any work
    with pytest.raises(cj.ParameterError, match="not a regular file: it is not replaced"):
        atomic_write_text(path, "x")  # the library refuses too, whoever calls it
    after = os.lstat(path)
    assert stat.S_IFMT(after.st_mode) == stat.S_IFMT(before.st_mode) and after.st_ino == before.st_ino
    if kind == "symlink":
        assert (tmp_path / "target.npz").read_bytes() == b"kept"
    assert not [p for p in os.listdir(path.parent if kind != "device" else tmp_path) if p.endswith(".clutchjax-tmp")]


def test_an_output_file_name_too_long_or_in_a_folder_that_takes_no_file_is_refused(capsys, tmp_path):
    from clutchjax.io.files import check_output_file

    long = tmp_path / ("x" * 240 + ".npz")
    rc, out, err = run(capsys, "simulate", "--save-state", long)
    assert_one_line_error(rc, out, err, "the file name is 244 bytes long, at most 231 fit in this folder")
    assert check_output_file(tmp_path / ("y" * 227 + ".npz"), "f").name.startswith("y")  # 231 bytes: fits
    rc, out, err = run(capsys, "simulate", "--save-state", tmp_path / "missing" / "s.npz")
    assert_one_line_error(rc, out, err, "does not exist")
    (tmp_path / "file").write_text("x")
    with pytest.raises(cj.ParameterError, match="/file' is not a folder"):
        check_output_file(tmp_path / "file" / "s.npz", "--save-state")
    if Path("/proc").is_dir():
        with pytest.raises(cj.ParameterError, match="no file can be created in the folder '/proc'"):
            check_output_file("/proc/s.npz", "--save-state")


def test_a_batch_with_r2_below_r1_names_the_member_that_breaks_the_rule(params):
    """The message gave the largest r2 and the largest r1 of a batch, a pair that may be
    valid (0.0999 > 0.0876 was reported as breaking r2 > r1); now it gives the member."""
    q = cj.set_param(cj.set_param(params, "clutch.radius_inner_m", np.array([0.05, 0.09, 0.06])), "clutch.radius_outer_m", np.array([0.1, 0.06, 0.099]))
    with pytest.raises(cj.ParameterError, match=r"clutch.radius_outer_m = 0.06 must be greater than clutch.radius_inner_m = 0.09 \(batch member 1\)"):
        cj.validate(q)


@pytest.mark.parametrize("option", ["--initial-state", "--controller", "--params", "--profile"])
@pytest.mark.parametrize("kind", ["fifo", "device", "loop"])
def test_an_input_that_is_not_a_regular_file_is_refused_before_it_is_opened(capsys, tmp_path, option, kind):
    """A FIFO (reading waits for a writer: the command hung), a device (/dev/zero never ends:
    the controller reader filled the memory) or a loop of symbolic links, given to each reader:
    one line, at once."""
    import os

    if kind == "fifo":
        path = tmp_path / "in.json"
        os.mkfifo(path)
    elif kind == "device":
        path = Path("/dev/zero")
    else:
        path = tmp_path / "a.json"
        os.symlink(tmp_path / "b.json", path)
        os.symlink(path, tmp_path / "b.json")
    rc, out, err = run(capsys, "simulate", option, path, "--no-thermal", "--t-end", 0.1)
    said = {"fifo": "FIFO", "device": "character device", "loop": "loop of symbolic links"}[kind]
    if option in ("--params", "--profile"):
        said = "does not exist or is not a file"  # these readers check the path first (data_file_format)
    assert_one_line_error(rc, out, err, said)


# -- One line, always: the notes of a command's checks are held until its work begins.

STIFF = "[shafts]\ninput_stiffness_Nm_rad = 1e8\n"  # needs a step below the default: a note


def test_a_note_of_the_checks_is_printed_when_the_command_runs(capsys, tmp_path):
    (tmp_path / "stiff.toml").write_text(STIFF)
    rc, out, err = run(capsys, "simulate", "--params", tmp_path / "stiff.toml", "--no-thermal", "--t-end", "0.01", "--json")
    lines = err.splitlines()
    assert rc == 0 and lines[0].startswith("clutchjax: note: dt 4e-06 s chosen for this parameter set"), err
    assert lines[1] == "clutchjax simulate: compiling the model..."


@pytest.mark.parametrize(
    "argv, match",
    [
        (["simulate", "--params", "{stiff}", "--no-thermal", "--n-radial", "1"], "config.n_radial = 1 must be an integer"),
        (["sweep", "--params", "{stiff}", "--speed-rpm", "1000:2000:500", "--n-radial", "1"], "config.n_radial = 1 must be an integer"),
        (["calibrate", "--targets", "{targets}", "--free", "clutch.mu_coulomb", "--n-radial", "1"], "config.n_radial = 1"),
    ],
    ids=["simulate", "sweep", "calibrate-unused-free"],
)
def test_a_command_refused_after_a_note_prints_its_error_line_alone(capsys, tmp_path, argv, match):
    (tmp_path / "stiff.toml").write_text(STIFF)
    (tmp_path / "t.toml").write_text(
        '[[free]]\nname = "clutch.mu_coulomb"\n[[free]]\nname = "clutch.mu_static"\n'
        '[[case]]\nstrategy = "sigmoid"\n[case.targets]\nfriction_work_J = { value = 1.1e5, sigma = 1.5e3 }\n'
    )
    argv = [a.format(stiff=tmp_path / "stiff.toml", targets=tmp_path / "t.toml") for a in argv]
    assert_one_line_error(*run(capsys, *argv, "--out", tmp_path / "o"), match)


@pytest.mark.parametrize(
    "argv, match",
    [
        (["sweep", "--speed-rpm", "1000:2000:500", "--profile", os.fsdecode(b"r\xff.json"), "--out", "o"], r"--profile 'r\xff.json' is not UTF-8 text (the byte 0xff)"),
        (["simulate", os.fsdecode(b"--out=caf\xe9")], r"'--out=caf\xe9' is not UTF-8 text (the byte 0xe9)"),
        (["plot", os.fsdecode(b"run\xc3("), "jerk_rad_s3"], r"'run\xc3(' is not UTF-8 text (the byte 0xc3)"),
    ],
    ids=["profile", "out", "plot-folder"],
)
def test_a_file_name_that_is_not_utf8_is_refused_naming_its_bytes(capsys, tmp_path, monkeypatch, argv, match):
    """Such a name opens, but cannot be written into the UTF-8 files that record a run (sweep.csv
    had failed with a 40-line traceback after the whole run)."""
    monkeypatch.chdir(tmp_path)
    assert_one_line_error(*run(capsys, *argv), match)
    assert not (tmp_path / "o").exists()


def test_an_uncertainty_whose_samples_cross_r2_is_one_line(capsys, tmp_path):
    """The study's description of the uncertainty is a note of its checks: it had come before
    the refusal of the samples, as a second line."""
    from clutchjax.studies.uncertainty import DEFAULT_FILE

    u = tmp_path / "u.toml"
    u.write_text(DEFAULT_FILE.read_text() + '\n[[parameter]]\npath = "clutch.radius_inner_m"\nspread = 0.9\n')
    argv = ["optimize", "--controller", "slip-pi", "--robust", "--uncertainty", u, "--steps", "1", "--out", tmp_path / "o"]
    assert_one_line_error(*run(capsys, *argv), "must be greater than clutch.radius_inner_m")


# -- Every reader, every kind of file that is not what it should be (generated).

READERS = {
    "parameter file": (["simulate", "--no-thermal", "--params"], "toml"),
    "profile file": (["simulate", "--no-thermal", "--profile"], "json"),
    "controller file": (["simulate", "--no-thermal", "--controller"], "json"),
    "state file": (["simulate", "--no-thermal", "--initial-state"], "npz"),
    "schedule file": (["cycle", "--no-thermal", "--schedule"], "toml"),
    "targets file": (["calibrate", "--free", "clutch.mu_coulomb", "--targets"], "toml"),
    "uncertainty file": (["optimize", "--controller", "slip-pi", "--robust", "--uncertainty"], "toml"),
    "ranges file": (["sensitivity", "--samples", "8", "--ranges"], "toml"),
    "posterior file": (["sweep", "--no-thermal", "--speed-rpm", "4000:5000:1000", "--posterior"], "json"),
}


def _hostile(tmp_path, kind, ext):
    path = tmp_path / f"in.{ext}"
    if kind == "fifo":
        os.mkfifo(path)
    elif kind == "device":
        return Path("/dev/zero")
    elif kind == "loop":
        os.symlink(tmp_path / f"b.{ext}", path)
        os.symlink(path, tmp_path / f"b.{ext}")
    elif kind == "folder":
        path.mkdir()
    elif kind == "sparse":
        with open(path, "wb") as fh:
            fh.truncate(3 * 2**30)
    elif kind == "empty":
        path.write_text("")
    elif kind == "deep":
        path.write_text("[" * 100000 + "]" * 100000 if ext == "json" else "x = " + "[" * 5000 + "]" * 5000 + "\n")
    elif kind == "bigint":
        path.write_text('{"x": ' + "9" * 5000 + "}" if ext == "json" else "x = " + "9" * 5000 + "\n")
    elif kind == "latin1":
        path.write_bytes(b"x = '\xe9'\n" if ext == "toml" else b'{"x": "\xe9"}')
    return path


@pytest.mark.parametrize("kind", ["fifo", "device", "loop", "folder", "sparse", "empty", "deep", "bigint", "latin1"])
@pytest.mark.parametrize("reader", list(READERS))
def test_every_reader_refuses_every_kind_of_bad_file_in_one_line(capsys, tmp_path, monkeypatch, reader, kind):
    """Generated: each reader of the command line given a FIFO, /dev/zero, a loop of links, a
    folder, a sparse 3 GiB file, an empty file, nesting 100,000 deep, a 5000-digit integer or
    Latin-1 text: one line and exit 2, before any work (a state file is a NumPy record: its
    text classes are refused as not a record)."""
    argv, ext = READERS[reader]
    monkeypatch.chdir(tmp_path)
    path = _hostile(tmp_path, kind, ext)
    rc, out, err = run(capsys, *argv, path, "--out", tmp_path / "o")
    assert_one_line_error(rc, out, err, path.name)  # the message names the file
    assert not (tmp_path / "o").exists()
