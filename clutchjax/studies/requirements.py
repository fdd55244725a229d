"""What a clutch design must meet: the requirements file of ``clutchjax design``.

A requirements file (TOML) says which duty cycle the clutch serves, what it must meet over that
cycle, what may change and within which bounds, and what to minimise::

    format = "clutchjax-requirements/1"   # optional
    objective = "mass"           # or "inertia": the disc pack's mass [kg] or rotating inertia [kg·m²]
    schedule = "built-in"        # the built-in conversion cycle, or a schedule file (relative to this file)

    [requirements]
    lockup_deadline_s = 1.25     # every engagement of the cycle locks within this [s]
    temperature_limit_C = 250.0  # the friction material's limit, over the whole cycle [°C]
    wear_life_engagements = 1500 # engagements to the wear limit (clutch.wear_limit_m)
    holding_margin = 1.5         # static capacity at P_max / the fan's load at the cycle's top speed

    [bounds]                     # each design variable's [low, high], in SI units
    radius_inner_m = [0.04, 0.08]
    radius_outer_m = [0.08, 0.12]
    thickness_m = [0.006, 0.025]
    pressure_max_Pa = [0.5e6, 2.0e6]
    n_pairs = [2, 4]             # the friction-pair counts to enumerate (even)

    [scatter]                    # optional: the requirements hold at a quantile of scattered clutches
    uncertainty = "built-in"     # or an uncertainty file (relative to this file)
    quantile = 0.95
    samples = 16

Every key is required but ``format``, ``objective`` (default ``"mass"``), ``schedule`` (default
built-in) and the ``[scatter]`` table (default none: the nominal clutch only). A bound left out
of ``[bounds]`` holds that variable at the parameter set's value. Every problem is one line
naming the file, the key, its value and the valid range, before anything runs.
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

from ..io.files import data_file_format, file_message, read_data_file
from ..model.params import ParameterError, check_scalar, parameter_ranges, short_repr

__all__ = [
    "REQUIREMENTS_FORMAT",
    "DESIGN_VARIABLES",
    "OBJECTIVES",
    "Requirements",
    "requirements_from_dict",
    "load_requirements",
]

REQUIREMENTS_FORMAT = "clutchjax-requirements/1"
OBJECTIVES = ("mass", "inertia")
# the continuous design variables: the key in [bounds] -> the parameter it sets
DESIGN_VARIABLES = {
    "radius_inner_m": "clutch.radius_inner_m",
    "radius_outer_m": "clutch.radius_outer_m",
    "thickness_m": "thermal.thickness_m",
    "pressure_max_Pa": "clutch.pressure_max_Pa",
}
BUILT_IN = "built-in"
MAX_SAMPLES = 4096  # a robust design's clutches, each a whole duty cycle per optimiser step
# the requirement keys: unit, range, why
_REQUIREMENTS = {
    "lockup_deadline_s": ("s", 1e-3, 60.0, "from a millisecond to a minute per engagement"),
    "temperature_limit_C": ("°C", 0.0, 1500.0, "above the ambient, below where sintered bronze melts"),
    "wear_life_engagements": ("engagements", 1.0, 1e12, "at least one engagement"),
    "holding_margin": ("-", 1.0, 10.0, "the locked clutch must at least hold the fan's load"),
}


@dataclasses.dataclass(frozen=True)
class Requirements:
    """A requirements file, read and checked (see the module docstring).

    Attributes:
        objective: ``"mass"`` [kg] or ``"inertia"`` [kg·m²] of the disc pack.
        schedule_file: the schedule file's path, or ``None`` for the built-in conversion cycle.
        lockup_deadline_s, temperature_limit_C, wear_life_engagements, holding_margin: the
            requirements.
        bounds: ``{variable: (low, high)}`` for the variables that may change (keys of
            :data:`DESIGN_VARIABLES`), in SI units.
        n_pairs: the friction-pair counts to enumerate (even, increasing).
        uncertainty_file: ``None`` (the nominal clutch only), ``"built-in"`` or a path.
        quantile: where in the scattered clutches' distribution each requirement must hold.
        samples: how many scattered clutches a design is optimised over.
        source: where it was read from.
    """

    lockup_deadline_s: float
    temperature_limit_C: float
    wear_life_engagements: float
    holding_margin: float
    bounds: dict
    n_pairs: tuple
    objective: str = "mass"
    schedule_file: str | None = None
    uncertainty_file: str | None = None
    quantile: float = 0.95
    samples: int = 16
    source: str = "requirements"


def _check_keys(table: dict, allowed, where: str) -> None:
    unknown = sorted(set(table) - set(allowed))
    if unknown:
        raise ParameterError(f"{where}: unknown key {unknown[0]!r}; valid keys: {', '.join(sorted(allowed))}")


def _table(data: dict, key: str, source: str, required: bool) -> dict | None:
    if key not in data:
        if required:
            raise ParameterError(f"{source}: no [{key}] table; add it (see clutchjax.studies.requirements)")
        return None
    t = data[key]
    if not isinstance(t, dict):
        raise ParameterError(f"{source}: {key} = {short_repr(t)} must be a table [{key}]")
    return t


def _path(value, key: str, source: str, base_dir: Path | None) -> str | None:
    if not isinstance(value, str) or not value.strip():
        raise ParameterError(f'{source}: {key} = {short_repr(value)} must be "{BUILT_IN}" or a file path (text)')
    if value == BUILT_IN:
        return None
    p = Path(value).expanduser()
    if not p.is_absolute() and base_dir is not None:
        p = base_dir / p
    if not p.is_file():
        raise ParameterError(f"{source}: {key} = {value!r}: no such file ({p})")
    return str(p)


def _bound(name: str, value, source: str) -> tuple[float, float]:
    where = f"{source}: bounds.{name}"
    meta = parameter_ranges()[DESIGN_VARIABLES[name]]
    unit = "" if meta["unit"] in ("", "-") else f" {meta['unit']}"
    if not isinstance(value, list) or len(value) != 2:
        raise ParameterError(f"{where} = {short_repr(value)} must be [low, high]{unit}")
    lo, hi = (
        check_scalar(f"{where}[{i}]", v, meta["lo"], meta["hi"], meta["unit"], lo_open=meta["lo_open"], hi_open=meta["hi_open"]) for i, v in enumerate(value)
    )
    if not lo < hi:
        raise ParameterError(f"{where} = [{lo:g}, {hi:g}]: low must be less than high (to hold it fixed, leave it out of [bounds])")
    return lo, hi


def _pairs(value, source: str) -> tuple:
    where = f"{source}: bounds.n_pairs"
    meta = parameter_ranges()["clutch.n_pairs"]
    if not isinstance(value, list) or not value:
        raise ParameterError(f"{where} = {short_repr(value)} must be a list of even friction-pair counts, for example [2, 4]")
    counts = []
    for i, v in enumerate(value):
        n = check_scalar(f"{where}[{i}]", v, meta["lo"], meta["hi"], "", whole=True)
        if int(n) % 2:
            raise ParameterError(f"{where}[{i}] = {int(n)} must be even (both faces of each friction disc are heated; valid: 2, 4, ..., {int(meta['hi'])})")
        counts.append(int(n))
    if len(set(counts)) != len(counts):
        raise ParameterError(f"{where} = {counts}: a count is given twice")
    return tuple(sorted(counts))


def requirements_from_dict(data: dict, source: str = "requirements", base_dir: Path | None = None) -> Requirements:
    """The :class:`Requirements` the parsed contents of a requirements file describe; files it
    names are found relative to ``base_dir``. Every problem is a one-line
    :class:`ParameterError` that starts with ``source``."""
    if not isinstance(data, dict):
        raise ParameterError(f"{source}: must be a table, got {type(data).__name__}")
    _check_keys(data, {"format", "objective", "schedule", "requirements", "bounds", "scatter", "about"}, source)
    if "format" in data and data["format"] != REQUIREMENTS_FORMAT:
        raise ParameterError(f"{source}: format = {short_repr(data['format'])} is not {REQUIREMENTS_FORMAT!r}")
    objective = data.get("objective", "mass")
    if objective not in OBJECTIVES:
        raise ParameterError(f"{source}: objective = {short_repr(objective)} must be one of {', '.join(OBJECTIVES)}")
    schedule_file = _path(data.get("schedule", BUILT_IN), "schedule", source, base_dir)

    req = _table(data, "requirements", source, required=True)
    _check_keys(req, _REQUIREMENTS, f"{source}: [requirements]")
    values = {}
    for key, (unit, lo, hi, why) in _REQUIREMENTS.items():
        if key not in req:
            raise ParameterError(f"{source}: requirements.{key} is missing; give it in [{lo:g}, {hi:g}] {unit} ({why})")
        values[key] = check_scalar(f"{source}: requirements.{key}", req[key], lo, hi, unit, lo_open=True, why=why)

    bounds_table = _table(data, "bounds", source, required=True)
    _check_keys(bounds_table, [*DESIGN_VARIABLES, "n_pairs"], f"{source}: [bounds]")
    if "n_pairs" not in bounds_table:
        raise ParameterError(f"{source}: bounds.n_pairs is missing; give the even friction-pair counts to try, for example [2, 4]")
    n_pairs = _pairs(bounds_table["n_pairs"], source)
    bounds = {name: _bound(name, bounds_table[name], source) for name in DESIGN_VARIABLES if name in bounds_table}
    if "radius_inner_m" in bounds and "radius_outer_m" in bounds and bounds["radius_inner_m"][0] >= bounds["radius_outer_m"][1]:
        raise ParameterError(
            f"{source}: bounds.radius_inner_m = [{bounds['radius_inner_m'][0]:g}, {bounds['radius_inner_m'][1]:g}] m and "
            f"bounds.radius_outer_m = [{bounds['radius_outer_m'][0]:g}, {bounds['radius_outer_m'][1]:g}] m leave no r1 < r2"
        )

    scatter = _table(data, "scatter", source, required=False)
    uncertainty_file, quantile, samples = None, 0.95, 16
    if scatter is not None:
        _check_keys(scatter, {"uncertainty", "quantile", "samples"}, f"{source}: [scatter]")
        uncertainty_file = _path(scatter.get("uncertainty", BUILT_IN), "scatter.uncertainty", source, base_dir) or BUILT_IN
        quantile = check_scalar(
            f"{source}: scatter.quantile", scatter.get("quantile", 0.95), 0.5, 1.0, "", hi_open=True, why="the requirements hold for at least half the clutches"
        )
        samples = int(check_scalar(f"{source}: scatter.samples", scatter.get("samples", 16), 2, MAX_SAMPLES, "", whole=True))
    return Requirements(
        lockup_deadline_s=values["lockup_deadline_s"],
        temperature_limit_C=values["temperature_limit_C"],
        wear_life_engagements=values["wear_life_engagements"],
        holding_margin=values["holding_margin"],
        bounds=bounds,
        n_pairs=n_pairs,
        objective=objective,
        schedule_file=schedule_file,
        uncertainty_file=uncertainty_file,
        quantile=quantile,
        samples=samples,
        source=source,
    )


def load_requirements(path: str | os.PathLike) -> Requirements:
    """Read a requirements file (TOML; see the module docstring). A missing file, a syntax
    error or a bad entry is a one-line :class:`ParameterError` naming the file."""
    path = Path(path)
    data_file_format(path, "requirements file", ("toml",), "a requirements file is a .toml file")
    data = read_data_file(path, "requirements file", "toml", needs=3)
    try:
        return requirements_from_dict(data, f"requirements file {str(path)!r}", base_dir=path.parent)
    except ParameterError as e:
        raise ParameterError(file_message(str(e), str(path))) from None
