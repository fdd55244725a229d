"""A distribution over uncertain parameters, for robust control design: which parameters
scatter, how (uniform or normal, relative to the nominal, absolute or between bounds), which
move together, read from a TOML (or JSON) uncertainty file.

An uncertainty file lists the uncertain parameters and the correlation of each group::

    format = "clutchjax-uncertainty/1"   # optional
    fade = true            # every sample with the μ(T) fade (thermal.coupling = "two-way")

    [[parameter]]
    path = "clutch.mu_static"   # a numeric field of the parameter set ("subsystem.field")
    distribution = "uniform"    # or "normal"; default "uniform"
    spread = 0.15          # relative half-width (kind = "relative", the default)
    group = "friction"     # optional: parameters of one group are correlated

    [[parameter]]
    path = "clutch.mu_coulomb"
    spread = 0.15
    group = "friction"

    [[correlation]]
    group = "friction"     # used by at least 2 parameters
    rho = 1.0              # in [-1, 1]: 1 moves them together (their ratio stays nominal)

    [[parameter]]
    path = "fan.load_scale_Nm"
    spread = 0.10

    [[parameter]]
    path = "fan.inertia_kg_m2"
    kind = "absolute"      # the spread in the field's unit (here kg·m²)
    distribution = "normal"
    spread = 0.03          # normal: the standard deviation

    [[parameter]]
    path = "thermal.initial_temperature_C"
    range = [20.0, 80.0]   # uniform between bounds, in the field's unit (°C)

The spread of a ``uniform`` parameter is its half-width, of a ``normal`` one its standard
deviation; relative (``kind = "relative"``, the default: a fraction in (0, 1] of the
nominal's magnitude) or absolute (``kind = "absolute"``: > 0, in the field's SI unit). A
``range = [low, high]`` gives a uniform's bounds directly (within the valid range). The
nominal is the value in the parameter set being sampled. Every value a sample takes lies in
the field's valid range (:func:`~clutchjax.model.params.parameter_ranges`): a normal is truncated
to it and a uniform's interval cut to it. Correlation is a Gaussian copula: the standard
normals behind the members of a group have pairwise correlation ``rho``; ungrouped
parameters are independent. Every group needs a ``[[correlation]]`` entry.

The built-in default (:func:`default_uncertainty`) is ``clutchjax/data/uncertainty_default.toml``,
with where each spread comes from. Every problem in a file is a one-line
:class:`~clutchjax.model.params.ParameterError` that names the file, the field, its value and the
valid range, before anything is sampled.
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import jax
import numpy as np

from ..model.params import ParameterError, Params, check_scalar, default_params, get_param, is_real_number, parameter_ranges, set_param, validate
from ..io.files import data_file_format, file_message, read_data_file

__all__ = [
    "UNCERTAINTY_FORMAT",
    "STREAMS",
    "DISTRIBUTIONS",
    "KINDS",
    "Spread",
    "Uncertainty",
    "default_uncertainty",
    "uncertainty_from_dict",
    "load_uncertainty",
    "sample_params",
    "check_disjoint",
    "member",
    "batch_axes",
]

UNCERTAINTY_FORMAT = "clutchjax-uncertainty/1"
# stream name -> the second word of the generator's seed: the training and the held-out
# samples of one seed are independent streams
STREAMS = {"train": 0, "test": 1}
DISTRIBUTIONS = ("uniform", "normal")
KINDS = ("relative", "absolute", "range")
DEFAULT_FILE = Path(__file__).resolve().parents[1] / "data" / "uncertainty_default.toml"

# how far an open end of a valid range is pulled in (relative to the range's scale)
_OPEN_PULL = 1e-12
# added to the diagonal of a group's correlation matrix before its Cholesky factorisation
_JITTER = 1e-12


@dataclasses.dataclass(frozen=True)
class Spread:
    """One uncertain parameter: ``path`` ("clutch.mu_static", a numeric, non-table field of
    :class:`~clutchjax.model.params.Params`), its ``distribution`` ("uniform" or "normal"), the
    ``kind`` of spread ("relative": a fraction of the nominal's magnitude; "absolute": in the
    field's SI unit; "range": the uniform's bounds ``low``, ``high`` in the field's SI unit),
    ``spread`` (uniform: the half-width; normal: the standard deviation; ignored for "range")
    and the correlation ``group`` ("": independent of every other parameter)."""

    path: str
    distribution: str
    kind: str
    spread: float
    low: float | None = None
    high: float | None = None
    group: str = ""

    def to_dict(self) -> dict:
        """The entry as in an uncertainty file (a ``[[parameter]]`` table)."""
        out = {"path": self.path, "distribution": self.distribution}
        if self.kind == "range":
            out["range"] = [float(self.low), float(self.high)]
        else:
            out["kind"] = self.kind
            out["spread"] = float(self.spread)
        if self.group:
            out["group"] = self.group
        return out


@dataclasses.dataclass(frozen=True)
class Uncertainty:
    """A distribution over parameter sets: the uncertain ``parameters`` (:class:`Spread`, in
    order: the columns of :func:`sample_params`'s draws), the ``correlations`` ``((group,
    rho), ...)`` of each group used, ``fade`` (every sample runs with ``thermal.coupling =
    "two-way"``, the μ(T) fade) and ``source`` (where it came from)."""

    parameters: tuple[Spread, ...]
    correlations: tuple[tuple[str, float], ...] = ()
    fade: bool = True
    source: str = "built-in default"

    @property
    def paths(self) -> tuple[str, ...]:
        """The parameters' paths, in order (the columns of the draws)."""
        return tuple(s.path for s in self.parameters)

    def rho(self, group: str) -> float:
        """The correlation of ``group`` (a :class:`ParameterError` if it has none)."""
        for g, r in self.correlations:
            if g == group:
                return float(r)
        raise ParameterError(f"{self.source}: group {group!r} has no [[correlation]] entry; add one with its rho in [-1, 1]")

    def to_dict(self) -> dict:
        """A JSON-ready description in the file layout (:func:`uncertainty_from_dict` reads
        it back), for run identities and output files."""
        return {
            "format": UNCERTAINTY_FORMAT,
            "fade": bool(self.fade),
            "parameter": [s.to_dict() for s in self.parameters],
            "correlation": [{"group": g, "rho": float(r)} for g, r in self.correlations],
            "source": self.source,
        }

    def describe(self, params: Params | None = None) -> list[str]:
        """One human line per parameter, with the nominal from ``params`` (default: the
        built-in parameter set), e.g. ``"clutch.mu_static: uniform ±15 % of 0.308 (group
        friction, rho 1)"``."""

        params = params if params is not None else default_params()
        ranges = parameter_ranges()
        lines = []
        for s in self.parameters:
            unit = ranges[s.path]["unit"]
            u = "" if unit in ("", "-") else f" {unit}"
            nominal = get_param(params, s.path)
            nom = f"{float(nominal):g}{u}" if is_real_number(nominal) else "the nominal"
            sign = "±" if s.distribution == "uniform" else "σ "
            if s.kind == "range":
                text = f"uniform on [{s.low:g}, {s.high:g}]{u}"
            elif s.kind == "relative":
                text = f"{s.distribution} {sign}{s.spread * 100:g} % of {nom}"
            else:
                text = f"{s.distribution} {sign}{s.spread:g}{u} around {nom}"
            if s.distribution == "normal":
                text += ", truncated to the valid range"
            if s.group:
                text += f" (group {s.group}, rho {self.rho(s.group):g})"
            lines.append(f"{s.path}: {text}")
        return lines


# ---- reading --------------------------------------------------------------------------------


def _check_keys(table: dict, allowed: set, what: str) -> None:
    unknown = sorted(set(table) - allowed)
    if unknown:
        raise ParameterError(f"{what}: unknown key {unknown[0]!r}; valid keys: {', '.join(sorted(allowed))}")


def range_text(r: dict) -> str:
    unit = "" if r["unit"] in ("", "-") else f" {r['unit']}"
    return f"{'(' if r['lo_open'] else '['}{r['lo']:g}, {r['hi']:g}{')' if r['hi_open'] else ']'}{unit}"


def _inside(v: float, r: dict) -> bool:
    above = v > r["lo"] if r["lo_open"] else v >= r["lo"]
    below = v < r["hi"] if r["hi_open"] else v <= r["hi"]
    return above and below


def _sampleable() -> dict:
    """The fields that can be uncertain: continuous numbers (no tables, choices or counts)."""
    return {k: r for k, r in parameter_ranges().items() if r["kind"] == "scalar" and not r["whole"]}


def _spread(spec, index: int, source: str) -> Spread:
    where = f"{source}: parameter {index + 1}"
    if not isinstance(spec, dict):
        raise ParameterError(f"{where} = {spec!r} must be a table ([[parameter]])")
    path = spec.get("path")
    if not isinstance(path, str):
        raise ParameterError(f'{where}: path = {path!r} must be a parameter name such as "clutch.mu_static"')
    where = f"{source}: parameter {path}"
    _check_keys(spec, {"path", "distribution", "kind", "spread", "range", "group"}, where)
    ranges = parameter_ranges()
    ok = _sampleable()
    if path not in ranges:
        raise ParameterError(f"{where}: path = {path!r} is not a parameter; valid ones include {', '.join(list(ok)[:6])}, ... (clutchjax params --list)")
    if path not in ok:
        r = ranges[path]
        what = "a count" if r.get("whole") else f"a {r['kind']}"
        raise ParameterError(f"{where}: path = {path!r} is {what}, not a continuous number; valid ones include {', '.join(list(ok)[:6])}, ...")
    r = ok[path]
    dist = spec.get("distribution", "uniform")
    if dist not in DISTRIBUTIONS:
        raise ParameterError(f"{where}: distribution = {dist!r} must be one of {', '.join(DISTRIBUTIONS)}")
    group = spec.get("group", "")
    if not isinstance(group, str):
        raise ParameterError(f"{where}: group = {group!r} must be text (a group name)")
    if ("spread" in spec) == ("range" in spec):
        raise ParameterError(f"{where}: give exactly one of spread (with kind = relative or absolute) and range = [low, high]")
    if "range" in spec:
        if "kind" in spec and spec["kind"] != "range":
            raise ParameterError(f"{where}: kind = {spec['kind']!r} goes with spread, not with range = [low, high]")
        if dist != "uniform":
            raise ParameterError(f"{where}: distribution = {dist!r} with range = [low, high]: a range gives a uniform's bounds; give a normal a spread")
        rng = spec["range"]
        if not isinstance(rng, list) or len(rng) != 2:
            raise ParameterError(f"{where}: range = {rng!r} must be [low, high]; valid range {range_text(r)}")
        low, high = (check_scalar(f"{where}: range[{i}]", v, what="a number") for i, v in enumerate(rng))
        if not low < high:
            raise ParameterError(f"{where}: range = [{low:g}, {high:g}] must be increasing (low < high)")
        for name, v in (("low", low), ("high", high)):
            if not _inside(v, r):
                raise ParameterError(f"{where}: range {name} = {v:g} is outside the valid range {range_text(r)}")
        return Spread(path, dist, "range", 0.0, low, high, group)
    kind = spec.get("kind", "relative")
    if kind not in ("relative", "absolute"):
        raise ParameterError(f"{where}: kind = {kind!r} must be relative or absolute (or give range = [low, high] instead of spread)")
    spread = check_scalar(f"{where}: spread", spec["spread"], what="a number")
    if kind == "relative" and not 0 < spread <= 1:
        raise ParameterError(f"{where}: spread = {spread:g} is outside the valid range (0, 1] for a relative spread (a fraction of the nominal)")
    if kind == "absolute" and not spread > 0:
        raise ParameterError(f"{where}: spread = {spread:g} is outside the valid range (0, inf) for an absolute spread ({r['unit']})")
    return Spread(path, dist, kind, spread, None, None, group)


def _correlations(entries, parameters: tuple, source: str) -> tuple:
    if not isinstance(entries, list):
        raise ParameterError(f"{source}: correlation = {entries!r} must be a list of [[correlation]] tables")
    members = {}
    for s in parameters:
        if s.group:
            members.setdefault(s.group, []).append(s.path)
    out = {}
    for i, spec in enumerate(entries):
        where = f"{source}: correlation {i + 1}"
        if not isinstance(spec, dict):
            raise ParameterError(f"{where} = {spec!r} must be a table ([[correlation]])")
        group = spec.get("group")
        if not isinstance(group, str) or not group:
            raise ParameterError(f"{where}: group = {group!r} must be the name of a group of parameters")
        where = f"{source}: correlation {group}"
        _check_keys(spec, {"group", "rho"}, where)
        if group in out:
            raise ParameterError(f"{where}: group = {group!r} has two [[correlation]] entries; keep one")
        used = members.get(group, [])
        if len(used) < 2:
            raise ParameterError(f"{where}: group = {group!r} is used by {len(used)} parameter(s); a correlated group needs at least 2")
        if "rho" not in spec:
            raise ParameterError(f"{where}: no rho; give rho in [-1, 1]")
        rho = check_scalar(f"{where}: rho", spec["rho"], what="a number")
        if not -1 <= rho <= 1:
            raise ParameterError(f"{where}: rho = {rho:g} is outside the valid range [-1, 1]")
        k = len(used)
        if rho < -1 / (k - 1):
            # (1 - rho) I + rho 11ᵀ has the eigenvalue 1 + (k - 1) rho
            raise ParameterError(
                f"{where}: rho = {rho:g} is outside the valid range [{-1 / (k - 1):g}, 1] for a group of {k} parameters (not a correlation matrix)"
            )
        out[group] = rho
    for group, used in members.items():
        if group not in out:
            raise ParameterError(f"{source}: parameter {used[0]}: group = {group!r} has no [[correlation]] entry; add one with its rho in [-1, 1]")
    return tuple(out.items())


def uncertainty_from_dict(data: dict, source: str = "uncertainty") -> Uncertainty:
    """The :class:`Uncertainty` the parsed contents of an uncertainty file describe (see
    the module docstring; a ``source`` key, as :meth:`Uncertainty.to_dict` writes, is kept
    as the result's ``source``, the ``source`` argument otherwise). Every problem is a
    one-line :class:`ParameterError` that starts with ``source`` and names the field, the
    value and the valid range."""
    if not isinstance(data, dict):
        raise ParameterError(f"{source}: must be a table with [[parameter]] entries, got {type(data).__name__}")
    _check_keys(data, {"format", "fade", "parameter", "correlation", "about", "source"}, source)
    if "format" in data and data["format"] != UNCERTAINTY_FORMAT:
        raise ParameterError(f"{source}: format = {data['format']!r} is not {UNCERTAINTY_FORMAT!r}")
    fade = data.get("fade", True)
    if not isinstance(fade, bool):
        raise ParameterError(f"{source}: fade = {fade!r} must be true or false")
    for key in ("about", "source"):
        if key in data and not isinstance(data[key], str):
            raise ParameterError(f"{source}: {key} = {data[key]!r} must be text")
    entries = data.get("parameter")
    if not isinstance(entries, list) or not entries:
        raise ParameterError(f"{source}: parameter = {entries!r}: no uncertain parameters; add at least one [[parameter]] with a path and a spread or range")
    parameters = tuple(_spread(spec, i, source) for i, spec in enumerate(entries))
    seen = set()
    for s in parameters:
        if s.path in seen:
            raise ParameterError(f"{source}: parameter {s.path}: path = {s.path!r} is given twice; keep one [[parameter]] entry")
        seen.add(s.path)
    correlations = _correlations(data.get("correlation", []), parameters, source)
    return Uncertainty(parameters, correlations, fade, data.get("source", source))


def load_uncertainty(path: str | os.PathLike) -> Uncertainty:
    """Read an uncertainty file (``.toml`` or ``.json``; see the module docstring). A missing
    file, a syntax error or a bad entry is a one-line :class:`ParameterError` naming the file."""

    path = Path(path)
    fmt = data_file_format(path, "uncertainty file", ("toml", "json"), "an uncertainty file is .toml or .json")
    data = read_data_file(path, "uncertainty file", fmt, needs=4)
    try:
        return uncertainty_from_dict(data, f"uncertainty file {str(path)!r}")
    except ParameterError as e:
        raise ParameterError(file_message(str(e), str(path))) from None


def default_uncertainty() -> Uncertainty:
    """The built-in distribution (``clutchjax/data/uncertainty_default.toml``): the friction
    coefficients ±15 % together (rho = 1), the fan load ±10 %, the fan inertia ±5 %, the
    initial disc temperature 20–80 °C, all uniform, with the μ(T) fade."""
    return dataclasses.replace(load_uncertainty(DEFAULT_FILE), source="built-in default")


# ---- sampling -------------------------------------------------------------------------------


def _valid_bounds(r: dict) -> tuple[float, float]:
    """The valid range as closed bounds: an open end pulled in by a relative 1e-12."""
    scale = max(abs(r["lo"]), abs(r["hi"]))
    lo = r["lo"] + _OPEN_PULL * scale if r["lo_open"] else r["lo"]
    hi = r["hi"] - _OPEN_PULL * scale if r["hi_open"] else r["hi"]
    return lo, hi


def _normals(uncertainty: Uncertainty, rng: np.random.Generator, n: int) -> np.ndarray:
    """(n, m) standard normals: independent, except within a group, where they have the
    pairwise correlation of the group (rho = 1: one normal; rho = -1 (two members): one and
    its negative; else a Cholesky factor of the correlation matrix)."""
    z = rng.standard_normal((n, len(uncertainty.parameters)))
    groups = {}
    for j, s in enumerate(uncertainty.parameters):
        if s.group:
            groups.setdefault(s.group, []).append(j)
    for group, cols in groups.items():
        rho = uncertainty.rho(group)
        k = len(cols)
        if rho == 1.0:
            z[:, cols] = z[:, cols[:1]]
        elif rho == -1.0 and k == 2:
            z[:, cols[1]] = -z[:, cols[0]]
        else:
            corr = (1.0 - rho) * np.eye(k) + rho * np.ones((k, k))
            try:
                chol = np.linalg.cholesky(corr + _JITTER * np.eye(k))
            except np.linalg.LinAlgError:
                raise ParameterError(f"{uncertainty.source}: group {group!r}: rho = {rho:g} gives no correlation matrix for {k} parameters") from None
            z[:, cols] = z[:, cols] @ chol.T
    return z


def _marginal(s: Spread, nominal: float, r: dict, z: np.ndarray, source: str) -> np.ndarray:
    """The draws of one parameter from its standard normals ``z``: u = Φ(z), then the
    inverse CDF of its marginal, within the valid range ``r``."""
    from scipy.special import ndtr, ndtri

    lo, hi = _valid_bounds(r)
    if s.kind == "range":
        a, b = max(s.low, lo), min(s.high, hi)
    else:
        width = s.spread * abs(nominal) if s.kind == "relative" else s.spread
        if not width > 0:
            raise ParameterError(f"{source}: parameter {s.path}: a relative spread of the nominal {nominal:g} is zero; give kind = absolute or a range")
        if s.distribution == "uniform":
            a, b = max(nominal - width, lo), min(nominal + width, hi)
        else:
            # the nominal lies in the valid range (validated), so alpha <= 0 <= beta: no tail loses digits
            pa, pb = ndtr((lo - nominal) / width), ndtr((hi - nominal) / width)
            return np.clip(nominal + width * ndtri(pa + ndtr(z) * (pb - pa)), lo, hi)
    return np.clip(a + ndtr(z) * (b - a), a, b)


def sample_params(uncertainty: Uncertainty, params: Params, n: int, seed: int, stream: str = "train") -> tuple[Params, np.ndarray]:
    """``n`` draws of the uncertain parameters around ``params`` (the nominal values; one
    unbatched parameter set): ``(batched, draws)``. ``batched`` is ``params`` with each
    uncertain leaf an array of shape ``(n,)`` (every other leaf unchanged, and
    ``thermal.coupling = "two-way"`` when ``uncertainty.fade``), ready for ``jax.vmap``;
    ``draws`` the ``(n, len(uncertainty.parameters))`` float64 array of the same values in
    the fields' SI units, one column per parameter in order.

    The random stream is ``np.random.default_rng([seed, STREAMS[stream]])``: the same seed
    and stream give the same draws; ``"train"`` and ``"test"`` are independent streams.

    Raises:
        ParameterError: a bad ``n``, ``seed`` or ``stream``; ``params`` invalid or batched;
            a relative spread of a zero nominal; or a sampled set that :func:`validate`
            refuses (a cross-field rule), naming the field, the value and the range.
    """
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ParameterError(f"n = {n!r} must be a whole number >= 1 (the number of samples)")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ParameterError(f"seed = {seed!r} must be a whole number >= 0")
    if stream not in STREAMS:
        raise ParameterError(f"stream = {stream!r} must be one of {', '.join(STREAMS)}")
    validate(params)
    ranges = parameter_ranges()
    rng = np.random.default_rng([int(seed), STREAMS[stream]])
    z = _normals(uncertainty, rng, int(n))
    draws = np.empty_like(z)
    batched = params
    for j, s in enumerate(uncertainty.parameters):
        nominal = get_param(params, s.path)
        if not is_real_number(nominal):
            raise ParameterError(
                f"{uncertainty.source}: parameter {s.path}: the nominal {nominal!r} must be one number; sample around an unbatched parameter set"
            )
        draws[:, j] = _marginal(s, float(nominal), ranges[s.path], z[:, j], uncertainty.source)
        batched = set_param(batched, s.path, draws[:, j].copy())
    if uncertainty.fade:
        batched = set_param(batched, "thermal.coupling", "two-way")
    validate(batched)
    return batched, draws


def check_disjoint(a: np.ndarray, b: np.ndarray) -> None:
    """Refuse two sets of draws (``(n, m)`` arrays, e.g. training and held-out samples)
    that share a row: a :class:`ParameterError` naming the first pair of equal rows (a
    held-out sample must never be a training sample)."""
    a, b = np.atleast_2d(np.asarray(a, dtype=float)), np.atleast_2d(np.asarray(b, dtype=float))
    if a.shape[1:] != b.shape[1:]:
        raise ParameterError(f"draws of shapes {a.shape} and {b.shape} cannot be compared: they must have the same number of columns")
    rows = {tuple(row): i for i, row in enumerate(a.tolist())}
    for j, row in enumerate(b.tolist()):
        i = rows.get(tuple(row))
        if i is not None:
            shown = ", ".join(f"{v:g}" for v in row)
            raise ParameterError(f"sample {j} of the second set equals sample {i} of the first ({shown}); held-out samples must not be training samples")


def batch_axes(batched: Params, paths) -> Params:
    """``vmap``'s ``in_axes`` for a batch from :func:`sample_params` whose uncertain ``paths``
    ("subsystem.field") carry the batch axis (0); every other leaf is shared (None)."""

    def axis(key_path, _):
        name = ".".join(str(getattr(k, "name", k)) for k in key_path)
        return 0 if name in paths else None

    return jax.tree_util.tree_map_with_path(axis, batched)


def member(batched: Params, i: int) -> Params:
    """The ``i``-th sample of a batched parameter set (from :func:`sample_params`) as a plain
    one: every numeric, non-table field whose value is an array of one or more dimensions is
    indexed at ``i`` along its first axis (a NumPy value becomes a Python float); tables,
    choices and scalar leaves are kept. All batched fields must have the same length.

    Raises:
        ParameterError: batched fields of different lengths.
        IndexError: ``i`` outside the batch.
    """
    out, length = batched, None
    for path, r in parameter_ranges().items():
        if r["kind"] != "scalar":
            continue
        v = get_param(batched, path)
        if np.ndim(v) < 1:
            continue
        if length is None:
            length = (path, np.shape(v)[0])
        elif np.shape(v)[0] != length[1]:
            raise ParameterError(f"{path} has {np.shape(v)[0]} values but {length[0]} has {length[1]}: not one batch")
        out = set_param(out, path, float(v[i]) if isinstance(v, np.ndarray) else v[i])
    return out
