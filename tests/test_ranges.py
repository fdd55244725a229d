"""Every documented numeric range, tested at its bounds.

Each finite end of each range is probed three times: the bound itself (accepted when the end
is closed, refused when it is open), just inside and just outside. "Just" is relative 1e-9,
x·(1 ± 1e-9); at a bound of 0 a relative step is no step, so it is 1e-9 of the range's width
(hi − lo; 1 unit where the other end is infinite): the same resolution as at a non-zero bound,
and far above float64 round-off (1e-16) so that the probe really is on the side it claims. A
range infinite on one side is probed on its finite side only. A count (a whole number) is
also probed with the next whole number inside and outside, and its "just inside" value is
refused, since it is not a whole number.

A refusal must be the library's error type (:class:`~clutchjax.model.params.ParameterError`; the
command line's parser raises :class:`~clutchjax.cli.UsageError`), on one line, naming the
field and the value and, where the message states one, the valid range.

The fields are introspected where the library exposes them (``parameter_ranges()``, the
profile strategies' ``PROFILE_RANGES``), so a new field is covered automatically; the bounds probed
are the documented ones (the README's parameter table, the strategies' docstrings), read apart
from the code, so that a bound changed in the code alone (widened, or an end flipped open) is
caught by the probes, and a test compares the two. The other ranges are listed here, and a
coverage test fails when a class or the command line grows a numeric field or option that no
list holds. Cross-field rules are set out of the way by companion values (``COMPANIONS`` and
the companion settings of the lists below: only the field under test decides) and tested at
their own boundaries.
Validation only: nothing is simulated.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import math
import re
import tempfile
from collections.abc import Callable
from pathlib import Path
from unittest import mock

import numpy as np
import pytest

import clutchjax as cj
import clutchjax.studies.profile_optimization as po
from clutchjax import cli
from clutchjax.cli import calibrate as cli_calibrate
from clutchjax.cli import optimize as cli_optimize
from clutchjax.model import pressure
from clutchjax.sim import limits
from clutchjax.studies import robust
from clutchjax.model.params import SUBSYSTEMS

REL = 1e-9

DEFAULT = cj.default_params()
PARAM_RANGES = cj.parameter_ranges()
README = Path(__file__).resolve().parents[1] / "README.md"

_INTERVAL = r"([\[(])([^,|\])]+), ([^,|\])]+)([\])])"  # "(0, 12000]", "[-100, 2000]", "[1e-06, 0.01]"


def _parse_interval(match) -> dict:
    lo_b, lo, hi, hi_b = match
    return dict(lo=float(lo), hi=float(hi), lo_open=lo_b == "(", hi_open=hi_b == ")")


def _documented_parameter_ranges() -> dict:
    """The valid range of every numeric parameter as the README's parameter table states it
    (``{"subsystem.field": {lo, hi, lo_open, hi_open, unit}}``): what the user is told, kept
    apart from the code's metadata so that a bound changed in the code alone is caught."""
    out = {}
    for m in re.finditer(rf"^\| `(\w+\.\w+)` \| [^|]* \| ([^|]*) \| {_INTERVAL} \|", README.read_text(encoding="utf-8"), re.M):
        key, unit, *interval = m.groups()
        out[key] = {**_parse_interval(interval), "unit": unit}
    return out


DOCUMENTED = _documented_parameter_ranges()


@dataclasses.dataclass(frozen=True)
class Range:
    """One documented range and how to try a value in it.

    ``build(value, end)`` constructs or validates with ``value`` in the field (``end`` is
    "lo" or "hi": which end is being probed, for companion values that depend on it) and
    raises ``error`` to refuse it. ``shows``: the range as the refusal states it (None: the
    message states none). ``strict``: the message reads ``label = value``; otherwise it names
    both somewhere (the command line's messages)."""

    label: str
    lo: float
    hi: float
    lo_open: bool
    hi_open: bool
    build: Callable
    whole: bool = False
    shows: str | None = None
    error: type | tuple = cj.ParameterError
    strict: bool = True
    context: str = ""  # where the field is, when the label alone is ambiguous (an option of several commands)

    def __str__(self):
        return f"{self.label} ({self.context})" if self.context else self.label


def _unit_text(unit: str) -> str:
    """What a message shows after the range: " N·m", and nothing for a dimensionless "-"."""
    return "" if unit == "-" else f" {unit}"


def _interval(lo, hi, lo_open, hi_open) -> str:
    return f"{'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}"


def probes(r: Range):
    """``(end, what, value, accepted)`` for every probe of ``r`` (finite ends only)."""
    width = r.hi - r.lo if math.isfinite(r.lo) and math.isfinite(r.hi) else 1.0
    out = []
    for end, bound, is_open, inward in (("lo", r.lo, r.lo_open, 1.0), ("hi", r.hi, r.hi_open, -1.0)):
        if not math.isfinite(bound):
            continue
        step = REL * (abs(bound) if bound != 0 else width)
        inside, outside = bound + inward * step, bound - inward * step
        assert inside != bound != outside
        if r.whole:
            out += [
                (end, "the bound", int(bound), not is_open),
                (end, "the next whole number inside", int(bound + inward), True),
                (end, "the next whole number outside", int(bound - inward), False),
                (end, "just inside (not a whole number)", inside, False),
            ]
        else:
            out += [(end, "the bound", bound, not is_open), (end, "just inside", inside, True)]
        out.append((end, "just outside", outside, False))
    return out


def _texts(value) -> set:
    """The ways a message may show ``value``: ``%g`` (the library's usual), repr, quoted."""
    out = {repr(value), str(value)}
    if isinstance(value, (int, float)):
        out |= {f"{value:g}", repr(float(value))}
    return out | {f"'{t}'" for t in out}


def _message_problems(r: Range, value, msg: str) -> list:
    problems = []
    texts = _texts(value)
    if r.strict:
        if not any(f"{r.label} = {t}" in msg for t in texts):
            problems.append(f"the message does not read '{r.label} = {value!r}'")
    elif r.label not in msg or not any(t in msg for t in texts):
        problems.append(f"the message does not name {r.label} and {value!r}")
    if r.shows is not None and r.shows not in msg:
        problems.append(f"the message does not state the valid range {r.shows!r}")
    if "\n" in msg:
        problems.append("the message is not one line")
    return problems


def check_range(r: Range):
    """Every probe of ``r`` accepted or refused as documented; all failures reported at once."""
    problems = []
    for end, what, value, accepted in probes(r):
        where = f"{r.label} at {what} of the {end} end ({value!r})"
        try:
            r.build(value, end)
        except r.error as e:
            if accepted:
                problems.append(f"{where}: refused: {e}")
            else:
                problems += [f"{where}: {p}: {e}" for p in _message_problems(r, value, str(e))]
        else:
            if not accepted:
                problems.append(f"{where}: accepted")
    assert not problems, "\n".join(problems)


def _with(params, values: dict):
    """``params`` with ``{"subsystem.field": value}`` replaced."""
    for key, value in values.items():
        sub, field = key.split(".")
        params = dataclasses.replace(params, **{sub: dataclasses.replace(getattr(params, sub), **{field: value})})
    return params


# -- 1. Params: every numeric field (from parameter_ranges()), at its documented bounds (the README).

# The cross-field rules of validate() that a radius at a bound of its range would break, with
# the other radius at its default: r2 > r1 (r1 near 0.5 m > r2 = 0.1 m) and H_f ≤ 10·(r2 − r1)
# (r2 near 0.02 m leaves a ring narrower than the 17 mm disc / 10). Probing r1, r2 is set to
# the top of its range (0.6 m); probing r2, r1 to the bottom of its range (0.01 m): the ring is
# then at least 0.01 m wide, 10 × that ≥ 0.1 m > the default 17 mm thickness, and the probed
# radius alone decides. No other field takes part in a cross-field rule (the fade tables keep
# their length of 4 and their order; see _table_value).
COMPANIONS = {
    "clutch.radius_inner_m": {"clutch.radius_outer_m": DOCUMENTED["clutch.radius_outer_m"]["hi"]},
    "clutch.radius_outer_m": {"clutch.radius_inner_m": DOCUMENTED["clutch.radius_inner_m"]["lo"]},
}


def _table_value(key, value, end):
    """The default table of ``key`` with ``value`` as its first entry (probing the lower end)
    or its last (the upper end): the temperatures stay strictly increasing, and the lengths of
    the two tables keep matching."""
    sub, field = key.split(".")
    table = list(getattr(getattr(DEFAULT, sub), field))
    table[0 if end == "lo" else -1] = value
    return tuple(table)


def _param_build(key):
    kind = PARAM_RANGES[key]["kind"]

    def build(value, end):
        if kind == "table":
            value = _table_value(key, value, end)
        cj.validate(_with(DEFAULT, {key: value, **COMPANIONS.get(key, {})}))

    return build


def _param_range(key):
    """The documented range of ``key``, probed on the code (the field list and the whole-number
    flag come from parameter_ranges(), the bounds from the README)."""
    d = DOCUMENTED[key]
    shows = _interval(d["lo"], d["hi"], d["lo_open"], d["hi_open"]) + _unit_text(d["unit"])
    return Range(key, d["lo"], d["hi"], d["lo_open"], d["hi_open"], _param_build(key), whole=PARAM_RANGES[key]["whole"], shows=shows)


NUMERIC_PARAMETERS = [key for key, m in PARAM_RANGES.items() if m["kind"] in ("scalar", "table")]
PARAMS = [_param_range(key) for key in NUMERIC_PARAMETERS if key in DOCUMENTED]


def test_the_introspected_parameter_ranges_cover_every_numeric_field():
    numeric = {f"{n}.{f.name}" for n, cls in SUBSYSTEMS.items() for f in dataclasses.fields(cls) if not f.metadata.get("static")}
    assert set(NUMERIC_PARAMETERS) == numeric
    kinds = [PARAM_RANGES[key]["kind"] for key in NUMERIC_PARAMETERS]
    assert (kinds.count("scalar"), kinds.count("table")) == (42, 2)  # the known count: a new field raises it
    assert set(DOCUMENTED) == numeric, "the README's parameter table must state the range of every numeric field (and of nothing else)"
    assert [r.label for r in PARAMS] == NUMERIC_PARAMETERS
    assert [r.label for r in PARAMS if r.whole] == ["clutch.n_pairs"]
    assert all(math.isfinite(r.lo) and math.isfinite(r.hi) for r in PARAMS)  # every end is probed
    assert set(COMPANIONS) <= numeric


@pytest.mark.parametrize("key", NUMERIC_PARAMETERS)
def test_the_code_states_the_documented_parameter_ranges(key):
    code = {k: PARAM_RANGES[key][k] for k in ("lo", "hi", "lo_open", "hi_open", "unit")}
    assert code == DOCUMENTED[key]


@pytest.mark.parametrize("rng", PARAMS, ids=str)
def test_parameter_ranges_at_their_bounds(rng):
    check_range(rng)


# Cross-field rules of validate(), each at its own boundary.


def test_radii_ordering_rule_at_its_boundary():
    r1 = 0.06
    for r2 in (r1, r1 * (1 - REL)):
        with pytest.raises(cj.ParameterError, match=f"clutch.radius_outer_m = {r2:g} must be greater than clutch.radius_inner_m = {r1:g}"):
            cj.validate(_with(DEFAULT, {"clutch.radius_inner_m": r1, "clutch.radius_outer_m": r2}))
    # just above r2 = r1 the ordering rule passes; the set is still refused, by the thickness
    # rule: a disc of at least 1 mm (the bottom of thickness_m) needs r2 − r1 ≥ 0.1 mm, so no
    # valid set has r2 within 0.1 mm of r1 (the ordering rule is the first of the two to speak)
    with pytest.raises(cj.ParameterError) as err:
        cj.validate(_with(DEFAULT, {"clutch.radius_inner_m": r1, "clutch.radius_outer_m": r1 * (1 + REL), "thermal.thickness_m": 0.001}))
    assert "is more than 10 × the friction ring width" in str(err.value) and "must be greater" not in str(err.value)


def test_disc_thickness_rule_at_its_boundary():
    r1, r2 = 0.05, 0.053
    limit = (r2 - r1) * 10  # as validate computes it: about 0.03 m, inside thickness_m's own range
    ring = {"clutch.radius_inner_m": r1, "clutch.radius_outer_m": r2}
    for h in (limit, limit * (1 - REL)):
        cj.validate(_with(DEFAULT, {**ring, "thermal.thickness_m": h}))
    h = limit * (1 + REL)
    with pytest.raises(cj.ParameterError, match=f"thermal.thickness_m = {h:g} is more than 10 × the friction ring width r2 − r1; not a disc"):
        cj.validate(_with(DEFAULT, {**ring, "thermal.thickness_m": h}))


def test_fade_table_rules_at_their_boundaries():
    def validate(**tables):
        return cj.validate(_with(DEFAULT, {f"thermal.{k}": v for k, v in tables.items()}))

    # strictly increasing temperatures: a repeated one is refused, one just above its neighbour accepted
    validate(fade_temperatures_C=(0.0, 250.0, 250.0 * (1 + REL), 400.0))
    for t in (250.0, 250.0 * (1 - REL)):
        with pytest.raises(
            cj.ParameterError, match=r"thermal.fade_temperatures_C = \[0.0, 250.0, .*\] must be strictly increasing; valid range \(-100, 2000\]"
        ):
            validate(fade_temperatures_C=(0.0, 250.0, t, 400.0))
    # at least 2 values, in both tables
    validate(fade_temperatures_C=(0.0, 300.0), fade_factors=(1.0, 0.8))
    for field, short in (("fade_temperatures_C", (0.0,)), ("fade_factors", (1.0,))):
        with pytest.raises(cj.ParameterError, match=rf"thermal.{field} must list at least 2 values, got \({short[0]},\)"):
            validate(**{field: short})
    # the two tables have the same length
    with pytest.raises(cj.ParameterError, match="thermal.fade_factors has 3 values but thermal.fade_temperatures_C has 4; they must match"):
        validate(fade_factors=(1.0, 0.9, 0.8))
    with pytest.raises(cj.ParameterError, match="thermal.fade_factors has 5 values but thermal.fade_temperatures_C has 4; they must match"):
        validate(fade_factors=(1.0, 0.9, 0.8, 0.7, 0.6))


# -- 2. SimConfig (its ranges are not introspectable: listed here, and the coverage test
# below fails when SimConfig grows a numeric field that this list lacks).


def _config_build(name, companions=None):
    """SimConfig with ``name`` = value; ``companions[end]``: other fields set so that its
    cross-field rules (t_end_s ≥ dt_s, save_dt_s ≥ dt_s, jerk_filter_s ≥ 2·dt_s,
    t_end_s/dt_s ≤ 5e7) hold at every probe of that end."""
    companions = companions or {}

    def build(value, end):
        cj.SimConfig(**{**companions.get(end, {}), name: value})

    return build


def _config(name, lo, hi, unit, companions=None, *, lo_open=True, shows=True):
    text = _interval(lo, hi, lo_open, False) + _unit_text(unit) if shows else None
    return Range(f"config.{name}", lo, hi, lo_open, False, _config_build(name, companions), shows=text)


CONFIG = [
    # dt_s just above 0 (1e-10 s): the other times 1e-7 s (1000 steps); at 0.1 s: a 1 s save
    # interval and a 1 s jerk filter (≥ 2·dt_s)
    _config("dt_s", 0.0, 0.1, "s", {"lo": dict(t_end_s=1e-7, save_dt_s=1e-7, jerk_filter_s=1e-7), "hi": dict(save_dt_s=1.0, jerk_filter_s=1.0)}),
    _config("t_end_s", 0.0, 3600.0, "s", {"lo": dict(dt_s=1e-9)}),  # t_end_s of 3.6e-6 s needs a step below it
    _config("save_dt_s", 0.0, 3600.0, "s", {"lo": dict(dt_s=1e-9, t_end_s=1e-3)}),
    _config("lockup_smoothing", 0.0, 0.5, "-"),
    _config("jerk_filter_s", 0.0, 1.0, "s", {"lo": dict(dt_s=1e-10, t_end_s=1e-3)}),  # ≥ 2·dt_s
    _config("response_speed_fraction", 0.0, 1.0, "-"),
    _config("thermal_dt_s", 0.0, 1.0, "s"),
    _config("peak_sharpness_per_K", 0.0, 1e6, "1/K"),
    _config("jerk_sharpness_s3_rad", 0.0, 1e3, "s³/rad"),
    # documented [0, 1] (the class docstring); the check enforces (-1e-12, 1] and says so
    _config("axial_line_r_fraction", 0.0, 1.0, "-", lo_open=False, shows=False),
    _config("radial_line_z_fraction", 0.0, 1.0, "-", lo_open=False, shows=False),
    Range("config.n_radial", 3, 20001, False, False, _config_build("n_radial"), whole=True, shows="must be an integer in [3, 20001]"),
    Range("config.n_axial", 3, 20001, False, False, _config_build("n_axial"), whole=True, shows="must be an integer in [3, 20001]"),
    # at most n_radial: probed on the largest grid, so that the range is the whole number range
    Range(
        "config.thermal_modes",
        1,
        20001,
        False,
        False,
        _config_build("thermal_modes", {"lo": dict(n_radial=20001), "hi": dict(n_radial=20001)}),
        whole=True,
        shows="must be None or an integer in [1, 20001]",
    ),
    Range(
        "config.snapshot_times_s",
        0.0,
        math.inf,
        False,
        False,
        lambda v, end: cj.SimConfig(snapshot_times_s=(0.1, v)),
        shows="must be a tuple of times >= 0 s",
        strict=False,
    ),
]


def test_the_config_ranges_cover_every_numeric_field():
    numeric = {f.name for f in dataclasses.fields(cj.SimConfig)} - {"thermal", "thermal_solver"}  # a flag, a choice
    assert {r.label.removeprefix("config.") for r in CONFIG} == numeric
    # and they are the ones SimConfig's docstring states ("Valid ranges: dt_s (0, 0.1] s; ...")
    doc = " ".join(cj.SimConfig.__doc__.split())
    doc = doc[doc.index("Valid ranges:") : doc.index("Attributes:")]
    for r in CONFIG:
        if math.isfinite(r.hi):
            name = "line fractions" if "_line_" in r.label else r.label.removeprefix("config.")
            stated = re.search(rf"\b{name}\b[^;]*?{_INTERVAL}", doc)
            assert stated and _parse_interval(stated.groups()) == dict(lo=r.lo, hi=r.hi, lo_open=r.lo_open, hi_open=r.hi_open), r.label


@pytest.mark.parametrize("rng", CONFIG, ids=str)
def test_config_ranges_at_their_bounds(rng):
    check_range(rng)


def test_config_cross_field_rules_at_their_boundaries():
    dt = 1e-4
    for name, floor, text in (("t_end_s", dt, "config.dt_s"), ("save_dt_s", dt, "config.dt_s"), ("jerk_filter_s", 2 * dt, "2·dt_s")):
        for value in (floor, floor * (1 + REL)):
            cj.SimConfig(dt_s=dt, **{name: value})
        value = floor * (1 - REL)
        with pytest.raises(cj.ParameterError, match=f"config.{name} = {value:g} must be at least {text}"):
            cj.SimConfig(dt_s=dt, **{name: value})
    # at most 5e7 steps: t_end_s/dt_s = 5e7 exactly (a power-of-two step) is accepted, a step 1e-9 shorter refused
    dt = 2.0**-30
    t_end = 5e7 * dt
    assert t_end / dt == 5e7
    for step in (dt, dt * (1 + REL)):
        cj.SimConfig(dt_s=step, t_end_s=t_end)
    step = dt * (1 - REL)
    with pytest.raises(cj.ParameterError, match=f"config.dt_s = {step:g} s makes t_end_s/dt_s = .* steps, more than the 5e7 allowed"):
        cj.SimConfig(dt_s=step, t_end_s=t_end)


# -- 3. Profiles: the paper's strategies from pressure.PROFILE_RANGES, the other constructors listed.


def _strategy_build(cls, field):
    return lambda value, end: cls(**{field: value})


def _documented_strategy_ranges() -> dict:
    """``{"Class.field": range}`` as each strategy's docstring states it ("field: ... [unit], in (0, 1e11]")."""
    out = {}
    for name in pressure.PROFILE_RANGES:
        for field, unit, *interval in re.findall(rf"^\s+(\w+): [^\n]*\[([^\]]+)\], in {_INTERVAL}", getattr(cj, name).__doc__, re.M):
            out[f"{name}.{field}"] = {**_parse_interval(interval), "unit": unit}
    return out


DOCUMENTED_STRATEGIES = _documented_strategy_ranges()
STRATEGY_RANGES = [
    Range(
        key,
        d["lo"],
        d["hi"],
        d["lo_open"],
        d["hi_open"],
        _strategy_build(getattr(cj, key.split(".")[0]), key.split(".")[1]),
        shows=_interval(d["lo"], d["hi"], d["lo_open"], d["hi_open"]) + _unit_text(d["unit"]),
    )
    for key, d in DOCUMENTED_STRATEGIES.items()
]


def test_the_strategies_state_the_documented_ranges():
    code = {
        f"{name}.{field}": dict(lo=s["lo"], hi=s["hi"], lo_open=s.get("lo_open", False), hi_open=False, unit=s["unit"])
        for name, fields in pressure.PROFILE_RANGES.items()
        for field, s in fields.items()
    }
    assert DOCUMENTED_STRATEGIES == code


_QUARTER = np.full(4, 0.25)
OTHER_PROFILE_RANGES = [
    Range("Shifted.offset_s", 0.0, pressure.T_MAX_S, False, False, lambda v, end: cj.Shifted("sigmoid", v), shows="[0, 3600] s"),
    Range("Monotone.t_span_s", 0.0, pressure.T_MAX_S, True, False, lambda v, end: cj.Monotone(_QUARTER, v), shows="(0, 3600] s"),
    Range("Bernstein.t_span_s", 0.0, pressure.T_MAX_S, True, False, lambda v, end: cj.Bernstein(_QUARTER, v), shows="(0, 3600] s"),
    Range("Monotone.rate_limit_Pa_s", 0.0, 1e11, True, False, lambda v, end: cj.Monotone(_QUARTER, 1.5, rate_limit_Pa_s=v), shows="(0, 1e+11] Pa/s"),
    # the knots: the probed one first (lower end) or last (upper end), the others keep the order
    Range(
        "Tabulated.times_s",
        -pressure.T_MAX_S,
        pressure.T_MAX_S,
        False,
        False,
        lambda v, end: cj.Tabulated([v, 0.0, 1.0] if end == "lo" else [0.0, 1.0, v], [0.0, 5e5, 1e6]),
        shows="[-3600, 3600] s",
        strict=False,  # "Tabulated.times_s[0] = ..."
    ),
    Range(
        "Tabulated.pressures_Pa",
        -1e9,
        1e9,
        False,
        False,
        lambda v, end: cj.Tabulated([0.0, 1.0], [v, 0.0]),
        shows="[-1e+09, 1e+09] Pa",
        strict=False,
    ),
]

# numeric profile fields without a range: values clipped to the box bounds() (finite numbers)
UNRANGED_PROFILE_FIELDS = {"Monotone.increments", "Bernstein.coefficients", "Shifted.profile", "FunctionProfile.fn"}


def test_the_profile_ranges_cover_every_profile_field():
    classes = [getattr(pressure, n) for n in pressure.__all__ if isinstance(getattr(pressure, n), type)]
    fields = {f"{c.__name__}.{f.name}" for c in classes for f in dataclasses.fields(c)}
    covered = {r.label for r in STRATEGY_RANGES + OTHER_PROFILE_RANGES}
    assert covered | UNRANGED_PROFILE_FIELDS == fields and not covered & UNRANGED_PROFILE_FIELDS
    assert len(STRATEGY_RANGES) == 5


@pytest.mark.parametrize("rng", STRATEGY_RANGES + OTHER_PROFILE_RANGES, ids=str)
def test_profile_ranges_at_their_bounds(rng):
    check_range(rng)


# -- 4. Cycle configuration and schedule phases.

CYCLE = [
    # coast_substep_s ≤ coast_dt_s: probing coast_dt_s just above 0 (1e-8 s), the substep is 1e-8 s
    Range(
        "CycleConfig.coast_dt_s",
        0.0,
        10.0,
        True,
        False,
        lambda v, end: cj.CycleConfig(coast_dt_s=v, **({"coast_substep_s": 1e-8} if end == "lo" else {})),
        shows="(0, 10] s",
    ),
    # cross-field bounds: (0, coast_dt_s] and [coast_dt_s, 3600], coast_dt_s = 0.1 s (the default)
    Range("CycleConfig.coast_substep_s", 0.0, 0.1, True, False, lambda v, end: cj.CycleConfig(coast_substep_s=v), shows="(0, 0.1] s"),
    Range("CycleConfig.coast_save_dt_s", 0.1, 3600.0, False, False, lambda v, end: cj.CycleConfig(coast_save_dt_s=v), shows="[0.1, 3600] s"),
]

_SPEED = DOCUMENTED["engine.speed_rpm"]
PHASES = [
    Range("phase (engage): duration_s", 0.0, 3600.0, True, False, lambda v, end: cj.engage(v), shows="(0, 3600] s"),
    Range("phase (hold): duration_s", 0.0, 3600.0, True, False, lambda v, end: cj.hold(v), shows="(0, 3600] s"),
    # ramp_s ≤ duration_s: probing the duration just above 0 (3.6e-6 s), the ramp is 3.6e-6 s
    Range(
        "phase (release): duration_s",
        0.0,
        3600.0,
        True,
        False,
        lambda v, end: cj.release(v, **({"ramp_s": 3.6e-6} if end == "lo" else {})),
        shows="(0, 3600] s",
    ),
    Range("phase (coast): duration_s", 0.0, 86400.0, True, False, lambda v, end: cj.coast(v), shows="(0, 86400] s"),
    Range(
        "phase (engage): speed_rpm",
        _SPEED["lo"],
        _SPEED["hi"],
        _SPEED["lo_open"],
        _SPEED["hi_open"],
        lambda v, end: cj.engage(1.0, speed_rpm=v),
        shows=f"{_interval(_SPEED['lo'], _SPEED['hi'], _SPEED['lo_open'], _SPEED['hi_open'])} r/min",
    ),
    Range("phase (release): ramp_s", 0.0, 0.5, True, False, lambda v, end: cj.release(0.5, ramp_s=v), shows="(0, 0.5] s"),  # (0, duration_s]
]


def test_the_cycle_ranges_cover_every_numeric_field():
    assert {r.label.removeprefix("CycleConfig.") for r in CYCLE} == {f.name for f in dataclasses.fields(cj.CycleConfig)} - {"sim"}
    from clutchjax.studies.schedule import KINDS, Phase

    assert {r.label for r in PHASES if r.label.endswith("duration_s")} == {f"phase ({k}): duration_s" for k in KINDS}
    numeric = {"duration_s", "speed_rpm", "ramp_s"}
    assert numeric == {f.name for f in dataclasses.fields(Phase)} - {"kind", "profile", "profile_name", "note"}


@pytest.mark.parametrize("rng", CYCLE + PHASES, ids=str)
def test_cycle_and_phase_ranges_at_their_bounds(rng):
    check_range(rng)


def test_check_step_range_at_its_bounds(params):
    """check_step's dt_s in (0, 0.1] s: at and inside the bound it is not refused *for its
    range* (0.1 s is refused, rightly, for the default shafts: another rule)."""
    r = Range("dt_s", 0.0, 0.1, True, False, lambda v, end: cj.check_step(params, v), shows="(0, 0.1] s")
    for end, what, value, accepted in probes(r):
        try:
            cj.check_step(params, value)
        except cj.ParameterError as e:
            range_refusal = f"dt_s = {value:g} is outside the valid range" in str(e)
            assert range_refusal != accepted, f"{what} {end} {value!r}: {e}"
            if range_refusal:
                assert not _message_problems(r, value, str(e))
        else:
            assert accepted, f"{what} {end} {value!r}: accepted"


# -- 5. The command line's own ranges (the options that reuse a library range are tested there).


@functools.lru_cache(maxsize=1)
def _parser():
    return cli.build_parser()


def _text(value) -> str:
    return str(int(value)) if float(value).is_integer() else repr(float(value))


def _option(command, option, *extra):
    """Parse ``command --option=<value> extra...`` (the '=' form: argparse would take '-1e-09' for an option)."""
    return lambda value, end: _parser().parse_args([command, f"{option}={_text(value)}", *extra])


def _simulate_speed(value, end):
    cli.simulate_inputs(_parser().parse_args(["simulate", f"--speed-rpm={_text(value)}", "--no-thermal"]))


class _Reached(Exception):
    """The calibration was about to start: the options were accepted."""


def _calibrate(option):
    def build(value, end):
        args = _parser().parse_args(["calibrate", f"{option}={_text(value)}", "--out", str(Path(tempfile.gettempdir()) / "clutchjax-ranges-never-written")])
        with mock.patch("clutchjax.studies.calibration.calibrate", side_effect=_Reached):
            try:
                cli_calibrate.run(args)
            except _Reached:
                return

    return build


def _settings(field):  # named as the command line names them
    return lambda value, end: po.validate_settings(dataclasses.replace(po.Settings(), **{field: value}), names=cli_optimize.SETTING_OPTIONS)


def _robust(field):
    return lambda value, end: robust.validate_robust_settings(dataclasses.replace(robust.RobustSettings(), **{field: value}), names=cli_optimize.ROBUST_OPTIONS)


_MAX_RPM = _SPEED["hi"]
CLI = [
    Range(
        "--dt", limits.MIN_STEP_S, limits.MAX_STEP_S, False, False, _option("simulate", "--dt"), shows="[1e-08, 0.0005] s", error=cli.UsageError, strict=False
    ),
    # (0, 12000] r/min: "> 0" is the parser's, the upper end is checked once the set is loaded
    Range("--speed-rpm", 0.0, _MAX_RPM, True, False, _simulate_speed, error=(cli.UsageError, cj.ParameterError), strict=False, context="simulate"),
    Range(
        "--speed-rpm",
        0.0,
        _MAX_RPM,
        True,
        False,
        lambda v, end: cli.speed_range(f"{_text(v)}:{_text(v)}:1"),
        shows=f"(0, {_MAX_RPM:g}] r/min",
        strict=False,
        context="sweep",
    ),
    # the parser's "> 0" of the options whose upper end is a library range (SimConfig, CycleConfig)
    Range("--t-end", 0.0, math.inf, True, False, _option("simulate", "--t-end"), shows="must be a finite number > 0", error=cli.UsageError, strict=False),
    Range(
        "--thermal-dt", 0.0, math.inf, True, False, _option("simulate", "--thermal-dt"), shows="must be a finite number > 0", error=cli.UsageError, strict=False
    ),
    Range("--coast-dt", 0.0, math.inf, True, False, _option("cycle", "--coast-dt"), shows="must be a finite number > 0", error=cli.UsageError, strict=False),
    Range("--chunk", 1, math.inf, False, False, _option("sweep", "--chunk", "--speed-rpm", "1000:2000:500"), whole=True, error=cli.UsageError, strict=False),
    Range("--spread", 0.0, 0.5, True, False, _option("sensitivity", "--spread"), shows="(0, 0.5]", error=cli.UsageError, strict=False),
    Range("--samples", 8, math.inf, False, False, _option("sensitivity", "--samples"), whole=True, error=cli.UsageError, strict=False),
    Range(
        "--samples",
        2,
        math.inf,
        False,
        False,
        _option("sweep", "--samples", "--speed-rpm", "1:2:1"),
        whole=True,
        error=cli.UsageError,
        strict=False,
        context="sweep",
    ),
    Range("--seed", 0, math.inf, False, False, _option("sweep", "--seed", "--speed-rpm", "1000:2000:500"), whole=True, error=cli.UsageError, strict=False),
    Range("--lm", 0, math.inf, False, False, _option("calibrate", "--lm"), whole=True, error=cli.UsageError, strict=False),
    # clutchjax design's sizes
    Range("--rounds", 1, 10, False, False, _option("design", "--rounds", "--requirements", "r.toml"), whole=True, shows="[1, 10]", error=cli.UsageError, strict=False),
    Range("--front", 0, 5, False, False, _option("design", "--front", "--requirements", "r.toml"), whole=True, shows="[0, 5]", error=cli.UsageError, strict=False),
    Range("--steps", 0, 10000, False, False, _option("design", "--steps", "--requirements", "r.toml"), whole=True, shows="[0, 10000]", error=cli.UsageError, strict=False, context="design"),
    Range("--samples", 2, 4096, False, False, _option("design", "--samples", "--requirements", "r.toml"), whole=True, shows="[2, 4096]", error=cli.UsageError, strict=False, context="design"),
    # several processes (clutchjax/cli/processes.py): the id's bound by the count is tests/test_processes.py's
    Range("--num-processes", 1, 65536, False, False, _option("sweep", "--num-processes", "--speed-rpm", "1000:2000:500"), whole=True, shows="[1, 65536]", error=cli.UsageError, strict=False),
    Range("--process-id", 0, 65535, False, False, _option("sweep", "--process-id", "--speed-rpm", "1000:2000:500"), whole=True, shows="[0, 65535]", error=cli.UsageError, strict=False),
    Range(
        "--steps", 1, math.inf, False, False, _calibrate("--steps"), whole=True, error=(cli.UsageError, cj.ParameterError), strict=False, context="calibrate"
    ),
    Range(
        "--lr",
        0.0,
        10.0,
        True,
        True,
        _calibrate("--lr"),
        shows="must be in (0, 10)",
        error=(cli.UsageError, cj.ParameterError),
        strict=False,
        context="calibrate",
    ),
    # optimize: po.validate_settings, which clutchjax.cli.optimize.run calls before any work
    Range("--knots", 2, 64, False, False, _settings("knots"), whole=True, shows="[2, 64]"),
    Range("--steps", 1, 100000, False, False, _settings("steps"), whole=True, shows="[1, 100000]"),
    Range("--patience", 1, 100000, False, False, _settings("patience"), whole=True, shows="[1, 100000]"),
    Range("--checkpoint-every", 1, 100000, False, False, _settings("checkpoint_every"), whole=True, shows="[1, 100000]"),
    Range("--lr", 0.0, 10.0, True, False, _settings("lr"), shows="(0, 10]"),
    Range("--temperature-limit", 30.0, 2000.0, True, False, _settings("temperature_limit_C"), shows="(30, 2000]"),
    Range("span_factor", 0.5, 3.0, True, False, _settings("span_factor"), shows="(0.5, 3]"),  # a setting without an option: named as the setting
    Range("--torque-cap", 0.0, math.inf, True, False, _settings("torque_cap_Nm"), shows="must be a number > 0"),  # inf: no cap
    Range("--rate-limit", 0.0, math.inf, True, False, _settings("rate_limit_Pa_s"), shows="must be a number > 0"),  # inf: no limit
    # optimize --controller: robust.validate_robust_settings, which clutchjax.cli.optimize.run calls before any work
    Range("--samples", 1, 4096, False, False, _robust("samples"), whole=True, shows="[1, 4096]", context="optimize"),
    Range("--mc-samples", 2, 100000, False, False, _robust("mc_samples"), whole=True, shows="[2, 100000]"),
    Range("--seed", 0, 2**32 - 1, False, False, _robust("seed"), whole=True, shows="[0, 4294967295]", context="optimize"),
    Range("--steps", 0, 100000, False, False, _robust("steps"), whole=True, shows="[0, 100000]", context="optimize --controller"),
    Range("--knots", 2, 64, False, False, _robust("knots"), whole=True, shows="[2, 64]", context="optimize --controller"),
    Range("--patience", 1, 100000, False, False, _robust("patience"), whole=True, shows="[1, 100000]", context="optimize --controller"),
    Range("--kappa", 0.0, 10.0, False, False, _robust("kappa"), shows="[0, 10]"),
    Range("--cvar-level", 0.0, 1.0, True, True, _robust("cvar_level"), shows="(0, 1)"),
    Range("--quantile", 0.5, 1.0, False, False, _robust("quantile"), shows="[0.5, 1]"),
    Range("--deadline", 0.3, 10.0, True, False, _robust("deadline_s"), shows="(0.3, 10]"),
    Range("--lr", 0.0, 10.0, True, True, _robust("lr"), shows="(0, 10)", context="optimize --controller"),
    Range("--temperature-limit", 30.0, 2000.0, True, False, _robust("temperature_limit_C"), shows="(30, 2000]", context="optimize --controller"),
    Range("--actuator-tau", 0.0, 1.0, False, False, _robust("actuator_time_constant_s"), shows="[0, 1]"),
    Range("--actuator-rate", 1e3, math.inf, False, False, _robust("actuator_rate_limit_Pa_s"), shows="[1000, inf]"),
]

# the numeric options whose range is a library range tested above (the option's value goes there)
REUSED_OPTIONS = {"--n-radial": "config.n_radial", "--n-axial": "config.n_axial"}


def test_every_numeric_command_line_option_has_its_range_tested():
    subparsers = next(a for a in _parser()._actions if isinstance(a, argparse._SubParsersAction))
    options = {
        (command, o)
        for command, sub in subparsers.choices.items()
        for action in sub._actions
        if action.type not in (None, str, Path)
        for o in action.option_strings
    }
    covered = {r.label for r in CLI} | set(REUSED_OPTIONS)
    # span_factor: a setting of validate_settings that the command line has no option for
    assert {o for _, o in options} == covered - {"span_factor"}
    assert set(REUSED_OPTIONS.values()) <= {r.label for r in CONFIG}


@pytest.mark.parametrize("rng", CLI, ids=str)
def test_command_line_ranges_at_their_bounds(rng):
    check_range(rng)


def test_the_probes_are_what_the_module_docstring_says():
    r = Range("x", 0.0, 4.0, True, False, None)
    assert probes(r) == [
        ("lo", "the bound", 0.0, False),
        ("lo", "just inside", 4e-9, True),
        ("lo", "just outside", -4e-9, False),
        ("hi", "the bound", 4.0, True),
        ("hi", "just inside", 4.0 - 4e-9, True),
        ("hi", "just outside", 4.0 + 4e-9, False),
    ]
    assert [p[:3] for p in probes(Range("n", -2.0, math.inf, False, True, None, whole=True))] == [
        ("lo", "the bound", -2),
        ("lo", "the next whole number inside", -1),
        ("lo", "the next whole number outside", -3),
        ("lo", "just inside (not a whole number)", -2.0 + 2e-9),
        ("lo", "just outside", -2.0 - 2e-9),
    ]
