"""The search for the lightest clutch that meets a requirements file (``clutchjax design``).

For each friction-pair count N of the requirements (an enumeration), Adam (optax, on a cosine
decay) minimises over the bounded continuous variables (r1, r2, H_f, P_max: those the file
bounds) the exterior-penalty loss

    L(u) = f(x)/f(x_start) + w · Σ_k max(0, s_k − g_k(x))²

on a **surrogate** of the duty cycle (:data:`SURROGATE`: the same step and phases on a 21 × 7
grid), with f the objective (pack mass or inertia), g_k the relative margins of
:meth:`clutchjax.studies.design.DesignProblem.margins` and s_k a slack per requirement. Each
variable lives in its box through a logistic map, x = lo + (hi − lo)·σ(u); when both radii move,
r1's upper bound is min(hi, r2 − w_min), so the annulus never closes. The gradient is forward
mode (``jax.jacfwd``: at most four directions through the whole cycle; reverse mode would keep
every step of it).

The surrogate never decides. The lightest candidate that meets its slacked margins is
**re-simulated from scratch** on the full configuration (default: the paper's 401 × 61 grid),
for the nominal clutch and, with a ``[scatter]`` table, for ``samples`` clutches drawn from the
uncertainty (the "test" stream, held out from nothing the search saw); each requirement's
margin is then the (1 − quantile) quantile of its margins over those clutches. A design is
``verified`` only when every such margin is ≥ 0. Where one is not, the slack of each
requirement becomes the gap between the candidate's surrogate margin and its verified margin,
plus :attr:`DesignSettings.slack`, and the search runs again from the candidate (at most
:attr:`DesignSettings.rounds` rounds). What is returned says which requirement binds: the one
with the smallest verified margin.
"""

from __future__ import annotations

import dataclasses
import math
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from ..io.checkpoint import Checkpoint, run_identity
from ..model.config import SimConfig
from ..model.geometry import with_geometry
from ..model.params import ParameterError, Params, check_number, parameter_ranges
from .adam_fit import AdamFit, adam_steps, resume as resume_fit
from .cycle import Cycle, CycleConfig
from .design import LIMITS, MARGINS, DesignProblem
from .optim import cosine_adam
from .requirements import DESIGN_VARIABLES, Requirements
from .uncertainty import default_uncertainty, load_uncertainty, sample_params

__all__ = [
    "SURROGATE",
    "DesignSettings",
    "Candidate",
    "Verification",
    "DesignOutcome",
    "Searcher",
    "verify",
    "design_clutch",
    "pareto_front",
    "check_annulus",
    "FRONT_FACTORS",
]

SURROGATE = CycleConfig(sim=SimConfig(snapshot_times_s=(), n_radial=21, n_axial=7))
CHECKPOINT_KIND = "design-checkpoint"
# the radii's variable names, for the annulus coupling
_R1, _R2 = "radius_inner_m", "radius_outer_m"
INERTIA_SLACK = 0.02  # how far above its valid range's lower end a search keeps each inertia
# the front's wear lives, as factors of the chosen design's
FRONT_FACTORS = (1.6, 2.5, 4.0, 6.4, 10.0)


@dataclasses.dataclass(frozen=True)
class DesignSettings:
    """How the search runs (module docstring).

    Attributes:
        steps: Adam steps per friction-pair count and round, in [0, 10000].
        learning_rate: Adam's initial rate on the logistic variables u, in (0, 10].
        penalty_weight: w, in (0, 1e9].
        slack: the margin the surrogate aims for above each requirement's back-off, in [0, 1).
        rounds: re-simulation rounds, in [1, 10].
        min_width_m: the narrowest friction annulus r2 − r1 a search may reach [m], in (0, 0.1].
        seed: the scattered clutches' seed (the "test" stream), ≥ 0.
        checkpoint_every: Adam steps between checkpoints, ≥ 1.
        patience: steps without a relative improvement of 1e-4 before a search stops, ≥ 1.
        front_points: designs on the mass-against-life front beside the chosen one, in
            [0, len(FRONT_FACTORS)].
    """

    steps: int = 40
    learning_rate: float = 0.1
    penalty_weight: float = 300.0
    slack: float = 0.02
    rounds: int = 3
    min_width_m: float = 0.01
    seed: int = 0
    checkpoint_every: int = 5
    patience: int = 15
    front_points: int = 3

    def __post_init__(self):
        check_number("DesignSettings.steps", self.steps, 0, 10000, "", scalar=True, whole=True)
        check_number("DesignSettings.learning_rate", self.learning_rate, 0.0, 10.0, "", lo_open=True, scalar=True)
        check_number("DesignSettings.penalty_weight", self.penalty_weight, 0.0, 1e9, "", lo_open=True, scalar=True)
        check_number("DesignSettings.slack", self.slack, 0.0, 1.0, "", hi_open=True, scalar=True)
        check_number("DesignSettings.rounds", self.rounds, 1, 10, "", scalar=True, whole=True)
        check_number("DesignSettings.min_width_m", self.min_width_m, 0.0, 0.1, "m", lo_open=True, scalar=True)
        check_number("DesignSettings.seed", self.seed, 0, 2**31 - 1, "", scalar=True, whole=True)
        check_number("DesignSettings.checkpoint_every", self.checkpoint_every, 1, 10000, "", scalar=True, whole=True)
        check_number("DesignSettings.patience", self.patience, 1, 10000, "", scalar=True, whole=True)
        check_number("DesignSettings.front_points", self.front_points, 0, len(FRONT_FACTORS), "", scalar=True, whole=True)


@dataclasses.dataclass
class Candidate:
    """What a search returns: ``n_pairs``, the design ``values`` ({variable: SI value}), its
    ``surrogate_margins`` and ``objective`` on the surrogate, the loss ``history`` and the
    ``steps`` taken."""

    n_pairs: int
    values: dict
    surrogate_margins: dict
    objective: float
    history: list
    steps: int


@dataclasses.dataclass
class Verification:
    """A design re-simulated from scratch: ``n_pairs``, ``values``, the nominal clutch's
    ``metrics`` (a dict of floats and lists), each requirement's ``margins`` (at the quantile
    of the scattered clutches, or the nominal's without scatter), the nominal's
    ``nominal_margins``, ``verified`` (every margin ≥ 0), ``binding`` (the requirement with the
    smallest margin) and the ``samples`` it was verified over (0: the nominal only)."""

    n_pairs: int
    values: dict
    metrics: dict
    margins: dict
    nominal_margins: dict
    verified: bool
    binding: str
    samples: int


@dataclasses.dataclass
class DesignOutcome:
    """The result of :func:`design_clutch`: the ``chosen`` design's :class:`Verification`,
    every round's ``candidates`` (``[(round, Candidate), ...]``), the ``verifications`` in
    order, the starting clutch's ``start`` :class:`Verification`, the Pareto ``front`` (mass
    against wear life: :func:`pareto_front`) and the wall ``time_s``."""

    chosen: Verification
    candidates: list
    verifications: list
    start: Verification
    front: list
    time_s: float


def _variables(problem: DesignProblem):
    names = [v for v in DESIGN_VARIABLES if v in problem.requirements.bounds]
    lo = np.array([problem.requirements.bounds[v][0] for v in names], float)
    hi = np.array([problem.requirements.bounds[v][1] for v in names], float)
    return names, lo, hi


def start_values(problem: DesignProblem) -> dict:
    """The starting set's value of every bounded variable, moved into its bounds."""
    names, lo, hi = _variables(problem)
    own = own_values(problem)
    return {v: float(np.clip(own[v], lo[i], hi[i])) for i, v in enumerate(names)}


def inertia_margins(problem: DesignProblem, values: dict, n_pairs) -> tuple:
    """I/I_min − 1 of the driven and the driving side's inertia of a design, with I_min the
    lower end of the parameter's valid range (0.02 kg·m²: lighter sides push the shaft
    modes past the default driveline step): a search keeps both ≥ :data:`INERTIA_SLACK`."""
    p = with_geometry(problem.params, n_pairs=n_pairs, plates=problem.plates, **values)
    lo_2, lo_1 = (parameter_ranges()[f"clutch.{k}"]["lo"] for k in ("inertia_driven_kg_m2", "inertia_driving_kg_m2"))
    return p.clutch.inertia_driven_kg_m2 / lo_2 - 1.0, p.clutch.inertia_driving_kg_m2 / lo_1 - 1.0


def own_values(problem: DesignProblem) -> dict:
    """The starting set's own value of every bounded variable (inside its bounds or not)."""
    p = problem.params
    now = {_R1: p.clutch.radius_inner_m, _R2: p.clutch.radius_outer_m, "thickness_m": p.thermal.thickness_m, "pressure_max_Pa": p.clutch.pressure_max_Pa}
    return {v: float(now[v]) for v in _variables(problem)[0]}


def check_annulus(problem: DesignProblem, min_width_m: float) -> None:
    """Refuse bounds on r1 and r2 that cannot leave an annulus of ``min_width_m``."""
    b, p = problem.requirements.bounds, problem.params
    lo1 = b[_R1][0] if _R1 in b else float(p.clutch.radius_inner_m)
    lo2 = b[_R2][0] if _R2 in b else float(p.clutch.radius_outer_m)
    if lo2 - min_width_m <= lo1:
        raise ParameterError(
            f"{problem.requirements.source}: bounds: the smallest outer radius {lo2:g} m leaves no annulus of at least "
            f"{min_width_m:g} m above the smallest inner radius {lo1:g} m; valid: radius_outer_m low > radius_inner_m low + {min_width_m:g} m"
        )


def _to_values(u, names, lo, hi, problem: DesignProblem, min_width_m: float) -> dict:
    """x = lo + (hi − lo)·σ(u), with r1 bounded above by r2 − w_min (module docstring)."""
    s = jax.nn.sigmoid(u)
    out = {}
    for i, v in enumerate(names):
        if v != _R1:
            out[v] = lo[i] + (hi[i] - lo[i]) * s[i]
    if _R1 in names:
        i = names.index(_R1)
        r2 = out.get(_R2, problem.params.clutch.radius_outer_m)
        top = jnp.minimum(hi[i], r2 - min_width_m)
        out[_R1] = lo[i] + (top - lo[i]) * s[i]
    return out


def _to_u(values: dict, names, lo, hi, problem: DesignProblem, min_width_m: float) -> np.ndarray:
    u = []
    for i, v in enumerate(names):
        top = hi[i]
        if v == _R1:
            r2 = values.get(_R2, float(problem.params.clutch.radius_outer_m))
            top = min(hi[i], r2 - min_width_m)
        f = np.clip((values[v] - lo[i]) / (top - lo[i]), 1e-3, 1 - 1e-3)
        u.append(math.log(f / (1 - f)))
    return np.asarray(u, float)


def _floats(tree) -> dict:
    return {k: (float(v) if np.ndim(v) == 0 else [float(x) for x in np.ravel(v)]) for k, v in tree.items()}


class Searcher:
    """The searches of one surrogate ``problem``: one compiled loss and forward-mode gradient
    per friction-pair count, taking the slack, the requirements' numbers and the objective's
    scale as arguments, so that every round and every point of a front reuses it."""

    def __init__(self, problem: DesignProblem, settings: DesignSettings):
        self.problem, self.settings = problem, settings
        self.names, self.lo, self.hi = _variables(problem)
        if not self.names:
            raise ParameterError(f"{problem.requirements.source}: [bounds] names no continuous design variable; nothing to search")
        self._steps: dict = {}
        self._compiled: set = set()

    def share_compiled(self, other: "Searcher") -> None:
        """Use ``other``'s compiled losses (the same problem; other settings than the
        penalty weight and the annulus width may differ)."""
        if (
            other.problem is not self.problem
            or other.settings.penalty_weight != self.settings.penalty_weight
            or other.settings.min_width_m != self.settings.min_width_m
        ):
            raise ParameterError("share_compiled: the searchers must share the problem, the penalty weight and the annulus width")
        self._steps, self._compiled = other._steps, other._compiled

    def values(self, u) -> dict:
        """The design ``{variable: value}`` at the logistic variables ``u``."""
        return _to_values(u, self.names, jnp.asarray(self.lo), jnp.asarray(self.hi), self.problem, self.settings.min_width_m)

    def step_function(self, n_pairs: int):
        """``(u, slack, limits, f0) -> (loss, dloss/du, (margins, objective))`` for
        ``n_pairs``: one compiled program for every count (the count is an argument:
        :meth:`~clutchjax.studies.design.DesignProblem.evaluate_any_count`)."""
        if not self._steps:
            problem, w = self.problem, self.settings.penalty_weight

            def loss(u, s, limits, f0, n):
                values = self.values(u)
                m = problem.evaluate_any_count(values, n)
                g = problem.margins(m, limits)
                gv = jnp.stack([g[k] for k in MARGINS])
                obj = problem.objective(m)
                inside = jnp.stack(inertia_margins(problem, values, n))
                penalty = jnp.sum(jnp.maximum(s - gv, 0.0) ** 2) + jnp.sum(jnp.maximum(INERTIA_SLACK - inside, 0.0) ** 2)
                return obj / f0 + w * penalty, (gv, obj)

            def value_and_jac(u, s, limits, f0, n):
                # forward mode: at most four directions through the cycle (XLA shares the primal)
                jac, aux = jax.jacfwd(lambda x: loss(x, s, limits, f0, n), has_aux=True)(u)
                return loss(u, s, limits, f0, n)[0], jac, aux

            self._steps["all"] = jax.jit(value_and_jac)
        fn = self._steps["all"]
        n = jnp.asarray(float(n_pairs))
        return lambda u, s, limits, f0: fn(u, s, limits, f0, n)

    def search(self, n_pairs: int, slack: dict, start: dict, limits: dict | None = None, out=None, restart=False, log=print, label="") -> Candidate:
        """Adam on the exterior-penalty loss (module docstring) for ``n_pairs`` from the design
        ``start`` ({variable: value}), with ``slack`` ({requirement: s_k}) and ``limits``
        (default: the requirements'); the objective is scaled by the starting design's.
        Checkpointed to ``out/checkpoint_<label>.npz`` when ``out`` is given (resumed when it
        holds this search)."""
        problem, settings = self.problem, self.settings
        names, lo, hi, w = self.names, self.lo, self.hi, settings.min_width_m
        limits = problem.limits() if limits is None else {k: float(limits[k]) for k in LIMITS}
        f0 = float(problem.objective(problem.evaluate(start, n_pairs)))
        s_vec = jnp.asarray([slack[k] for k in MARGINS])
        lim = {k: jnp.asarray(v) for k, v in limits.items()}
        step_fn = self.step_function(int(n_pairs))
        opt = cosine_adam(settings.learning_rate, max(settings.steps, 1))
        u0 = jnp.asarray(_to_u(start, names, lo, hi, problem, w))
        fit = AdamFit(u0, opt.init(u0), u0)
        ckpt = None
        if out is not None:
            ident = run_identity(
                design_search=label,
                n_pairs=int(n_pairs),
                slack=[float(slack[k]) for k in MARGINS],
                limits=limits,
                start=dict(start),
                settings=settings,
                requirements=problem.requirements,
                params=problem.params,
                plates=problem.plates,
                config=problem.config,
                schedule=problem.schedule,
            )
            ckpt = Checkpoint(Path(out) / f"checkpoint_{label}.npz", CHECKPOINT_KIND, ident)
            resume_fit(fit, ckpt, restart, log)

        def step(u):
            value, grad, (gv, obj) = step_fn(u, s_vec, lim, f0)
            value = float(value)
            if not math.isfinite(value) or not np.all(np.isfinite(np.asarray(grad))):
                raise ParameterError(f"design search {label}: the loss or its gradient became non-finite at step {fit.step}; try a smaller learning_rate")
            g = dict(zip(MARGINS, np.asarray(gv).tolist()))
            worst = min(g, key=g.get)
            return value, grad, f"  {problem.requirements.objective} {float(obj):.4g}  worst margin {worst} {g[worst]:+.3f}"

        if fit.step < settings.steps and not self._compiled:
            log(f"{label}: compiling the cycle's loss and its forward-mode gradient ({len(names)} variables; one program for every N)...")
            self._compiled.add("all")
        save = None if ckpt is None else (lambda _: ckpt.save(fit.state, **fit.arrays()))
        adam_steps(fit, step, opt, settings.steps, settings.checkpoint_every, settings.patience, save, log, name=f"{label} loss", spec=".5f")
        # the best point's own margins (a step's are those of the iterate before its update)
        _, _, (gv, obj) = step_fn(fit.best_u, s_vec, lim, f0)
        values = {k: float(v) for k, v in self.values(fit.best_u).items()}
        return Candidate(int(n_pairs), values, dict(zip(MARGINS, np.asarray(gv).tolist())), float(obj), list(fit.history), fit.step)


def scattered(requirements: Requirements, params: Params, seed: int):
    """The scattered clutches of ``requirements`` (``(batched params, paths)``), or
    ``(None, ())`` without a ``[scatter]`` table: ``samples`` draws of the "test" stream."""
    if requirements.uncertainty_file is None:
        return None, ()
    unc = default_uncertainty() if requirements.uncertainty_file == "built-in" else load_uncertainty(requirements.uncertainty_file)
    batched, _ = sample_params(unc, params, requirements.samples, seed, stream="test")
    return batched, unc.paths


def verify(problem: DesignProblem, values: dict, n_pairs: int, batched=None, paths=(), log=print) -> Verification:
    """``values`` with ``n_pairs`` re-simulated on ``problem``'s configuration (the full one):
    the nominal clutch, and the scattered clutches ``batched`` (from :func:`scattered`) at the
    requirements' quantile (module docstring)."""
    t0 = time.perf_counter()
    refused = None
    try:  # the design's own parameters, validated as every command validates a set (ranges, the step)
        Cycle(problem.params_for(values, n_pairs), problem.schedule, problem.config)
    except ParameterError as e:
        refused = str(e)
    nominal = problem.evaluate(values, n_pairs)
    g_nom = {k: float(v) for k, v in problem.margins(nominal).items()}
    margins, samples = dict(g_nom), 0
    if batched is not None:
        g = problem.scattered_margins(values, n_pairs, batched, paths)
        q = 1.0 - problem.requirements.quantile
        margins = {k: float(jnp.quantile(g[k], q)) for k in MARGINS}
        samples = int(np.shape(g[MARGINS[0]])[0])
    metrics = _floats({f.name: np.asarray(getattr(nominal, f.name)) for f in dataclasses.fields(nominal)})
    binding = min(margins, key=margins.get)
    ok = all(v >= 0.0 for v in margins.values()) and refused is None
    if refused is not None:
        binding = f"parameter range ({refused})"
    log(
        f"re-simulated N = {n_pairs} ({', '.join(f'{k} {v:.5g}' for k, v in values.items())}): "
        f"{problem.requirements.objective} {float(problem.objective(nominal)):.4g}, margins "
        + ", ".join(f"{k} {v:+.3f}" for k, v in margins.items())
        + f" ({'verified' if ok else 'NOT verified: ' + binding}; {time.perf_counter() - t0:.0f} s)"
    )
    return Verification(int(n_pairs), dict(values), metrics, margins, g_nom, ok, binding, samples)


def design_clutch(
    requirements: Requirements,
    params: Params | None = None,
    settings: DesignSettings | None = None,
    config: CycleConfig | None = None,
    surrogate: CycleConfig = SURROGATE,
    out=None,
    restart: bool = False,
    log=print,
    schedule=None,
) -> DesignOutcome:
    """The lightest design (module docstring) for ``requirements``, starting from ``params``
    (default: the built-in set), verified on ``config`` (default: the paper's grid), searched
    on ``surrogate``; checkpoints under ``out``."""
    t0 = time.perf_counter()
    settings = DesignSettings() if settings is None else settings
    if not isinstance(settings, DesignSettings):
        raise ParameterError(f"settings must be a clutchjax DesignSettings, got {type(settings).__name__}")
    cheap = DesignProblem(requirements, params, surrogate, schedule=schedule)
    full = DesignProblem(requirements, cheap.params, config, schedule=cheap.schedule)
    check_annulus(cheap, settings.min_width_m)
    if out is not None:
        Path(out).mkdir(parents=True, exist_ok=True)
    batched, paths = scattered(requirements, cheap.params, settings.seed)
    start = start_values(cheap)
    log(f"the starting clutch ({requirements.samples if batched is not None else 0} scattered clutches):")
    n_start = int(cheap.params.clutch.n_pairs)
    start_check = verify(full, own_values(full), n_start, batched, paths, log)
    slack = {k: settings.slack for k in MARGINS}
    searcher = Searcher(cheap, settings)
    candidates, verifications = [], []
    best = None
    points = {n: dict(start) for n in requirements.n_pairs}
    for r in range(1, settings.rounds + 1):
        found = []
        for n in requirements.n_pairs:
            c = searcher.search(n, slack, points[n], None, out, restart, log, label=f"round{r}_N{n}")
            candidates.append((r, c))
            points[n] = c.values
            found.append(c)
        meets = [c for c in found if all(c.surrogate_margins[k] >= slack[k] - 0.5 * settings.slack for k in MARGINS)]
        pick = min(meets, key=lambda c: c.objective) if meets else max(found, key=lambda c: min(c.surrogate_margins[k] - slack[k] for k in MARGINS))
        v = verify(full, pick.values, pick.n_pairs, batched, paths, log)
        verifications.append(v)
        if v.verified and (best is None or _objective(v, requirements) < _objective(best, requirements)):
            best = v
        if v.verified:
            break
        # back off: aim the surrogate above each requirement by what the re-simulation lost
        slack = {k: max(slack[k], pick.surrogate_margins[k] - v.margins[k] + settings.slack) for k in MARGINS}
        log(f"round {r}: not verified ({v.binding} {v.margins[v.binding]:+.3f}); slack now " + ", ".join(f"{k} {s:.3f}" for k, s in slack.items()))
    chosen = best if best is not None else min(verifications, key=lambda v: -v.margins[v.binding])
    front = []
    if settings.front_points:
        front = pareto_front(searcher, full, chosen, slack, settings, out, restart, log)
    return DesignOutcome(chosen, candidates, verifications, start_check, front, time.perf_counter() - t0)


def pareto_front(
    searcher: Searcher, full: DesignProblem, chosen: Verification, slack: dict, settings: DesignSettings, out=None, restart=False, log=print
) -> list:
    """Designs of the chosen friction-pair count for longer wear lives: for each factor f of
    :data:`FRONT_FACTORS` (the first ``settings.front_points``), the search with the wear-life
    requirement f × the chosen design's life, started from the chosen design (half the
    steps), each point re-simulated for the nominal clutch on ``full``'s configuration. Returns
    ``[Verification, ...]`` (their ``margins`` against the file's requirements)."""
    life = chosen.metrics["engagements_to_wear_limit"]
    points = []
    half = dataclasses.replace(settings, steps=max(settings.steps // 2, 1))
    front_searcher = Searcher(searcher.problem, half)
    front_searcher.share_compiled(searcher)
    for j, factor in enumerate(FRONT_FACTORS[: settings.front_points]):
        limits = {**searcher.problem.limits(), "wear_life_engagements": factor * life}
        log(f"front point {j + 1}/{settings.front_points}: a wear life of {factor * life:.0f} engagements ({factor:g} x the chosen design's)")
        c = front_searcher.search(chosen.n_pairs, slack, chosen.values, limits, out, restart, log, label=f"front{j + 1}")
        points.append(verify(full, c.values, c.n_pairs, None, (), log))
    return points


def _objective(v: Verification, requirements: Requirements) -> float:
    return v.metrics["mass_kg"] if requirements.objective == "mass" else v.metrics["inertia_kg_m2"]
