"""The command line: output formats and every error path (exit status 2, one line)."""

import json
import subprocess
import sys
import tomllib

import pytest

from clutchjax import cli


def run(capsys, *argv):
    rc = cli.main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


def test_params_toml_and_json_round_trip(capsys, tmp_path):
    import clutchjax as cj

    rc, out, _ = run(capsys, "params")
    assert rc == 0
    data = tomllib.loads(out)
    assert data == cj.params_to_dict(cj.default_params())
    assert "source: paper" in out  # provenance travels with the file
    rc, out, _ = run(capsys, "params", "--format", "json")
    assert rc == 0 and json.loads(out) == data
    path = tmp_path / "p.toml"
    path.write_text("[fan]\ninertia_kg_m2 = 0.7\n")
    rc, out, _ = run(capsys, "params", "--params", str(path))
    assert rc == 0 and tomllib.loads(out)["fan"]["inertia_kg_m2"] == 0.7


def test_simulate_json_keys_and_lockup(capsys):
    rc, out, err = run(capsys, "simulate", "--strategy", "sigmoid", "--speed-rpm", "6000", "--json", "--t-end", "1.5")
    assert rc == 0, err
    d = json.loads(out)
    for key in (
        "engagement_time_s",
        "friction_work_J",
        "peak_torque_Nm",
        "peak_jerk_rad_s3",
        "locked",
        "compile_time_s",
        "run_time_s",
        "peak_temperature_C",
        "peak_temperature_time_s",
        "max_axial_delta_C",
        "max_radial_delta_C",
        "uniformity_radial_max",
        "uniformity_axial_max",
        "thermal_node_updates",
    ):
        assert key in d, key
    assert d["thermal_node_updates"] == 7500 * 401 * 61  # 1.5 s at the 2e-4 s thermal step
    assert d["peak_temperature_C"] > 30.0
    assert d["locked"] is True
    assert d["final_fan_speed_rad_s"] == pytest.approx(6000 * 3.141592653589793 / 30, rel=1e-4)


def test_simulate_table_and_options(capsys, tmp_path):
    path = tmp_path / "p.json"
    path.write_text('{"clutch": {"n_pairs": 4}}')
    rc, out, _ = run(
        capsys, "simulate", "--strategy", "linear", "--speed-rpm", "3000", "--params", str(path), "--engine", "ideal", "--dt", "5e-5", "--t-end", "1.0"
    )
    assert rc == 0
    assert "3000 r/min" in out and "engine ideal" in out
    # every option reached the run: the printed numbers are those of the library run with
    # the same inputs (to the printed digits), and each option changes them
    import dataclasses

    import clutchjax as cj

    p = cj.default_params()
    p = dataclasses.replace(p, clutch=dataclasses.replace(p.clutch, n_pairs=4), engine=dataclasses.replace(p.engine, speed_rpm=3000.0, model="ideal"))
    res = cj.simulate(p, "linear", cj.SimConfig(dt_s=5e-5, t_end_s=1.0))
    want = res.metrics_dict()
    printed = {line[:46].strip(): line.split()[-2] for line in out.splitlines() if line.startswith("  ")}
    assert float(printed["friction work W_f"]) == pytest.approx(want["friction_work_J"], abs=0.05 + 1e-9)
    assert float(printed["engagement (lock-up) time"]) == pytest.approx(want["engagement_time_s"], abs=5e-5 + 1e-12)
    assert float(printed["peak temperature"]) == pytest.approx(want["peak_temperature_C"], abs=5e-4 + 1e-12)


def test_no_thermal(capsys):
    rc, out, _ = run(capsys, "simulate", "--no-thermal", "--json")
    d = json.loads(out)
    assert rc == 0 and "peak_temperature_C" not in d and d["locked"] is True


@pytest.mark.parametrize(
    "argv,match",
    [
        (["simulate", "--strategy", "cubic"], "invalid choice: 'cubic'"),
        (["simulate", "--speed-rpm", "-100"], "--speed-rpm = -100 must be a finite number > 0"),
        (["simulate", "--speed-rpm", "0"], "--speed-rpm = 0 must be"),
        (["simulate", "--speed-rpm", "fast"], "is not a number"),
        (["simulate", "--speed-rpm", "nan"], "must be a finite number"),
        (["simulate", "--speed-rpm", "50000"], "--speed-rpm = 50000 is outside the valid range"),
        (["simulate", "--dt", "0.01"], "--dt = 0.01 is outside the valid range [1e-08, 0.0005] s"),
        (["simulate", "--dt", "-1"], "--dt = -1 is outside the valid range"),
        (["simulate", "--t-end", "0"], "--t-end = 0 must be"),
        (["simulate", "--engine", "diesel"], "invalid choice: 'diesel'"),
        (["simulate", "--params", "/no/such/file.toml"], "does not exist"),
        (["params", "--format", "yaml"], "invalid choice: 'yaml'"),
        (["launch"], "invalid choice: 'launch'"),
        ([], "required: command"),
    ],
)
def test_bad_input_exits_2_with_one_line(capsys, argv, match):
    rc, out, err = run(capsys, *argv)
    assert rc == 2
    assert err.count("\n") == 1 and match in err
    assert out == ""


@pytest.mark.parametrize(
    "content,suffix,match",
    [
        ("[clutch\n", ".toml", "malformed"),
        ("{", ".json", "malformed"),
        ("[clutch]\nwidth = 1\n", ".toml", "unknown key clutch.width"),
        ("[shafts]\ninput_stiffness_Nm_rad = -1.0\n", ".toml", "shafts.input_stiffness_Nm_rad = -1 is outside"),
        ("[clutch]\nradius_outer_m = 0.05\n", ".toml", "must be greater than clutch.radius_inner_m"),
        ("a = 1", ".ini", "unknown extension"),
    ],
)
def test_bad_parameter_files(capsys, tmp_path, content, suffix, match):
    path = tmp_path / f"p{suffix}"
    path.write_text(content)
    rc, out, err = run(capsys, "simulate", "--params", str(path))
    assert rc == 2 and err.count("\n") == 1 and match in err


def test_entry_point_has_no_traceback():
    proc = subprocess.run([sys.executable, "-m", "clutchjax.cli", "simulate", "--speed-rpm", "-5"], capture_output=True, text=True)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr and proc.stderr.count("\n") == 1


@pytest.mark.parametrize(
    "argv,match",
    [
        (["calibrate", "--steps", "0"], "--steps = 0 must be at least 1"),
        (["calibrate", "--lr", "-1"], "--lr = -1 must be in (0, 10)"),
        (["calibrate", "--params", "/no/such.toml"], "does not exist"),
        (["calibrate", "--bogus"], "unrecognized arguments: --bogus"),
    ],
)
def test_calibrate_bad_input(capsys, argv, match):
    rc = cli.main(argv)
    _, err = capsys.readouterr()
    assert rc == 2 and match in err and err.count("\n") == 1


def test_one_error_handler_for_every_entry_point(capsys):
    """guarded: bad input (usage, parameters, files) is one line and status 2; an interrupt
    is the command's one note and status 130."""
    import clutchjax as cj

    def raising(exc):
        def body():
            raise exc

        return body

    assert cli.guarded(raising(cli.UsageError("prog: error: bad option")), "prog") == 2
    assert capsys.readouterr().err == "prog: error: bad option\n"
    assert cli.guarded(raising(cj.ParameterError("x = 1 is\noutside")), "prog") == 2
    assert capsys.readouterr().err == "prog: error: x = 1 is outside\n"
    assert cli.guarded(raising(FileNotFoundError("no such file")), "prog") == 2
    assert capsys.readouterr().err == "prog: error: no such file\n"
    assert cli.guarded(raising(KeyboardInterrupt()), "prog", cli.interrupt_note("optimize")) == 130
    assert capsys.readouterr().err == "clutchjax optimize: interrupted (rerun the same command to resume from the last checkpoint)\n"
    assert cli.guarded(lambda: 0) == 0
    assert cli.interrupt_note("simulate") == "clutchjax: interrupted"
    assert cli.interrupt_note("sweep").endswith(f"({cli.RESUME_FROM_CHUNKS})")


def test_x64_is_switched_on_once_in_main_not_per_command():
    """cli.main switches float64 on (once, before dispatch); no command does it itself."""
    import importlib
    import inspect
    import pkgutil

    from clutchjax.cli.commands import COMMANDS

    modules = [importlib.import_module(f"clutchjax.cli.{m.name}") for m in pkgutil.iter_modules(cli.__path__) if m.name != "__main__"]
    source = "".join(inspect.getsource(m) for m in modules)
    assert source.count('jax.config.update("jax_enable_x64", True)') == 1  # in enable_x64
    assert "enable_x64()" in inspect.getsource(cli.main)
    for name, command in COMMANDS.items():
        assert 'jax.config.update("jax_enable_x64"' not in inspect.getsource(command), name


def test_the_command_line_modules_import_no_jax():
    """Importing the command line, every one of its modules, loads no JAX (the commands
    import the library when they run)."""
    code = (
        "import importlib, pkgutil, sys\n"
        "import clutchjax.cli as cli\n"
        "for m in pkgutil.iter_modules(cli.__path__):\n"
        "    m.name == '__main__' or importlib.import_module('clutchjax.cli.' + m.name)\n"
        "assert 'jax' not in sys.modules, sorted(m for m in sys.modules if m.startswith('jax'))[:5]\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]

