"""Duty-cycle schedules (clutchjax.studies.schedule): the file form round-trips, profile files are
found beside the schedule, and every bad value or order is one line that names the file, the
phase (from 1), its kind, the key and the value. Nothing here simulates or compiles."""

import re

import numpy as np
import pytest

import clutchjax as cj
from clutchjax.studies import schedule as sc
from clutchjax.studies.schedule import Phase, Schedule, coast, engage, hold, release

ENGAGE = 'kind = "engage"\nduration_s = 1.5\nstrategy = "sigmoid"'
HOLD = 'kind = "hold"\nduration_s = 2.0'
RELEASE = 'kind = "release"\nduration_s = 0.5'
COAST = 'kind = "coast"\nduration_s = 60.0'


def toml(*phases, top=""):
    """Schedule text: ``top`` lines, then one [[phase]] table per entry of ``phases``."""
    return top + "".join(f"\n[[phase]]\n{p}\n" for p in phases)


def write(tmp_path, text, name="s.toml"):
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def load_error(path, match):
    """The one-line message of the ParameterError load_schedule(path) raises, which names the file."""
    with pytest.raises(cj.ParameterError, match=re.escape(match)) as info:
        sc.load_schedule(path)
    message = str(info.value)
    assert "\n" not in message and str(path) in message, message
    return message


def test_example_schedule():
    s = sc.example_schedule()
    assert [p.kind for p in s.phases] == ["engage", "hold", "release", "coast"] * 3
    assert s.engagements == (0, 4, 8) and s.duration_s == 3 * (1.5 + 2.0 + 0.5 + 60.0) and s.fade is True
    first = s.phases[0]
    assert first.profile == cj.strategy("sigmoid") and first.profile_name == "sigmoid" and first.speed_rpm == 6000.0
    assert s.phases[2].ramp_s == 0.2


def test_example_round_trips_through_a_file(tmp_path):
    s = sc.example_schedule()
    text = sc.schedule_to_toml(s)
    back = sc.load_schedule(write(tmp_path, text))
    assert back.phases == s.phases and back.fade == s.fade and back.source == str(tmp_path / "s.toml")
    assert sc.schedule_to_toml(back) == text


def test_round_trip_of_every_field(tmp_path):
    note = 'a "quoted" \\ note\nover two lines\t\x00\x7f, μ(T) and 😀'
    s = Schedule(
        (engage(2.0, "quartic", note=note), hold(1.0), hold(0.5, note="x"), release(1.0, ramp_s=1.0), coast(86400.0), engage(0.25, "linear", speed_rpm=12000)),
        fade=False,
    )
    back = sc.load_schedule(write(tmp_path, sc.schedule_to_toml(s)))
    assert back.phases == s.phases and back.fade is False
    assert back.phases[0].note == note and back.phases[0].speed_rpm is None


def test_defaults_of_a_file(tmp_path):
    s = sc.load_schedule(write(tmp_path, toml(ENGAGE, RELEASE, 'kind = "engage"\nduration_s = 3600\nstrategy = "exponential"')))
    assert s.fade is True and s.phases[1].ramp_s == 0.2 and s.phases[0].speed_rpm is None
    assert s.phases[2].duration_s == 3600.0 and isinstance(s.phases[2].duration_s, float) and s.engagements == (0, 2)


def test_profile_file_is_found_beside_the_schedule(tmp_path, monkeypatch):
    folder = tmp_path / "cycle"
    (folder / "profiles").mkdir(parents=True)
    table = cj.Tabulated(np.array([0.0, 0.5, 1.0]), np.array([0.0, 4e5, 1e6]))
    cj.save_profile(table, folder / "profiles" / "ramp.json")
    path = write(folder, toml('kind = "engage"\nduration_s = 1.5\nprofile = "profiles/ramp.json"\nspeed_rpm = 5000', RELEASE))
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)  # relative to the schedule's folder, not the working one
    phase = sc.load_schedule(path).phases[0]
    assert isinstance(phase.profile, cj.Tabulated) and phase.profile_name == "profiles/ramp.json" and phase.speed_rpm == 5000.0
    np.testing.assert_array_equal(phase.profile.pressures_Pa, table.pressures_Pa)
    # written back, the path is the one given: the copy in the same folder reads the same file
    again = sc.load_schedule(write(folder, sc.schedule_to_toml(sc.load_schedule(path)), "again.toml")).phases[0]
    assert again.profile_name == "profiles/ramp.json"
    np.testing.assert_array_equal(again.profile.times_s, table.times_s)
    # from a dict, relative to base_dir
    data = {"phase": [{"kind": "engage", "duration_s": 1.0, "profile": "profiles/ramp.json"}]}
    assert isinstance(sc.schedule_from_dict(data, base_dir=folder).phases[0].profile, cj.Tabulated)


def test_valid_orders(tmp_path):
    for phases in [
        (ENGAGE,),
        (ENGAGE, HOLD, HOLD, RELEASE),
        (ENGAGE, RELEASE),
        (ENGAGE, ENGAGE),
        (COAST, ENGAGE, RELEASE, COAST),
        (ENGAGE, RELEASE, COAST, ENGAGE, HOLD, RELEASE, COAST),
    ]:
        assert len(sc.load_schedule(write(tmp_path, toml(*phases))).phases) == len(phases)


SPEED = 'kind = "engage"\nduration_s = 1.5\nstrategy = "sigmoid"\nspeed_rpm = @'
RAMP = 'kind = "release"\nduration_s = 0.5\nramp_s = @'

# (schedule text, what the message says: the phase number and kind, the key and the value)
BAD_FILES = {
    # kinds
    "unknown-kind": (toml(ENGAGE, 'kind = "spin"\nduration_s = 1'), "phase 2: kind = 'spin' is not a phase kind"),
    "kind-not-a-string": (toml(ENGAGE, "kind = 3\nduration_s = 1"), "phase 2: kind = 3 is not a phase kind"),
    "missing-kind": (toml(ENGAGE, "duration_s = 1"), "phase 2: kind is missing"),
    # keys
    "key-of-another-kind": (toml(ENGAGE, HOLD + "\nramp_s = 0.1"), "phase 2 (hold): unknown key ramp_s = 0.1 (ramp_s belongs to release phases)"),
    "unknown-key": (toml(ENGAGE + "\nspeed = 6000"), "phase 1 (engage): unknown key speed = 6000"),
    "strategy-on-a-coast": (toml(ENGAGE, COAST + '\nstrategy = "linear"'), "phase 2 (coast): unknown key strategy = 'linear'"),
    "missing-duration": (toml(ENGAGE, 'kind = "coast"'), "phase 2 (coast): duration_s is missing"),
    # durations
    "negative-duration": (toml(ENGAGE, 'kind = "hold"\nduration_s = -1'), "phase 2 (hold): duration_s = -1 is outside the valid range (0, 3600] s"),
    "zero-duration": (toml(ENGAGE, 'kind = "coast"\nduration_s = 0'), "phase 2 (coast): duration_s = 0 is outside the valid range (0, 86400] s"),
    "nan-duration": (toml('kind = "engage"\nduration_s = nan\nstrategy = "sigmoid"'), "phase 1 (engage): duration_s = nan is not finite"),
    "inf-duration": (toml(ENGAGE, 'kind = "release"\nduration_s = inf'), "phase 2 (release): duration_s = inf is not finite"),
    "string-duration": (toml(ENGAGE, 'kind = "hold"\nduration_s = "2"'), "phase 2 (hold): duration_s = '2' must be a number"),
    "bool-duration": (toml(ENGAGE, 'kind = "hold"\nduration_s = true'), "phase 2 (hold): duration_s = True must be a number, not a bool"),
    "list-duration": (toml(ENGAGE, 'kind = "hold"\nduration_s = [2]'), "phase 2 (hold): duration_s = [2] must be a number"),
    "huge-int-duration": (toml(ENGAGE, 'kind = "hold"\nduration_s = 1' + "0" * 400), "phase 2 (hold): duration_s = 1000"),
    "long-engage": (
        toml('kind = "engage"\nduration_s = 3601\nstrategy = "sigmoid"'),
        "phase 1 (engage): duration_s = 3601 is outside the valid range (0, 3600]",
    ),
    "long-hold": (toml(ENGAGE, 'kind = "hold"\nduration_s = 3600.5'), "phase 2 (hold): duration_s = 3600.5 is outside the valid range (0, 3600] s"),
    "long-release": (toml(ENGAGE, 'kind = "release"\nduration_s = 4000'), "phase 2 (release): duration_s = 4000 is outside"),
    "long-coast": (toml(ENGAGE, 'kind = "coast"\nduration_s = 86401'), "phase 2 (coast): duration_s = 86401 is outside the valid range (0, 86400] s"),
    # engine speed: Engine.speed_rpm's range
    "zero-speed": (toml(ENGAGE, SPEED.replace("@", "0")), "phase 2 (engage): speed_rpm = 0 is outside the valid range (0, 12000] r/min"),
    "fast-speed": (toml(SPEED.replace("@", "12001")), "phase 1 (engage): speed_rpm = 12001 is outside the valid range (0, 12000] r/min"),
    "negative-speed": (toml(SPEED.replace("@", "-6000")), "phase 1 (engage): speed_rpm = -6000 is outside"),
    "string-speed": (toml(SPEED.replace("@", '"6000"')), "phase 1 (engage): speed_rpm = '6000' must be a number"),
    "nan-speed": (toml(SPEED.replace("@", "nan")), "phase 1 (engage): speed_rpm = nan is not finite"),
    # release ramp
    "zero-ramp": (toml(ENGAGE, RAMP.replace("@", "0")), "phase 2 (release): ramp_s = 0 is outside the valid range (0, 0.5] s"),
    "ramp-past-the-phase": (toml(ENGAGE, RAMP.replace("@", "0.6")), "phase 2 (release): ramp_s = 0.6 is outside the valid range (0, 0.5] s"),
    "bool-ramp": (toml(ENGAGE, RAMP.replace("@", "false")), "phase 2 (release): ramp_s = False must be a number"),
    # profiles
    "both": (
        toml('kind = "engage"\nduration_s = 1\nstrategy = "linear"\nprofile = "p.json"'),
        "phase 1 (engage): both strategy = 'linear' and profile = 'p.json' are",
    ),
    "neither": (toml('kind = "engage"\nduration_s = 1'), "phase 1 (engage): neither strategy nor profile"),
    "unknown-strategy": (toml('kind = "engage"\nduration_s = 1\nstrategy = "fast"'), "phase 1 (engage): strategy = 'fast' is not a strategy"),
    "strategy-not-a-string": (toml('kind = "engage"\nduration_s = 1\nstrategy = 2'), "phase 1 (engage): strategy = 2 is not a strategy"),
    "missing-profile-file": (toml(ENGAGE, 'kind = "engage"\nduration_s = 1\nprofile = "none.json"'), "phase 2 (engage): profile = 'none.json': profile file"),
    "bad-profile-file": (toml('kind = "engage"\nduration_s = 1\nprofile = "bad.json"'), "phase 1 (engage): profile = 'bad.json': profile file"),
    "profile-not-a-path": (toml('kind = "engage"\nduration_s = 1\nprofile = 1.5'), "phase 1 (engage): profile = 1.5 must be the path of a profile file"),
    "empty-profile-path": (toml('kind = "engage"\nduration_s = 1\nprofile = ""'), "phase 1 (engage): profile = '' must be the path"),
    # notes
    "note-not-a-string": (toml(ENGAGE, COAST + "\nnote = 3"), "phase 2 (coast): note = 3 must be a string"),
    # order
    "hold-first": (toml(HOLD, ENGAGE), "phase 1 (hold): kind = 'hold' cannot open a schedule"),
    "release-first": (toml(RELEASE, ENGAGE), "phase 1 (release): kind = 'release' cannot open a schedule"),
    "hold-after-release": (toml(ENGAGE, RELEASE, HOLD), "phase 3 (hold): kind = 'hold' cannot follow phase 2 (release)"),
    "hold-after-coast": (toml(ENGAGE, RELEASE, COAST, HOLD), "phase 4 (hold): kind = 'hold' cannot follow phase 3 (coast)"),
    "coast-after-engage": (toml(ENGAGE, COAST), "phase 2 (coast): kind = 'coast' cannot follow phase 1 (engage) directly"),
    "coast-after-hold": (toml(ENGAGE, HOLD, COAST), "phase 3 (coast): kind = 'coast' cannot follow phase 2 (hold) directly"),
    "release-after-release": (toml(ENGAGE, RELEASE, RELEASE), "phase 3 (release): kind = 'release' cannot follow phase 2 (release)"),
    "release-after-coast": (toml(ENGAGE, RELEASE, COAST, RELEASE), "phase 4 (release): kind = 'release' cannot follow phase 3 (coast)"),
    "no-engage": (toml(COAST, COAST), "no engage phase (kinds: coast)"),
    # the file as a whole
    "no-phases": ("fade = true\n", "no phases"),
    "fade-not-a-bool": (toml(ENGAGE, top="fade = 1\n"), "fade = 1 must be true or false"),
    "unknown-top-key": (toml(ENGAGE, top="speed_rpm = 6000\n"), "unknown top-level key speed_rpm = 6000"),
    "phase-as-a-table": ("[phase]\n" + ENGAGE + "\n", "phase is a single table ([phase])"),
    "phase-not-tables": ("phase = [1, 2]\n", "phase 1: must be a table of keys (a [[phase]] header), not 1"),
    "too-many-phases": (toml(ENGAGE, *[COAST] * sc.MAX_PHASES), f"{sc.MAX_PHASES + 1} phases; the limit is {sc.MAX_PHASES}"),
    "duplicate-key": (toml(ENGAGE, HOLD + "\nduration_s = 3"), "malformed"),
    "deep": (toml(ENGAGE + "\nnote = " + "[" * 40 + "]" * 40), "is nested more than 32 levels deep; a schedule file needs 3"),
    "empty": ("", "is empty"),
}


@pytest.mark.parametrize("case", list(BAD_FILES))
def test_bad_schedule_file(tmp_path, case):
    text, match = BAD_FILES[case]
    (tmp_path / "bad.json").write_text('{"family": "tabulated", "times_s": [0, 1]}')
    load_error(write(tmp_path, text), match)


def test_schedule_file_itself(tmp_path):
    load_error(tmp_path / "none.toml", "does not exist or is not a file")
    load_error(tmp_path, "is not a file")
    load_error(write(tmp_path, toml(ENGAGE), "s.json"), "unknown extension '.json'; a schedule is a .toml file")


BAD_PHASES = [
    (lambda: Phase("hold", -1), "phase (hold): duration_s = -1 is outside the valid range (0, 3600] s"),
    (lambda: Phase("spin", 1), "phase: kind = 'spin' is not a phase kind"),
    (lambda: hold(True), "phase (hold): duration_s = True must be a number"),
    (lambda: hold(np.array([1.0, 2.0])), "phase (hold): duration_s = array([1., 2.]) must be a number"),
    (lambda: coast(1e6), "phase (coast): duration_s = 1e+06 is outside the valid range (0, 86400] s"),
    (lambda: engage(1.5, speed_rpm=20000), "phase (engage): speed_rpm = 20000 is outside the valid range (0, 12000] r/min"),
    (lambda: engage(1.5, profile="fast"), "phase (engage): profile = 'fast' is not a strategy"),
    (lambda: engage(1.5, profile=3), "phase (engage): profile = 3: profile must be a strategy name"),
    (lambda: Phase("engage", 1.5), "phase (engage): profile is missing"),
    (lambda: Phase("engage", 1.5, cj.Sigmoid(), profile_name=3), "phase (engage): profile_name = 3 must be a string"),
    (lambda: release(0.5, ramp_s=1.0), "phase (release): ramp_s = 1 is outside the valid range (0, 0.5] s"),
    (lambda: release(float("inf")), "phase (release): duration_s = inf is not finite"),
    (lambda: Phase("hold", 1.0, speed_rpm=6000), "phase (hold): speed_rpm = 6000 is for engage phases only"),
    (lambda: Phase("coast", 1.0, profile=cj.Linear()), "phase (coast): profile = Linear("),
    (lambda: Phase("release", 1.0, profile_name="x"), "phase (release): profile_name = 'x' is for engage phases only"),
    (lambda: hold(1.0, note=None), "phase (hold): note = None must be a string"),
    (lambda: hold(1.0, note="\ud800"), "phase (hold): note = '\\ud800' is not valid Unicode"),
    (lambda: Schedule((hold(1.0), engage(1.0))), "schedule: phase 1 (hold): kind = 'hold' cannot open a schedule"),
    (
        lambda: Schedule([engage(1.0), release(0.5), coast(1.0), release(0.5)], source="mine"),
        "mine: phase 4 (release): kind = 'release' cannot follow phase 3 (coast)",
    ),
    (lambda: Schedule((coast(1.0),)), "schedule: no engage phase"),
    (lambda: Schedule(()), "schedule: no phases"),
    (lambda: Schedule((engage(1.0), "hold")), "schedule: phase 2 = 'hold' is a str, not a Phase"),
    (lambda: Schedule((engage(1.0),), fade="yes"), "schedule: fade = 'yes' must be true or false"),
    (lambda: Schedule(engage(1.0)), "schedule: phases = Phase("),
    (lambda: Schedule((engage(1.0),) * (sc.MAX_PHASES + 1)), f"schedule: {sc.MAX_PHASES + 1} phases; the limit is {sc.MAX_PHASES}"),
    (lambda: sc.schedule_from_dict([]), "schedule: a schedule must be a table"),
    # bounds before any work: a schedule of 3e8 s had run until killed
    (lambda: Schedule((engage(3600.0),) * 11), "schedule: the engage, hold and release phases last 39600 s in all; the limit is 36000 s"),
    (lambda: Schedule((engage(1.0),) + (coast(86400.0),) * 8), "schedule: the coasts last 691200 s in all; the limit is 604800 s"),
]


@pytest.mark.parametrize("build,match", BAD_PHASES, ids=[m for _, m in BAD_PHASES])
def test_bad_phase_in_python(build, match):
    with pytest.raises(cj.ParameterError, match=re.escape(match)) as info:
        build()
    assert "\n" not in str(info.value)


def test_phases_in_python():
    p = engage(1, "linear", speed_rpm=np.float32(6000.0))
    assert p.duration_s == 1.0 and type(p.duration_s) is float and p.speed_rpm == 6000.0 and type(p.speed_rpm) is float
    assert p.profile == cj.Linear() and p.profile_name == "linear"
    assert Phase("engage", 1.0, cj.Quartic()).profile_name == "quartic"  # a default strategy names itself
    assert Phase("engage", 1.0, cj.Sigmoid(rate_per_s=20.0)).profile_name == ""  # not the default: no name
    assert Phase("hold", 1.0, ramp_s="ignored").ramp_s == "ignored"  # ramp_s means nothing outside a release
    s = Schedule([engage(1.0), hold(1.0)], fade=np.True_)
    assert isinstance(s.phases, tuple) and s.fade is True and s.duration_s == 2.0


def test_what_a_file_cannot_hold():
    table = cj.Tabulated(np.array([0.0, 1.0]), np.array([0.0, 1e6]))
    for profile, name in [(table, ""), (cj.Sigmoid(rate_per_s=20.0), "sigmoid"), (cj.Sigmoid(rate_per_s=20.0), "")]:
        s = Schedule((Phase("engage", 1.0, profile, profile_name=name),), source="mine")
        with pytest.raises(cj.ParameterError, match=re.escape("mine: phase 1 (engage): profile = ")):
            sc.schedule_to_toml(s)
    # a profile named by its file is written as that path
    text = sc.schedule_to_toml(Schedule((Phase("engage", 1.0, table, profile_name="t.json"),)))
    assert 'profile = "t.json"' in text and "strategy" not in text
