"""The command line's consistency (issue 17): one version option, one default strategy, one
set of run options meaning the same everywhere, help on every option, one error format,
whole numbers as integers in JSON, a line on stderr around compilation, ``--force``
recomputes and ``--resume`` reuses; and the wiring of ``simulate --out``, ``plot`` and
``sensitivity`` to the library's writers (faked here where the test is about the wiring;
the end-to-end tests skip while those modules are missing)."""

import argparse
import json
import sys
import types

import pytest
from cli_helpers import assert_one_line_error, run

import clutchjax as cj
from clutchjax import cli
from clutchjax.cli.commands import NO_MODEL

TINY = ["--no-thermal", "--t-end", "0.5"]


def _subparsers():
    parser = cli.build_parser()
    action = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return parser, action.choices


def _options(command) -> set:
    return {o for a in _subparsers()[1][command]._actions for o in a.option_strings}


# ---- --version, --help ---------------------------------------------------------------------


def test_version_prints_the_package_version_and_exits_0(capsys):
    rc, out, err = run(capsys, "--version")
    assert rc == 0 and out == f"clutchjax {cj.__version__}\n" and err == ""
    assert cj.__version__.count(".") == 2


def test_help_returns_0_without_system_exit(capsys):
    rc, out, _ = run(capsys, "simulate", "--help")
    assert rc == 0 and "--strategy" in out and "(default sigmoid)" in " ".join(out.split())


@pytest.mark.parametrize("command", ["params", "simulate", "cycle", "reproduce", "calibrate", "optimize", "sweep", "doctor", "sensitivity", "plot"])
def test_every_help_renders(capsys, command):
    rc, out, err = run(capsys, command, "--help")
    assert rc == 0 and out.startswith(f"usage: clutchjax {command}") and err == ""


# ---- help text ---------------------------------------------------------------------------------


def test_every_option_of_every_command_has_help_and_states_its_default():
    parser, commands = _subparsers()
    checked = 0
    for name, sub in [("clutchjax", parser), *commands.items()]:
        for action in sub._actions:
            if isinstance(action, (argparse._HelpAction, argparse._SubParsersAction)):
                continue
            label = f"{name} {'/'.join(action.option_strings) or action.dest}"
            if name in NO_MODEL and action.option_strings == ["--no-cache"]:
                assert action.help == argparse.SUPPRESS, label  # accepted, not offered: these compile nothing
                continue
            assert action.help and action.help != argparse.SUPPRESS and len(action.help) > 10, label
            checked += 1
            if action.default not in (None, False, argparse.SUPPRESS) and not isinstance(action, argparse._VersionAction):
                assert "default" in action.help or "required" in action.help, f"{label}: default {action.default!r} not stated"
    assert checked > 80


def test_every_command_has_help_in_the_command_list():
    parser, commands = _subparsers()
    listed = {a.dest: a.help for a in next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))._choices_actions}
    assert set(listed) == set(commands) and all(listed.values())


# ---- strategies and profiles ----------------------------------------------------------------

PROFILE_COMMANDS = {"simulate": [], "sweep": ["--speed-rpm", "1000:2000:500"], "sensitivity": []}


@pytest.mark.parametrize("command", list(PROFILE_COMMANDS))
def test_strategy_and_profile_are_mutually_exclusive(capsys, tmp_path, command):
    profile = tmp_path / "p.json"
    cj.save_profile(cj.strategy("linear"), profile)
    rc, out, err = run(capsys, command, *PROFILE_COMMANDS[command], "--strategy", "linear", "--profile", profile, *TINY)
    assert_one_line_error(rc, out, err, "argument --profile: not allowed with argument --strategy")
    assert err.startswith(f"clutchjax {command}: error: ") and out == ""


@pytest.mark.parametrize("command", list(PROFILE_COMMANDS))
def test_one_default_strategy_sigmoid_shown_in_help(command):
    _, commands = _subparsers()
    sub = commands[command]
    strategy = next(a for a in sub._actions if "--strategy" in a.option_strings)
    assert "(default sigmoid)" in strategy.help
    args = cli.build_parser().parse_args([command, *PROFILE_COMMANDS[command]])
    assert args.profile is None and isinstance(cli.run_profile(args), cj.Sigmoid)
    assert cli.profile_label(args) == "strategy sigmoid"


def test_a_profile_file_is_what_runs(tmp_path):
    profile = tmp_path / "p.json"
    cj.save_profile(cj.strategy("linear"), profile)
    args = cli.build_parser().parse_args(["sweep", "--speed-rpm", "1000:2000:500", "--profile", str(profile)])
    assert isinstance(cli.run_profile(args), cj.Linear) and cli.profile_label(args) == f"profile {profile}"


# ---- the run options -------------------------------------------------------------------------

RUN_OPTIONS = {"--params", "--engine", "--dt"}
OPTIONS = {
    "simulate": RUN_OPTIONS | {"--t-end", "--n-radial", "--n-axial", "--speed-rpm", "--json", "--strategy", "--profile"},
    "sweep": RUN_OPTIONS | {"--t-end", "--n-radial", "--n-axial", "--json", "--strategy", "--profile", "--force", "--resume"},
    "sensitivity": RUN_OPTIONS | {"--t-end", "--n-radial", "--n-axial", "--speed-rpm", "--json", "--strategy", "--profile", "--force", "--resume"},
    "reproduce": RUN_OPTIONS | {"--n-radial", "--n-axial", "--json"},
    "calibrate": RUN_OPTIONS | {"--n-radial", "--n-axial", "--json"},
    "cycle": RUN_OPTIONS | {"--n-radial", "--n-axial", "--json"},
    "optimize": RUN_OPTIONS | {"--json"},
}


@pytest.mark.parametrize("command", list(OPTIONS))
def test_every_command_that_runs_the_model_has_the_run_options_and_json(command):
    assert OPTIONS[command] <= _options(command)


def test_the_run_options_mean_the_same_on_every_command(tmp_path):
    """simulate, sweep and sensitivity: the same options give the same configuration (the
    base grids differ only where a command has its own, replaced by the grid options)."""
    path = tmp_path / "p.toml"
    path.write_text("[fan]\ninertia_kg_m2 = 0.7\n")
    common = ["--params", str(path), "--engine", "ideal", "--dt", "5e-5", "--t-end", "0.5", "--n-radial", "31", "--n-axial", "9"]
    base = cj.SimConfig(snapshot_times_s=())
    seen = []
    for command, extra in (("simulate", ["--speed-rpm", "3000"]), ("sweep", ["--speed-rpm", "1000:2000:500"]), ("sensitivity", ["--speed-rpm", "3000"])):
        args = cli.build_parser().parse_args([command, *extra, *common])
        params = cli.run_params(args)
        config = cli.run_config(args, base, params)
        assert params.engine.model == "ideal" and params.fan.inertia_kg_m2 == 0.7
        assert (config.dt_s, config.t_end_s, config.n_radial, config.n_axial) == (5e-5, 0.5, 31, 9)
        seen.append((config, params.fan, params.engine.model))
    assert seen[0] == seen[1] == seen[2]
    assert cli.run_params(cli.build_parser().parse_args(["simulate", "--speed-rpm", "3000"])).engine.speed_rpm == 3000.0


def test_sensitivity_grid_defaults_to_the_paper_grid_and_says_so():
    _, commands = _subparsers()
    helps = {o: a.help for a in commands["sensitivity"]._actions for o in a.option_strings}
    assert "default 401" in helps["--n-radial"] and "default 61" in helps["--n-axial"]
    assert cli.SENSITIVITY_GRID == (401, 61) == (cj.SimConfig().n_radial, cj.SimConfig().n_axial)


# ---- one error format ---------------------------------------------------------------------------

ERRORS = [
    (["simulate", "--t-end", "0"], "--t-end = 0 must be"),  # the parser's
    (["simulate", "--speed-rpm", "50000"], "--speed-rpm = 50000 is outside the valid range (0, 12000] r/min"),  # the command's
    (["simulate", "--n-radial", "2", "--t-end", "0.1"], "config.n_radial = 2"),  # the library's
    (["simulate", "--bogus"], "unrecognized arguments: --bogus"),  # the top-level parser's, under the command's name
    (["simulate", "--mat"], "--mat needs --out DIR"),
    (["sweep", "--speed-rpm", "1:2"], "START:STOP:STEP"),
    (["sweep", "--speed-rpm", "1000:2000:500", "--t-end", "-1"], "--t-end = -1 must be"),
    (["sweep", "--speed-rpm", "1000:2000:500", "--force"], "--force needs --out DIR"),
    (["sensitivity", "--spread", "0.7"], "--spread = 0.7 is outside the valid range (0, 0.5]"),
    (["sensitivity", "--spread", "0"], "--spread = 0 is outside the valid range (0, 0.5]"),
    (["sensitivity", "--spread", "0.1", "--ranges", "r.toml"], "not allowed with argument --spread"),
    (["sensitivity", "--dt", "1"], "--dt = 1 is outside the valid range"),
    (["reproduce", "--n-axial", "1"], "config.n_axial = 1"),
    (["calibrate", "--steps", "0"], "--steps = 0 must be at least 1"),
    (["cycle", "--engine", "diesel"], "invalid choice: 'diesel'"),
    (["optimize", "--engine", "diesel"], "invalid choice: 'diesel'"),
    (["plot"], "no run folder given"),
]


@pytest.mark.parametrize("argv,match", ERRORS, ids=[" ".join(a) for a, _ in ERRORS])
def test_every_bad_input_is_one_line_prefixed_with_the_command(capsys, argv, match):
    rc, out, err = run(capsys, *argv)
    assert_one_line_error(rc, out, err, match)
    assert err.startswith(f"clutchjax {argv[0]}: error: "), err
    assert "compiling" not in err and out == ""


def test_no_command_keeps_the_plain_prefix(capsys):
    rc, out, err = run(capsys, "launch")
    assert_one_line_error(rc, out, err, "invalid choice: 'launch'")
    assert err.startswith("clutchjax: error: ")


# ---- JSON ---------------------------------------------------------------------------------------


def test_json_values_counts_as_integers_nan_as_null():
    import numpy as np

    got = cli.json_value(
        {"thermal_steps": 15000.0, "thermal_node_updates": np.float64(3.0e6), "runs": 8.0, "friction_work_J": 2.0, "x": [float("nan"), np.int64(3)], "n": 2.5}
    )
    assert json.dumps(got) == '{"thermal_steps": 15000, "thermal_node_updates": 3000000, "runs": 8, "friction_work_J": 2.0, "x": [null, 3], "n": 2.5}'


def test_simulate_json_counts_are_integers_stdout_is_clean_stderr_says_compiling(capsys, monkeypatch):
    real = cj.Result.metrics_dict  # the library gives every number as a float: counts as the thermal field's would be
    monkeypatch.setattr(cj.Result, "metrics_dict", lambda self: {**real(self), "thermal_steps": 2500.0, "thermal_node_updates": 1.5e7})
    rc, out, err = run(capsys, "simulate", *TINY, "--json")
    assert rc == 0, err
    assert '"thermal_steps": 2500,' in out and '"thermal_node_updates": 15000000,' in out
    d = json.loads(out)
    assert isinstance(d["thermal_steps"], int) and isinstance(d["friction_work_J"], float) and d["strategy"] == "sigmoid"
    lines = err.splitlines()
    assert lines[0] == "clutchjax simulate: compiling the model..."
    assert lines[1].startswith("clutchjax simulate: compiled in ") and lines[1].endswith(" s") and len(lines) == 2


# ---- --force recomputes, --resume reuses ---------------------------------------------------------


def test_sweep_force_recomputes_and_resume_reuses(capsys, tmp_path):
    out = tmp_path / "sw"
    argv = ["sweep", "--speed-rpm", "1000:2000:1000", "--no-thermal", "--t-end", "1.2", "--json", "--out", out]  # locks: the figure has points
    rc, first, err = run(capsys, *argv)
    assert rc == 0, err
    rc, again, err = run(capsys, *argv, "--resume")
    assert rc == 0 and "already done" in err and json.loads(again)[0]["friction_work_J"] == json.loads(first)[0]["friction_work_J"]
    rc, _, err = run(capsys, *argv, "--force")
    assert rc == 0 and "already done" not in err and "samples 0-1" in err
    assert_one_line_error(*run(capsys, *argv, "--force", "--resume"), "not allowed with argument")


# ---- simulate --out (clutchjax.io.export) ------------------------------------------------------------


def _fake_module(monkeypatch, name, **functions):
    module = types.ModuleType(f"clutchjax.{name}")
    for key, fn in functions.items():
        setattr(module, key, fn)
    monkeypatch.setitem(sys.modules, f"clutchjax.{name}", module)
    return module


def test_simulate_out_checks_the_folder_before_the_run(capsys, tmp_path):
    full = tmp_path / "full"
    full.mkdir()
    (full / "keep.txt").write_text("mine")
    rc, out, err = run(capsys, "simulate", *TINY, "--out", full)
    assert_one_line_error(rc, out, err, "already exists and is not empty; use --force")
    assert "compiling" not in err and [p.name for p in full.iterdir()] == ["keep.txt"]
    assert_one_line_error(*run(capsys, "simulate", *TINY, "--out", tmp_path / "no" / "such"), "does not exist")
    assert_one_line_error(*run(capsys, "simulate", *TINY, "--out", full / "keep.txt"), "exists and is not a folder")


def test_simulate_out_calls_write_run_with_the_run(capsys, tmp_path, monkeypatch):
    calls = []

    def write_run(out_dir, result, **kw):
        calls.append((out_dir, result, kw))
        return out_dir

    _fake_module(monkeypatch, "io.export", write_run=write_run)
    full = tmp_path / "run"
    full.mkdir()
    (full / "old.txt").write_text("old")
    rc, out, err = run(capsys, "simulate", *TINY, "--strategy", "linear", "--out", full, "--force", "--mat", "--json")
    assert rc == 0, err
    (out_dir, result, kw) = calls[0]
    assert str(out_dir) == str(full) and isinstance(result, cj.Result)
    assert kw["mat"] is True and kw["force"] is True and kw["initial_state"] is None
    assert isinstance(kw["profile"], cj.Linear) and kw["config"].t_end_s == 0.5 and kw["params"].engine.speed_rpm == 6000
    assert kw["metadata"]["command"] == f"clutchjax simulate --no-thermal --t-end 0.5 --strategy linear --out {full} --force --mat --json"
    assert json.loads(out)["out"] == str(full)


def test_simulate_out_writes_a_run_and_plot_lists_and_plots_it(capsys, tmp_path):
    pytest.importorskip("clutchjax.io.export")
    folder = tmp_path / "run"
    rc, out, err = run(capsys, "simulate", *TINY, "--out", folder, "--json")
    assert rc == 0, err
    assert json.loads(out)["out"] == str(folder) and (folder / "run.json").is_file()
    rc, out, err = run(capsys, "plot", folder, "--list")
    assert rc == 0, err
    names = [line.split()[0] for line in out.splitlines() if line.strip()]
    assert names
    pytest.importorskip("clutchjax.report.run_plots")
    rc, out, err = run(capsys, "plot", folder, names[0])
    assert rc == 0, err
    png = folder / f"plot_{names[0]}.png"
    assert out.strip() == f"clutchjax plot: wrote {png}" and png.stat().st_size > 1000


# ---- plot (faked writers: the argument handling) -----------------------------------------------------


def test_plot_sorts_runs_from_variables_and_names_the_default_png(capsys, tmp_path, monkeypatch):
    calls = []
    _fake_module(monkeypatch, "io.export", plottable=lambda run: {"time_s": "s", "friction_work_J": "J"})
    # plot_variables returns the path written
    _fake_module(monkeypatch, "report.run_plots", plot_variables=lambda runs, names, png, units=None: calls.append((runs, names, png)) or png)
    runs = []
    for name in ("a", "b"):
        (tmp_path / name).mkdir()
        (tmp_path / name / "run.json").write_text("{}")
        runs.append(tmp_path / name)
    rc, out, err = run(capsys, "plot", *runs, "friction_work_J", "peak_torque_Nm")
    assert rc == 0, err
    png = runs[0] / "plot_friction_work_J_peak_torque_Nm.png"
    assert calls == [(runs, ["friction_work_J", "peak_torque_Nm"], png)] and out == f"clutchjax plot: wrote {png}\n"
    rc, out, _ = run(capsys, "plot", runs[0], "--list")
    assert rc == 0 and out == "time_s  s\nfriction_work_J  J\n"
    rc, out, _ = run(capsys, "plot", runs[0], "x", "--png", tmp_path / "f.png")
    assert rc == 0 and calls[-1][2] == tmp_path / "f.png"
    assert_one_line_error(*run(capsys, "plot", runs[0]), "no variable given")
    assert_one_line_error(*run(capsys, "plot", "friction_work_J"), "no run folder given")
    assert_one_line_error(*run(capsys, "plot", runs[0], "x", "--png", tmp_path / "no" / "f.png"), "does not exist")


# ---- sensitivity (run_sensitivity faked: the wiring) --------------------------------------------------


def test_sensitivity_is_a_thin_call_with_every_option(capsys, tmp_path, monkeypatch):
    calls = []

    def run_sensitivity(params, profile, config, out, **kw):
        calls.append((params, profile, config, out, kw))
        return {
            "files": [str(out / "sobol.json"), str(out / "elasticities.md")],
            "sobol": {
                "parameters": ["clutch.mu_static", "fan.inertia_kg_m2", "engine.speed_rpm", "thermal.thickness_m"],
                "n": 8,
                "metrics": {"friction_work_J": {"total": [0.5, 0.1, 0.9, 0.05], "total_ci": [[0.4, 0.6], [0.0, 0.2], [0.8, 1.0], [0.0, 0.1]]}},
            },
        }

    _fake_module(monkeypatch, "report.sensitivity_outputs", run_sensitivity=run_sensitivity)
    out = tmp_path / "s"
    argv = ["sensitivity", "--samples", "8", "--spread", "0.2", "--strategy", "linear", "--speed-rpm", "5000", "--t-end", "0.5", "--out", out]
    rc, text, err = run(capsys, *argv)
    assert rc == 0, err
    params, profile, config, folder, kw = calls[0]
    assert folder == out and out.is_dir() and isinstance(profile, cj.Linear) and params.engine.speed_rpm == 5000
    assert (config.n_radial, config.n_axial, config.t_end_s) == (401, 61, 0.5)
    assert kw["samples"] == 8 and kw["spread"] == 0.2 and kw["ranges"] is None and kw["force"] is False and kw["resume"] is False
    assert kw["case"]["strategy"] == "linear" and kw["case"]["speed_rpm"] == 5000 and kw["case"]["n_radial"] == 401
    assert callable(kw["progress"])
    assert f"wrote {out}/ (sobol.json, elasticities.md)" in text
    assert "engine.speed_rpm 0.90 [0.80, 1.00], clutch.mu_static 0.50 [0.40, 0.60], fan.inertia_kg_m2 0.10 [0.00, 0.20]" in text
    rc, text, err = run(capsys, *argv, "--resume", "--json", "--n-radial", "11")
    assert rc == 0 and calls[-1][4]["resume"] is True and json.loads(text)["sobol"]["n"] == 8 and json.loads(text)["out"] == str(out)
    # the default spread, --force, and the library's form of the indices ({metric: {parameter: {...}}})
    calls.clear()
    per_path = {"clutch.mu_static": {"total": 0.3, "total_ci": [0.2, 0.4]}, "fan.inertia_kg_m2": {"total": 0.7}, "x": {"total": None}}
    _fake_module(monkeypatch, "report.sensitivity_outputs", run_sensitivity=lambda *a, **kw: calls.append(kw) or {"sobol": {"metrics": {"jerk": per_path}}})
    rc, text, err = run(capsys, "sensitivity", "--samples", "8", "--out", out, "--force", "--n-radial", "11", "--n-axial", "5")
    assert rc == 0, err
    assert calls[-1]["force"] is True and calls[-1]["spread"] == 0.1 and calls[-1]["case"]["n_axial"] == 5
    assert "  jerk: largest total Sobol' indices fan.inertia_kg_m2 0.70, clutch.mu_static 0.30 [0.20, 0.40]\n" in text


def test_sensitivity_ranges_file_goes_through_load_ranges(capsys, tmp_path, monkeypatch):
    import clutchjax.studies.sensitivity as sensitivity

    seen = []
    ranges = {"clutch.mu_static": (0.28, 0.33, "")}
    monkeypatch.setattr(sensitivity, "load_ranges", lambda path, params: seen.append(path) or ranges, raising=False)
    _fake_module(monkeypatch, "report.sensitivity_outputs", run_sensitivity=lambda *a, **kw: seen.append(kw["ranges"]) or {})
    path = tmp_path / "r.toml"
    path.write_text("")
    rc, _, err = run(capsys, "sensitivity", "--samples", "8", "--ranges", path, "--out", tmp_path / "s")
    assert rc == 0, err
    assert seen == [str(path), ranges]


def test_the_library_functions_the_commands_call_take_these_arguments(tmp_path):
    """The interfaces the wiring is written against (each skipped while its module is missing)."""
    import inspect

    params, config = cj.default_params(), cj.SimConfig(snapshot_times_s=())
    profile = cj.strategy("sigmoid")
    export = pytest.importorskip("clutchjax.io.export")
    inspect.signature(export.write_run).bind(
        tmp_path, None, params=params, profile=profile, config=config, initial_state=None, mat=False, force=False, metadata={}
    )
    inspect.signature(export.plottable).bind(tmp_path)
    run_plots = pytest.importorskip("clutchjax.report.run_plots")
    inspect.signature(run_plots.plot_variables).bind([tmp_path], ["x"], tmp_path / "p.png")
    outputs = pytest.importorskip("clutchjax.report.sensitivity_outputs")
    inspect.signature(outputs.run_sensitivity).bind(
        params, profile, config, tmp_path, samples=8, spread=0.1, ranges=None, case={}, progress=print, force=False, resume=False
    )
    from clutchjax.studies.sensitivity import load_ranges

    inspect.signature(load_ranges).bind(tmp_path / "r.toml", params)


def test_every_option_that_takes_a_value_says_what_it_takes():
    """A metavar (FILE, DIR, N, SECONDS, ...) or its choices on every option with a value: the
    help had shown argparse's upper-cased names (KNOTS, OUT, TEMPERATURE_LIMIT) and no choices
    for --family."""
    import argparse

    from clutchjax.cli.commands import build_parser

    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    bare = {
        name: [a.option_strings[0] for a in sp._actions if a.option_strings and a.nargs != 0 and a.metavar is None and a.choices is None]
        for name, sp in sub.choices.items()
    }
    assert not {k: v for k, v in bare.items() if v}, bare


@pytest.mark.parametrize("command", ["params", "plot"])
def test_commands_that_compile_nothing_do_not_offer_no_cache(capsys, command):
    rc = cli.main([command, "--help"])
    assert rc == 0 and "--no-cache" not in capsys.readouterr().out
    assert cli.main(["params", "--no-cache"]) == 0  # still accepted, for scripts that pass it to every command


# (command, option, library function, its parameter): the option's default is the parameter's
SAME_DEFAULTS = [
    ("sweep", "--chunk", "clutchjax.io.batch:run_batch", "chunk_size"),
    ("sweep", "--chunk", "clutchjax.studies.posterior:sweep_bands", "chunk"),
    ("sweep", "--samples", "clutchjax.studies.posterior:sweep_bands", "n_samples"),
    ("sensitivity", "--samples", "clutchjax.studies.sensitivity:sobol_study", "n"),
    ("calibrate", "--lr", "clutchjax.studies.calibration:fit_targets", "lr"),
    ("calibrate", "--lm", "clutchjax.studies.calibration:fit_targets", "lm_iterations"),
    ("calibrate", "--lr", "clutchjax.studies.calibration:calibrate", "lr"),
]


@pytest.mark.parametrize("command,option,function,parameter", SAME_DEFAULTS, ids=[f"{c} {o} = {f.split(':')[1]}({p})" for c, o, f, p in SAME_DEFAULTS])
def test_the_command_line_and_the_api_have_the_same_defaults(command, option, function, parameter):
    """A user who moves from a command to the function it calls keeps its behaviour: the
    option's default is the function's (run_batch had chunks of 32 and sobol_study N = 64
    against the commands' 16 and 128)."""
    import importlib
    import inspect

    module, name = function.split(":")
    default = inspect.signature(getattr(importlib.import_module(module), name)).parameters[parameter].default
    action = next(a for a in _subparsers()[1][command]._actions if option in a.option_strings)
    assert action.default == default, (command, option, action.default, function, parameter, default)


def test_calibrate_steps_default_is_the_api_default():
    """--steps has two defaults (the paper fit, the targets fit), both stated in its help and
    both the library's."""
    import inspect

    from clutchjax.studies import calibration

    help_text = next(a for a in _subparsers()[1]["calibrate"]._actions if "--steps" in a.option_strings).help
    paper = inspect.signature(calibration.calibrate).parameters["steps"].default
    targets = inspect.signature(calibration.fit_targets).parameters["steps"].default
    assert f"default {paper}; {targets} with --targets" in help_text, (help_text, paper, targets)


def test_without_out_the_file_commands_use_a_fixed_folder_that_a_rerun_continues(capsys, tmp_path, monkeypatch):
    """The one output-folder rule (README, "Output folders"): reproduce and sensitivity had
    written into a new timestamped folder each time, optimize and calibrate into a fixed one."""
    from clutchjax.cli import reproduce as rep_cli
    from clutchjax.cli import sensitivity as sens_cli
    from clutchjax.report import reproduce as rep
    from clutchjax.studies import calibration, profile_optimization

    monkeypatch.chdir(tmp_path)
    seen = []
    monkeypatch.setattr(rep, "reproduce", lambda out, force, params, config: seen.append((out, force)) or {"out": out, "cases": {}, "against_paper": {}})
    import clutchjax.report.reproduce  # noqa: F401  (the command imports it by name at run time)

    for _ in range(2):
        cli.main(["reproduce", "--json"])
    assert seen == [("clutchjax-reproduce", True)] * 2
    assert rep_cli.DEFAULT_OUT == "clutchjax-reproduce" and sens_cli.DEFAULT_OUT == "clutchjax-sensitivity"
    assert profile_optimization.DEFAULT_OUT == "clutchjax-optimize" and calibration.DEFAULT_OUT == "clutchjax-calibrate"
    for command, default in (("reproduce", "./clutchjax-reproduce"), ("sensitivity", "./clutchjax-sensitivity"), ("optimize", "./clutchjax-optimize"), ("calibrate", "./clutchjax-calibrate")):
        help_text = next(a for a in _subparsers()[1][command]._actions if "--out" in a.option_strings).help
        assert default in help_text, (command, help_text)
    for command in ("simulate", "sweep", "cycle"):
        help_text = next(a for a in _subparsers()[1][command]._actions if "--out" in a.option_strings).help
        assert "not written" in help_text or "default: not" in help_text, (command, help_text)
