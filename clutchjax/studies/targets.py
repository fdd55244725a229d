"""Measured targets for a calibration: cases, measured metrics, and their standard
uncertainties σ, read from a TOML (or JSON) targets file.

A targets file lists cases; each case is a loading (a strategy name or a profile file), an
optional input speed and parameter overrides, and the metrics measured on it::

    [[case]]
    strategy = "sigmoid"          # or: profile = "my_profile.json" (relative to this file)
    speed_rpm = 6000              # optional: the parameter set's engine.speed_rpm otherwise
    label = "rig run 3"           # optional: "sigmoid @ 6000 r/min" otherwise
    [case.params]                 # optional overrides of this case's parameters
    "clutch.pressure_max_Pa" = 1.2e6
    [case.targets]
    friction_work_J = { value = 150000.0, sigma = 1500.0 }
    engagement_time_s = { value = 1.05, rel_sigma = 0.01, note = "rig, 5 repeats" }

and optionally the free parameters of the fit, with bounds and Gaussian priors::

    [[free]]
    name = "clutch.mu_static"
    lower = 0.2                   # optional; default: the documented valid range
    upper = 0.6
    prior_mean = 0.35             # optional, with prior_sigma
    prior_sigma = 0.05

A target is any number ``clutchjax simulate --json`` prints under ``metrics``, except the
flags (``locked``, ``finite``, ``params_valid``), the counts and the grid's own numbers
(:data:`TARGET_METRICS` lists them with units). A measured ``peak_torque_Nm`` is compared
with our ``peak_torque_continuous_Nm`` (:data:`CONTINUOUS_FORMS`: the same peak, carried on to
the lock-up instant, so that χ² does not jump as lock-up crosses a time step). A case whose targets are all driveline
metrics runs without the thermal field. σ is a standard uncertainty in the metric's unit
(``sigma``) or relative to the measured value (``rel_sigma``); exactly one, > 0.

Every problem is a :class:`~clutchjax.model.params.ParameterError` that names the file, the case
and the target, before anything is computed.
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

from ..sim.metric_table import metric_unit
from ..model.params import ParameterError, Params, check_scalar, get_param, parameter_ranges, set_param, validate
from ..sim.results import COUNT_FIELDS, Metrics, ThermalMetrics
from ..io.files import data_file_format, read_data_file, load_profile
from ..model.pressure import STRATEGIES, strategy

__all__ = [
    "with_free",
    "MAX_CASES",
    "TARGET_METRICS",
    "CONTINUOUS_FORMS",
    "DRIVELINE_METRICS",
    "THERMAL_METRICS",
    "Case",
    "Measured",
    "Targets",
    "Free",
    "load_targets",
    "targets_from_dict",
    "free_parameters",
    "case_params",
    "check_free",
]

_FLAGS = frozenset({"locked", "finite", "params_valid"})
_GRID = frozenset({"axial_line_r_m", "radial_line_z_m", "thermal_dt_s"}) | COUNT_FIELDS


def _measurable(cls) -> tuple:
    return tuple(f.name for f in dataclasses.fields(cls) if f.name not in _FLAGS | _GRID)


DRIVELINE_METRICS = _measurable(Metrics)
THERMAL_METRICS = _measurable(ThermalMetrics)
# A metric that jumps as an event crosses a time step is fitted through its continuous
# form (the same quantity to within one step's change), so that chi2 is smooth in the
# parameters; the lock-up time is continuous as reported.
CONTINUOUS_FORMS = {"peak_torque_Nm": "peak_torque_continuous_Nm"}
# name -> unit
TARGET_METRICS = {name: metric_unit(name) for name in DRIVELINE_METRICS + THERMAL_METRICS}


@dataclasses.dataclass(frozen=True)
class Case:
    """One simulated case: ``label``, the ``profile`` (a pressure-profile pytree), where it
    came from (``source``: a strategy name or a file), the input speed ``speed_rpm`` [r/min]
    (None: the parameter set's), the parameter ``overrides`` ``((path, value), ...)`` in SI
    units, and whether any of its targets needs the thermal field."""

    label: str
    profile: Any
    source: str
    speed_rpm: float | None = None
    overrides: tuple = ()
    thermal: bool = False


@dataclasses.dataclass(frozen=True)
class Measured:
    """One measured number: the index of its ``case``, the ``metric`` (a key of
    :data:`TARGET_METRICS`, or a label when ``measure`` is given), the measured ``value``
    and its standard uncertainty ``sigma`` (both in ``unit``), a ``note``, and ``measure``:
    ``(params, result) -> value`` (None: the metric of that name on the result)."""

    case: int
    metric: str
    value: float
    sigma: float
    unit: str = ""
    note: str = ""
    measure: Callable | None = None

    def model(self, params, result):
        """Our value of this target on ``result`` (a :class:`~clutchjax.Result`)."""
        if self.measure is not None:
            return self.measure(params, result)
        if self.metric in THERMAL_METRICS:
            return getattr(result.thermal.metrics, self.metric)
        return getattr(result.metrics, CONTINUOUS_FORMS.get(self.metric, self.metric))


@dataclasses.dataclass(frozen=True)
class Targets:
    """The cases and the measured numbers on them (``source``: where they came from)."""

    cases: tuple
    measured: tuple
    source: str = "targets"

    def names(self) -> list[str]:
        """One name per measured number: "case label: metric"."""
        return [f"{self.cases[m.case].label}: {m.metric}" for m in self.measured]

    def with_values(self, values) -> Targets:
        """The same targets with the measured ``values`` replaced (same σ): synthetic data."""
        values = list(values)
        if len(values) != len(self.measured):
            raise ParameterError(f"{len(values)} values for {len(self.measured)} targets")
        return dataclasses.replace(self, measured=tuple(dataclasses.replace(m, value=float(v)) for m, v in zip(self.measured, values)))


@dataclasses.dataclass(frozen=True)
class Free:
    """A free parameter of a fit: ``path`` ("clutch.mu_static"), bounds [``lower``,
    ``upper``] in its SI unit (the fit stays strictly inside), an optional Gaussian prior
    (``prior_mean``, ``prior_sigma``; None: none) and ``why`` (where the bounds came from)."""

    path: str
    lower: float
    upper: float
    prior_mean: float | None = None
    prior_sigma: float | None = None
    why: str = ""


def case_params(params: Params, case: Case) -> Params:
    """``params`` with ``case``'s speed and overrides applied (values may be traced)."""
    if case.speed_rpm is not None:
        params = set_param(params, "engine.speed_rpm", case.speed_rpm)
    for path, value in case.overrides:
        params = set_param(params, path, value)
    return params


def _check_keys(table: dict, allowed: set, what: str) -> None:
    unknown = sorted(set(table) - allowed)
    if unknown:
        raise ParameterError(f"{what}: unknown key {unknown[0]!r}; valid keys: {', '.join(sorted(allowed))}")


def _target(name: str, spec, case_index: int, where: str) -> Measured:
    what = f"{where}, target {name}"
    if name not in TARGET_METRICS:
        hint = "a flag, not a measured number" if name in _FLAGS else ("a property of the grid, not of the clutch" if name in _GRID else "unknown metric")
        raise ParameterError(f"{what}: {hint}; valid targets: {', '.join(TARGET_METRICS)}")
    if not isinstance(spec, dict):
        raise ParameterError(f"{what} = {spec!r} must be a table {{ value = ..., sigma = ... }} or {{ value = ..., rel_sigma = ... }}")
    _check_keys(spec, {"value", "sigma", "rel_sigma", "note"}, what)
    if "value" not in spec:
        raise ParameterError(f"{what}: no value")
    value = check_scalar(f"{what}: value", spec["value"], what="a finite number")
    if ("sigma" in spec) == ("rel_sigma" in spec):
        raise ParameterError(f"{what}: give exactly one of sigma (absolute, {TARGET_METRICS[name]}) and rel_sigma (relative to the value)")
    if "sigma" in spec:
        sigma = check_scalar(f"{what}: sigma", spec["sigma"], what="a finite number")
        if not sigma > 0:
            raise ParameterError(f"{what}: sigma = {sigma:g} is outside the valid range (0, inf)")
    else:
        rel = check_scalar(f"{what}: rel_sigma", spec["rel_sigma"], what="a finite number")
        if not rel > 0:
            raise ParameterError(f"{what}: rel_sigma = {rel:g} is outside the valid range (0, inf)")
        if value == 0:
            raise ParameterError(f"{what}: rel_sigma needs a nonzero value (the value is 0); give sigma instead")
        sigma = rel * abs(value)
    note = spec.get("note", "")
    if not isinstance(note, str):
        raise ParameterError(f"{what}: note = {note!r} must be text")
    return Measured(case_index, name, value, sigma, TARGET_METRICS[name], note)


def _overrides(table, base: Params, where: str) -> tuple:
    if not isinstance(table, dict):
        raise ParameterError(f'{where}: params = {table!r} must be a table of "subsystem.field" = value')
    ranges = parameter_ranges()
    out = []
    for path, v in table.items():
        if path not in ranges:
            raise ParameterError(f"{where}: params: unknown parameter {path!r}; valid: {', '.join(ranges)}")
        if ranges[path]["kind"] == "choice":
            if v not in ranges[path]["choices"]:
                raise ParameterError(f"{where}: params: {path} = {v!r} must be one of {', '.join(ranges[path]['choices'])}")
            out.append((path, v))
        elif ranges[path]["kind"] == "table":
            raise ParameterError(f"{where}: params: {path} is a table; override it in a parameter file (--params) instead")
        else:
            out.append((path, check_scalar(f"{where}: params: {path}", v, what="a finite number")))
    return tuple(out)


def _profile(spec: dict, base_dir: Path, where: str):

    if ("strategy" in spec) == ("profile" in spec):
        raise ParameterError(f"{where}: give exactly one of strategy (one of {', '.join(STRATEGIES)}) and profile (a profile file)")
    if "strategy" in spec:
        name = spec["strategy"]
        if not isinstance(name, str) or name not in STRATEGIES:
            raise ParameterError(f"{where}: strategy = {name!r} is not one of {', '.join(STRATEGIES)}")
        return strategy(name), name
    path = spec["profile"]
    if not isinstance(path, str):
        raise ParameterError(f"{where}: profile = {path!r} must be a file name")
    full = Path(path) if os.path.isabs(path) else base_dir / path
    try:
        return load_profile(full), str(path)
    except ParameterError as e:
        raise ParameterError(f"{where}: {e}") from None


def _case(spec, index: int, base: Params, base_dir: Path, source: str) -> tuple[Case, list]:
    where = f"{source}: case {index + 1}"
    if not isinstance(spec, dict):
        raise ParameterError(f"{where} must be a table ([[case]])")
    _check_keys(spec, {"strategy", "profile", "speed_rpm", "label", "params", "targets"}, where)
    profile, src = _profile(spec, base_dir, where)
    speed = None
    if "speed_rpm" in spec:
        speed = check_scalar(f"{where}: speed_rpm", spec["speed_rpm"], what="a finite number")
    label = spec.get("label", f"{src} @ {speed if speed is not None else float(base.engine.speed_rpm):g} r/min")
    if not isinstance(label, str) or not label:
        raise ParameterError(f"{where}: label = {label!r} must be non-empty text")
    where = f"{source}: case {index + 1} ({label})"
    overrides = _overrides(spec.get("params", {}), base, where)
    targets = spec.get("targets")
    if not isinstance(targets, dict) or not targets:
        raise ParameterError(f"{where}: no targets; add a [case.targets] table of metric = {{ value = ..., sigma = ... }}")
    measured = [_target(name, t, index, where) for name, t in targets.items()]
    case = Case(label, profile, src, speed, overrides, any(m.metric in THERMAL_METRICS for m in measured))
    try:
        params = validate(case_params(base, case))
    except ParameterError as e:
        raise ParameterError(f"{where}: this case cannot run: {e}") from None
    if params.thermal.coupling == "two-way":  # the field feeds back on the friction: driveline metrics need it too
        case = dataclasses.replace(case, thermal=True)
    return case, measured


def free_parameters(names, params: Params, specs=(), source: str = "free parameters") -> tuple:
    """The :class:`Free` parameters named ``names`` (paths), their bounds and priors from
    ``specs`` (a sequence of dicts with ``name`` and optional ``lower``, ``upper``,
    ``prior_mean``, ``prior_sigma``, ``why``; default bounds: the documented valid range).
    Each value of ``params`` must lie strictly inside its bounds. Unknown, repeated, table
    or choice parameters, bad bounds and bad priors are a :class:`ParameterError` naming it."""
    ranges = parameter_ranges()
    by_name = {}
    for spec in specs:
        if not isinstance(spec, dict) or not isinstance(spec.get("name"), str):
            raise ParameterError(f'{source}: every [[free]] entry needs a name = "subsystem.field" (got {spec!r})')
        _check_keys(spec, {"name", "lower", "upper", "prior_mean", "prior_sigma", "why"}, f"{source}: free {spec['name']}")
        if spec["name"] in by_name:
            raise ParameterError(f"{source}: free {spec['name']}: two [[free]] entries; keep one")
        if spec["name"] not in ranges:
            raise ParameterError(f"{source}: free {spec['name']}: unknown parameter; valid: {', '.join(k for k, r in ranges.items() if r['kind'] == 'scalar')}")
        by_name[spec["name"]] = spec
    names = list(names)
    if not names:
        raise ParameterError(f"{source}: no free parameters; name at least one (--free clutch.mu_static,...)")
    out = []
    for name in names:
        what = f"{source}: free parameter {name}"
        if name not in ranges:
            raise ParameterError(f"{what}: unknown parameter; valid: {', '.join(k for k, r in ranges.items() if r['kind'] == 'scalar')}")
        r = ranges[name]
        if r["kind"] != "scalar" or r.get("whole"):
            raise ParameterError(f"{what}: a {'count' if r.get('whole') else r['kind']}, not a continuous number; it cannot be fitted by gradients")
        if names.count(name) > 1:
            raise ParameterError(f"{what}: named twice")
        spec = by_name.get(name, {})
        lo = check_scalar(f"{what}: lower", spec.get("lower", r["lo"]), what="a finite number")
        hi = check_scalar(f"{what}: upper", spec.get("upper", r["hi"]), what="a finite number")
        if not (r["lo"] <= lo < hi <= r["hi"]):
            raise ParameterError(f"{what}: bounds [{lo:g}, {hi:g}] must be increasing and within the valid range [{r['lo']:g}, {r['hi']:g}] {r['unit']}")
        value = float(get_param(params, name))
        if not (lo < value < hi):
            raise ParameterError(f"{what}: the starting value {value:g} {r['unit']} must lie strictly inside the bounds [{lo:g}, {hi:g}]")
        pm, ps = spec.get("prior_mean"), spec.get("prior_sigma")
        if (pm is None) != (ps is None):
            raise ParameterError(f"{what}: give both prior_mean and prior_sigma, or neither")
        if pm is not None:
            pm, ps = check_scalar(f"{what}: prior_mean", pm, what="a finite number"), check_scalar(f"{what}: prior_sigma", ps, what="a finite number")
            if not ps > 0:
                raise ParameterError(f"{what}: prior_sigma = {ps:g} is outside the valid range (0, inf)")
            if not lo <= pm <= hi:
                raise ParameterError(f"{what}: prior_mean = {pm:g} is outside the bounds [{lo:g}, {hi:g}]")
        why = spec.get("why", "the documented valid range" if "lower" not in spec and "upper" not in spec else "given in the targets file")
        out.append(Free(name, lo, hi, pm, ps, str(why)))
    # a [[free]] entry that ``names`` does not select is left unused: its bounds stay in the
    # file for another run with another choice of --free
    return tuple(out)


def check_free(targets: Targets, free) -> None:
    """Refuse a free parameter that a case overrides (``[case.params]``, or ``speed_rpm`` for
    ``engine.speed_rpm``): the override would win in that case, and the fit could not move it
    there. A :class:`ParameterError` naming the case and the parameter."""
    paths = {f.path for f in free}
    for case in targets.cases:
        fixed = {p for p, _ in case.overrides} | ({"engine.speed_rpm"} if case.speed_rpm is not None else set())
        both = sorted(paths & fixed)
        if both:
            raise ParameterError(
                f"{targets.source}: case {case.label!r} sets {both[0]}, which is also free: the fit could not move it in that case; free it or set it, not both"
            )


# The most cases in one targets file: every step of a fit simulates each of them.
MAX_CASES = 256


def targets_from_dict(data: dict, base: Params, base_dir: str | os.PathLike = ".", source: str = "targets") -> tuple[Targets, list]:
    """``(targets, free specs)`` from the parsed contents of a targets file (see the module
    docstring); ``base`` is the parameter set the cases start from (checked with each case's
    overrides), ``base_dir`` where profile files are looked up."""
    if not isinstance(data, dict):
        raise ParameterError(f"{source}: must be a table with [[case]] entries")
    _check_keys(data, {"case", "free", "about"}, source)
    cases = data.get("case")
    if not isinstance(cases, list) or not cases:
        raise ParameterError(f"{source}: no cases; add at least one [[case]] with a strategy (or profile) and a [case.targets] table")
    if len(cases) > MAX_CASES:
        raise ParameterError(f"{source}: {len(cases)} cases; the limit is {MAX_CASES} (each case is a simulation at every step of the fit)")
    built, measured = [], []
    for i, spec in enumerate(cases):
        case, m = _case(spec, i, base, Path(base_dir), source)
        built.append(case)
        measured += m
    labels = [c.label for c in built]
    for lab in labels:
        if labels.count(lab) > 1:
            raise ParameterError(f"{source}: two cases are labelled {lab!r}; give each a distinct label")
    free = data.get("free", [])
    if not isinstance(free, list):
        raise ParameterError(f"{source}: free must be a list of [[free]] tables")
    return Targets(tuple(built), tuple(measured), source), free


def load_targets(path: str | os.PathLike, base: Params) -> tuple[Targets, list]:
    """Read a targets file (``.toml`` or ``.json``; see the module docstring): ``(targets,
    free specs)``, every entry checked against ``base`` (the parameter set of the fit)."""

    path = Path(path)
    fmt = data_file_format(path, "targets file", ("toml", "json"), "a targets file is .toml or .json")
    data = read_data_file(path, "targets file", fmt, needs=5)
    return targets_from_dict(data, base, path.parent, f"targets file {str(path)!r}")


def with_free(base, free, theta):
    """``base`` with each of the ``free`` parameters set to its value in ``theta``."""
    for i, f in enumerate(free):
        base = set_param(base, f.path, theta[i])
    return base
