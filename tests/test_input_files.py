"""A stored run is continued only with the input files it began with.

Every file a command reads through the checked readers (parameters, profiles, schedules and
targets with the profile files they name, uncertainty, ranges, posterior and state files) is
recorded with the SHA-256 of its bytes (clutchjax.io.input_log), kept in the run's folder as
inputs.json (clutchjax.io.inputs), and compared when the command resumes there: a changed,
added or dropped file starts the run afresh with one note naming it.

The per-command tests stop each command where its work would begin (the library call is
replaced by a stand-in that reports its first progress line and records whether it was
asked to start afresh), so that each checks the command's own wiring in seconds; the sweep
is also run for real, to show that its numbers after the change are those of a fresh run.
"""

from __future__ import annotations

import hashlib
import json
import os

import pytest
from cli_helpers import run

import clutchjax as cj
from clutchjax.cli.common import print_progress
from clutchjax.io import input_log, inputs
from clutchjax.studies.uncertainty import DEFAULT_FILE as UNCERTAINTY_FILE


def _params(path, mu=0.30):
    path.write_text(f"[clutch]\nmu_static = {mu}\n")
    return path


def _sha(path):
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _recorded(out):
    return {e["path"]: (e["kind"], e["sha256"]) for e in json.loads((out / "inputs.json").read_text())["files"]}


# -- The record.


def test_recording_holds_every_file_read_nested_ones_included(tmp_path):
    params = _params(tmp_path / "p.toml")
    cj.save_profile(cj.strategy("linear"), tmp_path / "ramp.json")
    targets = tmp_path / "t.toml"
    targets.write_text('[[case]]\nprofile = "ramp.json"\n[case.targets]\nfriction_work_J = { value = 1e5, sigma = 1e3 }\n')
    schedule = tmp_path / "s.toml"
    schedule.write_text('[[phase]]\nkind = "engage"\nduration_s = 1.5\nprofile = "ramp.json"\n')
    cj.load_params(params)  # outside a recording: nothing is kept anywhere
    with input_log.recording() as files:
        cj.load_params(params)
        cj.load_targets(targets, cj.default_params())
        cj.load_schedule(schedule)
    assert files == {
        str(params): ("parameter file", _sha(params)),
        str(targets): ("targets file", _sha(targets)),
        str(tmp_path / "ramp.json"): ("profile file", _sha(tmp_path / "ramp.json")),
        str(schedule): ("schedule file", _sha(schedule)),
    }


def test_a_state_file_is_recorded(tmp_path):
    path = cj.save_state(cj.initial_state(cj.default_params()), tmp_path / "s.npz")
    with input_log.recording() as files:
        cj.load_state(path)
    assert files == {str(path): ("state file", _sha(path))}


def test_changed_input_names_the_file_that_differs(tmp_path):
    a, b = _params(tmp_path / "a.toml"), _params(tmp_path / "b.toml", 0.31)
    with input_log.recording() as files:
        cj.load_params(a)
    out = tmp_path / "run"
    out.mkdir()
    assert inputs.changed_input(out, files) is None  # nothing stored yet: the records' identities decide
    inputs.save_inputs(out, files)
    assert inputs.changed_input(out, files) is None
    _params(a, 0.32)
    with input_log.recording() as edited:
        cj.load_params(a)
    assert inputs.changed_input(out, edited) == f"the parameter file {a} has changed since the run stored in {out} read it"
    _params(a)
    with input_log.recording() as more:
        cj.load_params(a)
        cj.load_params(b)
    inputs.save_inputs(out, files)
    assert inputs.changed_input(out, more).startswith(f"the parameter file {b} was not an input of the run stored in {out}")
    assert inputs.changed_input(out, input_log.InputFiles()) == f"the run stored in {out} read the parameter file {a}, which this run does not"


@pytest.mark.parametrize(
    "text, why",
    [
        ("\xff garbage", "is unreadable"),
        ("[1, 2]", "is not a clutchjax-inputs/1 record"),
        ('{"format": "clutchjax-inputs/1", "files": [{"path": "rel.toml", "kind": "parameter file", "sha256": "00"}]}', "holds an entry that is not"),
        ('{"format": "clutchjax-inputs/1", "files": [{"path": "/a.toml", "kind": "parameter file", "sha256": "' + "g" * 64 + '"}]}', "holds an entry"),
        ("[" * 100000 + "]" * 100000, "is unreadable"),
    ],
    ids=["not-utf8", "a-list", "relative-path", "not-a-sha", "deep"],
)
def test_a_record_that_cannot_be_read_counts_as_changed(tmp_path, text, why):
    (tmp_path / "inputs.json").write_text(text, encoding="latin-1")
    assert why in inputs.changed_input(tmp_path, input_log.InputFiles())


def test_a_record_that_is_a_fifo_is_refused_without_blocking(tmp_path):
    os.mkfifo(tmp_path / "inputs.json")
    assert "is unreadable" in inputs.changed_input(tmp_path, input_log.InputFiles())


# -- Each resumable command.


class _Stop(Exception):
    """Raised by the stand-ins where the command's work would begin."""


def _three_runs(capsys, argv, edit, out, calls, expect):
    """Run ``argv`` three times: afresh, again unchanged, after ``edit()``; returns the notes."""
    notes = []
    for step in ("first", "same", "edited"):
        if step == "edited":
            edit()
        with pytest.raises(_Stop):
            run(capsys, *argv)
        notes.append([line for line in capsys.readouterr().err.splitlines() if "starting afresh" in line])
    assert calls == expect, calls
    assert notes[0] == notes[1] == []
    assert len(notes[2]) == 1, notes
    return notes[2][0]


def test_optimize_starts_afresh_when_its_parameter_file_changed(capsys, tmp_path, monkeypatch):
    from clutchjax.studies import profile_optimization as po

    calls = []

    def optimise(params, settings, out, restart, log, config):
        calls.append(restart)
        log("working")
        raise _Stop

    monkeypatch.setattr(po, "optimise", optimise)
    p, out = _params(tmp_path / "p.toml"), tmp_path / "o"
    note = _three_runs(capsys, ["optimize", "--params", p, "--out", out, "--steps", "1"], lambda: _params(p, 0.31), out, calls, [False, False, True])
    assert note == f"clutchjax optimize: note: the parameter file {p} has changed since the run stored in {out} read it; starting afresh"
    assert _recorded(out) == {str(p): ("parameter file", _sha(p))}


def test_robust_control_starts_afresh_when_its_uncertainty_file_changed(capsys, tmp_path, monkeypatch):
    from clutchjax.report import control_study

    calls = []

    def study(params, uncertainty, settings, controller, robust, out, restart, **kw):
        calls.append(restart)
        kw["log"]("working")
        raise _Stop

    monkeypatch.setattr(control_study, "study", study)
    u, out = tmp_path / "u.toml", tmp_path / "o"
    u.write_text(UNCERTAINTY_FILE.read_text())
    argv = ["optimize", "--controller", "slip-pi", "--robust", "--uncertainty", u, "--out", out, "--steps", "1", "--samples", "2", "--mc-samples", "4"]
    note = _three_runs(capsys, argv, lambda: u.write_text(u.read_text() + "\n# edited\n"), out, calls, [False, False, True])
    assert f"the uncertainty file {u} has changed since the run stored in {out} read it; starting afresh" in note


def test_calibrate_starts_afresh_when_a_profile_its_targets_name_changed(capsys, tmp_path, monkeypatch):
    from clutchjax.studies import calibration

    calls = []

    def fit(targets, free, base, config, **kw):
        calls.append(kw["restart"])
        kw["log"]("working")
        raise _Stop

    monkeypatch.setattr(calibration, "fit_targets", fit)
    cj.save_profile(cj.strategy("linear"), tmp_path / "ramp.json")
    t, out = tmp_path / "t.toml", tmp_path / "o"
    t.write_text('[[case]]\nprofile = "ramp.json"\n[case.targets]\nfriction_work_J = { value = 1e5, sigma = 1e3 }\n')
    argv = ["calibrate", "--targets", t, "--free", "clutch.mu_coulomb", "--out", out]
    note = _three_runs(capsys, argv, lambda: cj.save_profile(cj.strategy("quartic"), tmp_path / "ramp.json"), out, calls, [False, False, True])
    assert f"the profile file {tmp_path / 'ramp.json'} has changed" in note
    assert set(_recorded(out)) == {str(t), str(tmp_path / "ramp.json")}


def test_paper_calibration_starts_afresh_when_its_parameter_file_changed(capsys, tmp_path, monkeypatch):
    from clutchjax.studies import calibration

    calls = []

    def calibrate(out, steps, lr, restart, base, log, config):
        calls.append(restart)
        log("working")
        raise _Stop

    monkeypatch.setattr(calibration, "calibrate", calibrate)
    p, out = _params(tmp_path / "p.toml"), tmp_path / "o"
    note = _three_runs(capsys, ["calibrate", "--params", p, "--out", out], lambda: _params(p, 0.31), out, calls, [False, False, True])
    assert f"the parameter file {p} has changed" in note


def test_sensitivity_resume_starts_afresh_when_its_ranges_file_changed(capsys, tmp_path, monkeypatch):
    from clutchjax.report import sensitivity_outputs

    calls = []

    def study(params, profile, config, out, **kw):
        calls.append((kw["force"], kw["resume"]))
        kw["progress"]("working")
        raise _Stop

    monkeypatch.setattr(sensitivity_outputs, "run_sensitivity", study)
    r, out = tmp_path / "r.toml", tmp_path / "o"
    r.write_text('[ranges]\n"clutch.mu_static" = { lo = 0.28, hi = 0.32 }\n')
    argv = ["sensitivity", "--ranges", r, "--out", out, "--samples", "8"]
    with pytest.raises(_Stop):
        run(capsys, *argv)
    capsys.readouterr()
    argv.append("--resume")
    note = _three_runs(capsys, argv, lambda: r.write_text('[ranges]\n"clutch.mu_static" = { lo = 0.27, hi = 0.32 }\n'), out, calls, [(False, False), (False, True), (False, True), (True, False)])
    assert f"the ranges file {r} has changed" in note


def test_cycle_resume_starts_afresh_when_its_schedule_changed(capsys, tmp_path, monkeypatch):
    from clutchjax.studies import cycle

    calls = []

    def call(self, done=(), on_phase=None):
        calls.append(len(done))
        print_progress("working")
        raise _Stop

    monkeypatch.setattr(cycle.Cycle, "__call__", call)
    s, out = tmp_path / "s.toml", tmp_path / "o"
    s.write_text('[[phase]]\nkind = "engage"\nduration_s = 1.5\nstrategy = "sigmoid"\n')
    argv = ["cycle", "--schedule", s, "--out", out, "--no-thermal"]
    with pytest.raises(_Stop):
        run(capsys, *argv)
    capsys.readouterr()
    stored = out / "phases" / "phase_000.npz"  # a phase of the first schedule: gone once it changed

    def edit():
        s.write_text(s.read_text().replace("1.5", "1.6"))
        stored.write_bytes(b"a phase")

    note = _three_runs(capsys, [*argv, "--resume"], edit, out, calls, [0, 0, 0, 0])
    assert f"the schedule file {s} has changed" in note
    assert not stored.exists()


def test_sweep_resume_after_a_changed_profile_gives_the_fresh_result(capsys, tmp_path):
    """For real: the stored chunks of the first profile are not reused for the second."""
    p, out = tmp_path / "p.json", tmp_path / "o"
    argv = ["sweep", "--no-thermal", "--speed-rpm", "3000:4000:1000", "--chunk", "2", "--profile", p, "--json"]
    cj.save_profile(cj.strategy("quartic"), p)
    rc, fresh, _ = run(capsys, *argv)
    cj.save_profile(cj.strategy("linear"), p)
    assert run(capsys, *argv, "--out", out)[0] == 0
    cj.save_profile(cj.strategy("quartic"), p)
    rc, resumed, err = run(capsys, *argv, "--out", out, "--resume")
    metrics = ("friction_work_J", "engagement_time_s", "peak_jerk_rad_s3")
    assert rc == 0 and [[r[k] for k in metrics] for r in json.loads(resumed)] == [[r[k] for k in metrics] for r in json.loads(fresh)]
    assert f"clutchjax sweep: note: the profile file {p} has changed since the run stored in {out} read it; starting afresh" in err.splitlines()
    assert "already done" not in err
    assert _recorded(out) == {str(p): ("profile file", _sha(p))}
