"""Duty-cycle schedules: a sequence of clutch phases (engage, hold, release, coast), read
from a TOML file and validated before anything is simulated.

A schedule file has an optional top-level ``fade`` (true or false, default true: the
two-way μ(T) coupling during the cycle) and one ``[[phase]]`` table per phase, in order::

    fade = true
    [[phase]]
    kind = "engage"
    duration_s = 1.5
    strategy = "sigmoid"      # or: profile = "ramp.json" (a profile file, relative to this file's folder)
    speed_rpm = 6000          # optional: the governor set speed of this engagement [r/min]
    [[phase]]
    kind = "hold"             # the pressure stays on
    duration_s = 2.0
    [[phase]]
    kind = "release"          # the pressure falls to zero over ramp_s
    duration_s = 0.5
    ramp_s = 0.2
    [[phase]]
    kind = "coast"            # the clutch open, the discs cooling
    duration_s = 60.0

Every phase may carry a ``note`` (any string). Each problem is a one-line
:class:`~clutchjax.model.params.ParameterError` that names the file, the phase (numbered from 1),
its kind, the key, the value and the valid range; a problem of order (a hold after a
release, say) says why the order is wrong. This module only reads and checks: the cycle
itself is run elsewhere. :class:`Phase` and :class:`Schedule` check themselves when built,
so a schedule built in Python gets the same errors as one read from a file.
"""

from __future__ import annotations

import dataclasses
import math
import os
import re
from pathlib import Path

import numpy as np

from ..model import pressure
from ..io.files import data_file_format, file_message, read_data_file, load_profile
from ..model.params import Engine, ParameterError, check_scalar, short_repr

__all__ = [
    "KINDS",
    "MAX_PHASES",
    "MAX_POWERED_S",
    "MAX_COAST_S",
    "Phase",
    "Schedule",
    "engage",
    "hold",
    "release",
    "coast",
    "load_schedule",
    "schedule_from_dict",
    "example_schedule",
    "schedule_to_toml",
]

KINDS = ("engage", "hold", "release", "coast")

# the keys a [[phase]] table of each kind may hold
KEYS = {
    "engage": ("kind", "duration_s", "strategy", "profile", "speed_rpm", "note"),
    "hold": ("kind", "duration_s", "note"),
    "release": ("kind", "duration_s", "ramp_s", "note"),
    "coast": ("kind", "duration_s", "note"),
}

TOP_KEYS = ("phase", "fade")

MAX_PHASES = 10_000  # a day of one-minute cycles is about 6000 phases; more is a generated file gone wrong
MAX_POWERED_S = 36_000.0  # 10 h of engage, hold and release in one schedule: 3.6e8 driveline steps at 1e-4 s
MAX_COAST_S = 604_800.0  # a week of coasts in one schedule: 6e6 cool-down steps at the default 0.1 s

RAMP_S = 0.2  # default release ramp [s]: an actuator dumps its pressure in a few tenths of a second

# (upper bound [s], why): the powered phases are single runs, which last at most 3600 s
# (SimConfig's limit, pressure.T_MAX_S); a coast only cools, and after a day the discs are
# at ambient whatever the bound
_DURATION = {
    "engage": (pressure.T_MAX_S, "a run lasts at most 3600 s"),
    "hold": (pressure.T_MAX_S, "a run lasts at most 3600 s"),
    "release": (pressure.T_MAX_S, "a run lasts at most 3600 s"),
    "coast": (86400.0, "one day, long enough for the discs to cool to ambient"),
}

# the kinds after which the clutch is still pressed: what a hold keeps on and a release lets go
_PRESSED = ("engage", "hold")

_STRATEGIES = ", ".join(pressure.STRATEGIES)  # for messages

_SPEED = next(f.metadata for f in dataclasses.fields(Engine) if f.name == "speed_rpm")


def _strategy_name(profile) -> str:
    """The name of the paper strategy ``profile`` is, with its default coefficients ("" when
    it is none of them: a strategy with other coefficients is not what its name says)."""
    for name, cls in pressure.STRATEGIES.items():
        if type(profile) is cls and profile == cls():
            return name
    return ""


def _phase_fields(label: str, kind, duration_s, profile=None, profile_name="", speed_rpm=None, ramp_s=RAMP_S, note="") -> dict:
    """The fields of a :class:`Phase`, checked and normalised (floats, a profile object for a
    strategy name). ``label`` starts every message ("phase", or "<file>: phase 3"), followed
    by the kind in brackets."""
    if not isinstance(kind, str) or kind not in KINDS:
        raise ParameterError(f"{label}: kind = {short_repr(kind)} is not a phase kind; valid kinds: {', '.join(KINDS)}")
    label = f"{label} ({kind})"
    hi, why = _DURATION[kind]
    duration_s = check_scalar(f"{label}: duration_s", duration_s, 0.0, hi, "s", lo_open=True, why=why)
    if kind == "engage":
        if profile is None:
            raise ParameterError(f"{label}: profile is missing; an engage phase needs a profile (a strategy name, one of {_STRATEGIES}, or a profile object)")
        if isinstance(profile, str):
            if profile not in pressure.STRATEGIES:
                raise ParameterError(
                    f"{label}: profile = {short_repr(profile)} is not a strategy; choose one of {_STRATEGIES}, "
                    "or load a profile file with clutchjax.load_profile and give its path as profile_name"
                )
            profile_name = profile_name or profile
            profile = pressure.strategy(profile)
        else:
            try:
                profile = pressure.as_profile(profile)
            except ParameterError as e:
                raise ParameterError(f"{label}: profile = {short_repr(profile)}: {e}") from None
        if isinstance(profile_name, os.PathLike):
            profile_name = os.fspath(profile_name)
        if not isinstance(profile_name, str):
            raise ParameterError(f"{label}: profile_name = {short_repr(profile_name)} must be a string (the strategy name or the profile file's path)")
        # a default strategy names itself, so that tables and schedule_to_toml can show it
        profile_name = profile_name or _strategy_name(profile)
        if speed_rpm is not None:
            speed_rpm = check_scalar(f"{label}: speed_rpm", speed_rpm, _SPEED["lo"], _SPEED["hi"], _SPEED["unit"], lo_open=True, why=_SPEED["why"])
    else:
        given = {"profile": profile is not None, "profile_name": profile_name != "", "speed_rpm": speed_rpm is not None}
        for field, value in (("profile", profile), ("profile_name", profile_name), ("speed_rpm", speed_rpm)):
            if given[field]:
                raise ParameterError(f"{label}: {field} = {short_repr(value)} is for engage phases only; a {kind} phase has none")
    if kind == "release":
        ramp_s = check_scalar(f"{label}: ramp_s", ramp_s, 0.0, duration_s, "s", lo_open=True, why="the pressure falls to zero within the release's duration_s")
    if not isinstance(note, str):
        raise ParameterError(f"{label}: note = {short_repr(note)} must be a string")
    try:
        note.encode("utf-8")
    except UnicodeEncodeError:  # a lone surrogate: no file could hold it
        raise ParameterError(f"{label}: note = {short_repr(note)} is not valid Unicode text (it holds a lone surrogate)") from None
    return dict(kind=kind, duration_s=duration_s, profile=profile, profile_name=profile_name, speed_rpm=speed_rpm, ramp_s=ramp_s, note=note)


@dataclasses.dataclass(frozen=True)
class Phase:
    """One phase of a duty cycle.

    Attributes:
        kind: ``"engage"`` (the pressure applied along a profile, from the released state),
            ``"hold"`` (the pressure kept at its value), ``"release"`` (the pressure falls to
            zero over ``ramp_s``) or ``"coast"`` (the clutch open: the discs slow and cool).
        duration_s: length of the phase [s], in (0, 3600] (a run lasts at most 3600 s), a
            coast in (0, 86400] (one day).
        profile: engage only: the pressure profile (a :mod:`clutchjax.model.pressure` object; a
            strategy name is taken as :func:`~clutchjax.model.pressure.strategy` of it).
        profile_name: engage only: the strategy name or the profile file's path as given, for
            tables and :func:`schedule_to_toml` (a default strategy fills it in itself).
        speed_rpm: engage only: the engine (governor set) speed of this engagement [r/min],
            in Engine.speed_rpm's range (0, 12000]; None: the parameter set's.
        ramp_s: release only (ignored otherwise): time for the pressure to fall to zero [s],
            in (0, duration_s].
        note: any string, for the reader of the schedule.

    Every field is checked when the phase is built; a bad one is a
    :class:`~clutchjax.model.params.ParameterError` labelled ``phase (<kind>)``.
    """

    kind: str
    duration_s: float
    profile: object = None
    profile_name: str = ""
    speed_rpm: float | None = None
    ramp_s: float = RAMP_S
    note: str = ""

    def __post_init__(self):
        fields = _phase_fields("phase", **{f.name: getattr(self, f.name) for f in dataclasses.fields(self)})
        for name, value in fields.items():
            object.__setattr__(self, name, value)


def engage(duration_s, profile="sigmoid", speed_rpm=None, note="") -> Phase:
    """An engagement of ``duration_s`` [s] along ``profile`` (a strategy name or a profile
    object), at ``speed_rpm`` [r/min] (None: the parameter set's speed)."""
    return Phase("engage", duration_s, profile=profile, speed_rpm=speed_rpm, note=note)


def hold(duration_s, note="") -> Phase:
    """``duration_s`` [s] with the pressure kept on (after an engage or another hold)."""
    return Phase("hold", duration_s, note=note)


def release(duration_s=0.5, ramp_s=RAMP_S, note="") -> Phase:
    """A release of ``duration_s`` [s]: the pressure falls to zero over ``ramp_s`` [s]."""
    return Phase("release", duration_s, ramp_s=ramp_s, note=note)


def coast(duration_s, note="") -> Phase:
    """``duration_s`` [s] with the clutch open (the discs slow down and cool)."""
    return Phase("coast", duration_s, note=note)


@dataclasses.dataclass(frozen=True)
class Schedule:
    """A duty cycle: phases run in order, from one state to the next.

    Attributes:
        phases: the :class:`Phase` objects, in order (a list is taken as a tuple); at least
            one, at most :data:`MAX_PHASES`, at least one of them an engage.
        fade: the two-way μ(T) coupling (friction fades as the discs heat) during the cycle.
        source: where the schedule comes from (a file name), at the front of every message.

    Order rules, checked when the schedule is built: a hold or a release must come right
    after an engage or a hold (there must be pressure on to keep or to let go of), so
    neither may open the schedule nor follow a release or a coast; and a coast may not come
    right after an engage or a hold (the coast models an open clutch: a release in between
    lets the pressure go and the clutch break loose, with the heat of that slip).
    """

    phases: tuple
    fade: bool = True
    source: str = "schedule"

    def __post_init__(self):
        if not isinstance(self.source, str):
            raise ParameterError(f"schedule: source = {short_repr(self.source)} must be a string (a file name, for messages)")
        src = self.source
        phases = self.phases
        if isinstance(phases, list):
            phases = tuple(phases)
            object.__setattr__(self, "phases", phases)
        if not isinstance(phases, tuple):
            raise ParameterError(f"{src}: phases = {short_repr(phases)} must be a tuple of Phase objects")
        if not phases:
            raise ParameterError(f"{src}: no phases; a schedule needs at least one, with at least one engage")
        if len(phases) > MAX_PHASES:
            raise ParameterError(f"{src}: {len(phases)} phases; the limit is {MAX_PHASES}")
        for i, phase in enumerate(phases, 1):
            if not isinstance(phase, Phase):
                raise ParameterError(f"{src}: phase {i} = {short_repr(phase)} is a {type(phase).__name__}, not a Phase")
        # the driveline steps of every powered phase are run one by one: bound their total
        # before any work (a coast only cools, in a few large steps)
        powered = sum(float(p.duration_s) for p in phases if p.kind != "coast")
        if powered > MAX_POWERED_S:
            raise ParameterError(
                f"{src}: the engage, hold and release phases last {powered:.6g} s in all; the limit is {MAX_POWERED_S:g} s "
                f"(at the default 1e-4 s step, {MAX_POWERED_S / 1e-4:.3g} driveline steps, hours of running)"
            )
        coasting = sum(float(p.duration_s) for p in phases if p.kind == "coast")
        if coasting > MAX_COAST_S:
            raise ParameterError(
                f"{src}: the coasts last {coasting:.6g} s in all; the limit is {MAX_COAST_S:g} s (a week: "
                f"{MAX_COAST_S / 0.1:.3g} steps at the default 0.1 s coast step)"
            )
        if not isinstance(self.fade, (bool, np.bool_)):
            raise ParameterError(f"{src}: fade = {short_repr(self.fade)} must be true or false")
        object.__setattr__(self, "fade", bool(self.fade))
        if not any(p.kind == "engage" for p in phases):
            raise ParameterError(f"{src}: no engage phase (kinds: {', '.join(sorted({p.kind for p in phases}))}); a duty cycle needs at least one engagement")
        for i, phase in enumerate(phases, 1):
            if phase.kind == "coast" and i > 1 and phases[i - 2].kind in _PRESSED:
                before = phases[i - 2].kind
                raise ParameterError(
                    f"{src}: phase {i} (coast): kind = 'coast' cannot follow phase {i - 1} ({before}) directly; the clutch is still pressed there: "
                    "put a release (the pressure falling to zero over ramp_s) in between"
                )
            if phase.kind not in ("hold", "release"):
                continue
            what = "keeps the pressure on" if phase.kind == "hold" else "lets the pressure go"
            if i == 1:
                raise ParameterError(f"{src}: phase 1 ({phase.kind}): kind = {phase.kind!r} cannot open a schedule; a {phase.kind} {what}, and none is on yet")
            before = phases[i - 2].kind
            if before not in _PRESSED:
                raise ParameterError(
                    f"{src}: phase {i} ({phase.kind}): kind = {phase.kind!r} cannot follow phase {i - 1} ({before}); a {phase.kind} {what}, "
                    f"so it must come right after an engage or a hold (after a {before} the clutch is open)"
                )

    @property
    def engagements(self) -> tuple[int, ...]:
        """Indices (from 0) of the engage phases in :attr:`phases`."""
        return tuple(i for i, p in enumerate(self.phases) if p.kind == "engage")

    @property
    def duration_s(self) -> float:
        """Total length of the cycle [s]."""
        return math.fsum(p.duration_s for p in self.phases)


def _engage_profile(label: str, entry: dict, base_dir: Path | None, cache: dict):
    """(profile object, name as given) of an engage table: exactly one of ``strategy`` and
    ``profile`` (a profile file, relative to ``base_dir``; each file is read once)."""
    has_strategy, has_profile = "strategy" in entry, "profile" in entry
    if has_strategy and has_profile:
        raise ParameterError(
            f"{label}: both strategy = {short_repr(entry['strategy'])} and profile = {short_repr(entry['profile'])} are given; an engage phase takes exactly one of them"
        )
    if not (has_strategy or has_profile):
        raise ParameterError(
            f"{label}: neither strategy nor profile is given; an engage phase needs one: strategy = one of {_STRATEGIES}, "
            "or profile = a profile file (JSON, relative to the schedule's folder)"
        )
    if has_strategy:
        name = entry["strategy"]
        if not isinstance(name, str) or name not in pressure.STRATEGIES:
            raise ParameterError(f"{label}: strategy = {short_repr(name)} is not a strategy; choose one of {_STRATEGIES} (or give profile = a profile file)")
        return pressure.strategy(name), name
    given = entry["profile"]
    if not isinstance(given, str) or not given.strip():
        raise ParameterError(
            f"{label}: profile = {short_repr(given)} must be the path of a profile file (a non-empty string, relative to the schedule's folder)"
        )
    path = Path(base_dir) / given if base_dir is not None else Path(given)
    key = os.path.abspath(path)
    if key not in cache:
        try:
            cache[key] = load_profile(path)
        except ParameterError as e:
            raise ParameterError(f"{label}: profile = {short_repr(given)}: {e}") from None
    return cache[key], given


def schedule_from_dict(data: dict, source: str = "schedule", base_dir=None) -> Schedule:
    """The :class:`Schedule` a parsed schedule file describes (``{"fade": bool, "phase":
    [table, ...]}``, the form tomllib gives). Profile files are found relative to
    ``base_dir`` (None: the working folder). Every error names ``source``, the phase
    (numbered from 1), its kind and the key."""
    if not isinstance(data, dict):
        raise ParameterError(f"{source}: a schedule must be a table with [[phase]] entries, got {type(data).__name__}")
    for key in data:
        if key not in TOP_KEYS:
            raise ParameterError(
                f"{source}: unknown top-level key {key} = {short_repr(data[key])}; valid keys: {', '.join(TOP_KEYS)} (a phase's keys go under [[phase]])"
            )
    fade = data.get("fade", True)
    if not isinstance(fade, bool):
        raise ParameterError(f"{source}: fade = {short_repr(fade)} must be true or false")
    if "phase" not in data:
        raise ParameterError(f"{source}: no phases; a schedule needs at least one [[phase]] table, with at least one engage")
    tables = data["phase"]
    if isinstance(tables, dict):
        raise ParameterError(f"{source}: phase is a single table ([phase]); write each phase under its own [[phase]] header (an array of tables)")
    if not isinstance(tables, list):
        raise ParameterError(f"{source}: phase = {short_repr(tables)} must be an array of tables ([[phase]] headers)")
    # before any phase is built: the limit is what keeps a huge file from costing minutes
    if len(tables) > MAX_PHASES:
        raise ParameterError(f"{source}: {len(tables)} phases; the limit is {MAX_PHASES}")
    phases, cache = [], {}
    for i, entry in enumerate(tables, 1):
        label = f"{source}: phase {i}"
        if not isinstance(entry, dict):
            raise ParameterError(f"{label}: must be a table of keys (a [[phase]] header), not {short_repr(entry)}")
        if "kind" not in entry:
            raise ParameterError(f"{label}: kind is missing; every phase needs kind = one of {', '.join(KINDS)}")
        kind = entry["kind"]
        if not isinstance(kind, str) or kind not in KINDS:
            raise ParameterError(f"{label}: kind = {short_repr(kind)} is not a phase kind; valid kinds: {', '.join(KINDS)}")
        for key in entry:
            if key not in KEYS[kind]:
                others = [k for k in KINDS if key in KEYS[k]]
                hint = f" ({key} belongs to {' and '.join(others)} phases)" if others else ""
                raise ParameterError(f"{label} ({kind}): unknown key {key} = {short_repr(entry[key])}{hint}; valid keys here: {', '.join(KEYS[kind])}")
        if "duration_s" not in entry:
            hi, _ = _DURATION[kind]
            raise ParameterError(f"{label} ({kind}): duration_s is missing; every phase needs its length in s, in (0, {hi:g}]")
        extra = {}
        if kind == "engage":
            # the duration first, so that its error comes before a profile file is read
            check_scalar(f"{label} ({kind}): duration_s", entry["duration_s"], 0.0, _DURATION[kind][0], "s", lo_open=True, why=_DURATION[kind][1])
            extra["profile"], extra["profile_name"] = _engage_profile(f"{label} ({kind})", entry, base_dir, cache)
        extra.update((k, entry[k]) for k in ("speed_rpm", "ramp_s", "note") if k in entry)
        phases.append(Phase(**_phase_fields(label, kind, entry["duration_s"], **extra)))
    return Schedule(tuple(phases), fade=fade, source=source)


def load_schedule(path: str | os.PathLike) -> Schedule:
    """Read and validate a schedule file (TOML; see the module docstring for the format).
    Profile files named in it are found relative to its folder. Every error is one line
    that names the file. The file is read with the guards of parameter files (size,
    nesting, integer digits, duplicate keys)."""
    path = Path(path)
    data_file_format(path, "schedule file", ("toml",), "a schedule is a .toml file")
    # three levels: the file, the array of phases, a phase's table
    data = read_data_file(path, "schedule file", "toml", needs=3)
    try:
        return schedule_from_dict(data, source=str(path), base_dir=path.parent)
    except ParameterError as e:
        raise ParameterError(file_message(str(e), str(path))) from None


def example_schedule() -> Schedule:
    """Three conversions of the paper's case: each a sigmoid engagement of 1.5 s at
    6000 r/min, a 2 s hold, a 0.5 s release (0.2 s ramp) and a 60 s coast; fade on.
    ``schedule_to_toml(example_schedule())`` is the same schedule as a file."""
    cycle = (engage(1.5, "sigmoid", speed_rpm=6000.0), hold(2.0), release(0.5, ramp_s=0.2), coast(60.0))
    return Schedule(cycle * 3, fade=True, source="example schedule")


# characters a TOML basic string must escape: the quote, the backslash and the control characters
_TOML_ESCAPE = re.compile(r'["\\\x00-\x1f\x7f]')
_TOML_SHORT = {'"': '\\"', "\\": "\\\\", "\b": "\\b", "\t": "\\t", "\n": "\\n", "\f": "\\f", "\r": "\\r"}


def _toml_string(s: str) -> str:
    # not json.dumps: it writes a character beyond U+FFFF as a surrogate pair, which TOML refuses, and leaves DEL raw
    return '"' + _TOML_ESCAPE.sub(lambda m: _TOML_SHORT.get(m.group(), f"\\u{ord(m.group()):04x}"), s) + '"'


def _toml_float(x: float) -> str:
    return repr(float(x))  # the shortest text that reads back as the same float


def schedule_to_toml(schedule: Schedule) -> str:
    """The file form of ``schedule`` (what :func:`load_schedule` reads back as the same
    schedule). An engage phase's profile is written as ``strategy = <name>`` when it is a
    strategy with its default coefficients, otherwise as ``profile = <profile_name>``, the
    path as given (relative to the folder the file is read from); a profile with neither
    is an error: save it with :func:`~clutchjax.io.files.save_profile` and give its path as
    ``profile_name``."""
    if not isinstance(schedule, Schedule):
        raise ParameterError(f"schedule_to_toml needs a Schedule, got {type(schedule).__name__}")
    lines = ["# clutchjax duty-cycle schedule (read with clutchjax.studies.schedule.load_schedule)", f"fade = {'true' if schedule.fade else 'false'}"]
    for i, p in enumerate(schedule.phases, 1):
        lines += ["", "[[phase]]", f"kind = {_toml_string(p.kind)}", f"duration_s = {_toml_float(p.duration_s)}"]
        if p.kind == "engage":
            name = _strategy_name(p.profile)
            if name and p.profile_name in ("", name):
                lines.append(f"strategy = {_toml_string(name)}")
            elif p.profile_name and p.profile_name not in pressure.STRATEGIES:
                lines.append(f"profile = {_toml_string(p.profile_name)}")
            else:
                raise ParameterError(
                    f"{schedule.source}: phase {i} (engage): profile = {short_repr(p.profile)} (profile_name = {p.profile_name!r}) "
                    "cannot be written to a schedule file: a file names a strategy with its default coefficients or a profile file; "
                    "save the profile with clutchjax.save_profile and give its path as profile_name"
                )
            if p.speed_rpm is not None:
                lines.append(f"speed_rpm = {_toml_float(p.speed_rpm)}")
        if p.kind == "release":
            lines.append(f"ramp_s = {_toml_float(p.ramp_s)}")
        if p.note:
            lines.append(f"note = {_toml_string(p.note)}")
    return "\n".join(lines) + "\n"
