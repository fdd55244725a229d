"""The paper refitted with stated uncertainties: the 13 free parameters of the paper
calibration fitted to the paper's numbers by χ² in σ units, with the Laplace posterior.

    python -m optimize.refit [--out DIR] [--steps N] [--lm N] [--restart] [--posterior-only] [--report-only]

fits :func:`clutchjax.studies.paper.paper_free` (the bounds of :data:`clutchjax.studies.paper.PAPER_FREE`)
to :func:`clutchjax.studies.paper.paper_targets` (every reported number with a σ from
:data:`clutchjax.studies.paper.PAPER_SIGMA`: printed digits and a model-form floor in quadrature,
"about" wider, undefined, contradicted, redundant and piecewise-constant numbers shown, not
fitted), starting from the package's default parameters (the old fit: weighted relative
residuals), on the fit grid :data:`clutchjax.studies.calibration.FIT_CONFIG` (101 × 61), by
:func:`clutchjax.studies.calibration.fit_targets`: ``--steps`` Adam steps (checkpointed in DIR every 5
steps; a rerun resumes, ``--restart`` starts afresh), then ``--lm`` Levenberg–Marquardt
iterations and the Laplace posterior at the optimum.

The old set (the defaults) and the new one are then both evaluated on the default 401 × 61
grid for every one of the paper's numbers, fitted or not. Outputs in DIR (default
``optimize/results/refit_sigma``), each written atomically: ``calibrated.toml`` (the new set),
``posterior.json``, ``report.json`` (the fit's report and the comparison) and ``report.md``.
``--posterior-only`` recomputes the posterior of DIR/calibrated.toml with the current library
(one Jacobian, no fit); ``--report-only`` rewrites report.md from report.json without simulating. The package's
default parameters are not changed.
"""

from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path

import jax
import numpy as np

__all__ = ["DEFAULT_OUT", "refit", "compare", "report_markdown", "main"]

DEFAULT_OUT = Path(__file__).resolve().parent / "results" / "refit_sigma"


def compare(old_rows, new_rows) -> list[dict]:
    """One row per reported number (all of :data:`clutchjax.studies.paper.TARGETS`): the paper's value,
    its σ and reason, the old and new values (default grid) with their errors [%] and
    normalised residuals (ours − paper)/σ, whether it is fitted and whether the new value
    lies outside the ±2σ band."""
    from clutchjax.studies import paper

    rows = []
    for t, o, n in zip(paper.TARGETS, old_rows, new_rows):
        assert (o["case"], o["key"]) == (n["case"], n["key"]) == (t.case, t.key)
        rule = paper.PAPER_SIGMA[(t.case, t.key)]
        sigma = rule.sigma(t.paper)

        def z(v, paper_value=t.paper, sigma=sigma):
            return None if sigma is None else (v - paper_value) / sigma

        rows.append(
            {
                "case": t.case,
                "key": t.key,
                "label": t.label,
                "unit": t.unit,
                "paper": t.paper,
                "sigma": sigma,
                "rel_sigma_pct": None if sigma is None else 100 * sigma / abs(t.paper),
                "rule": rule.rule,
                "reason": rule.reason,
                "fitted": rule.fitted,
                "old": o["ours"],
                "old_error_pct": o["error_pct"],
                "old_z": z(o["ours"]),
                "new": n["ours"],
                "new_error_pct": n["error_pct"],
                "new_z": z(n["ours"]),
                "outside_2sigma": None if sigma is None else bool(abs(z(n["ours"])) > 2),
            }
        )
    return rows


def fixed_one_std(report, fixed="thermal.specific_heat_J_kg_K") -> dict:
    """Each free parameter's posterior std with ``fixed`` held at its value (so that, for the
    default, the density stands for the product ρ·c, the only way ρ and c enter the heat
    equation), from the report's singular values and combinations: the relative Fisher
    information V·diag(s²)·Vᵀ less ``fixed``'s row and column, inverted. Also each one's
    conditional std (all others held): 1/√F_jj. Both in SI units; None where not finite."""
    paths = list(report["free"])
    s = np.asarray(report["singular_values"], dtype=float)
    vt = np.asarray([[c[p] for p in paths] for c in report["combinations"]], dtype=float)
    theta = np.asarray([report["free"][p]["value"] for p in paths], dtype=float)
    scale = np.abs(theta)
    fisher = vt.T @ np.diag(s**2) @ vt
    keep = [i for i, p in enumerate(paths) if p != fixed]
    out = {"fixed": fixed, "std": {}, "conditional_std": {}}
    sub = fisher[np.ix_(keep, keep)]
    try:
        cov = np.linalg.inv(sub)
        cond = float(np.linalg.cond(sub))
    except np.linalg.LinAlgError:
        cov, cond = np.full_like(sub, np.inf), math.inf
    out["condition_number"] = cond
    for k, i in enumerate(keep):
        v = cov[k, k]
        out["std"][paths[i]] = float(math.sqrt(v) * scale[i]) if math.isfinite(v) and v > 0 else None
    for i, p in enumerate(paths):
        out["conditional_std"][p] = float(scale[i] / math.sqrt(fisher[i, i])) if fisher[i, i] > 0 else None
    return out


def _summary(rows, key):
    errs = np.array([abs(r[key]) for r in rows])
    worst = rows[int(np.argmax(errs))]
    return {
        "n": int(errs.size),
        "median_abs_error_pct": float(np.median(errs)),
        "worst_abs_error_pct": float(errs.max()),
        "worst": f"{worst['case']} {worst['label']}",
    }


def _chi2(rows, key):
    fitted = [r for r in rows if r["fitted"]]
    return float(sum(r[key] ** 2 for r in fitted))


def refit(out=DEFAULT_OUT, steps: int = 60, lm: int = 10, restart: bool = False, lr: float = 0.05, log=print) -> dict:
    """Run (or resume) the refit and write its outputs into ``out``; returns the report dict."""
    import clutchjax as cj
    from clutchjax.studies import calibration, paper
    from clutchjax.studies.posterior import save_posterior

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    base = cj.default_params()
    targets = paper.paper_targets(base)
    free = paper.paper_free()
    config = calibration.FIT_CONFIG
    log(
        f"refit: {len(free)} free parameters, {len(targets.measured)} fitted numbers over {len(targets.cases)} cases, "
        f"fit grid {config.n_radial} × {config.n_axial}"
    )
    t0 = time.perf_counter()
    fit = calibration.fit_targets(targets, free, base, config, steps=steps, lr=lr, lm_iterations=lm, out=out, restart=restart, checkpoint_every=5, log=log)
    fit_s = time.perf_counter() - t0
    log(f"fit done in {fit_s:.0f} s; evaluating the old and new sets on the default grid")
    t1 = time.perf_counter()
    old_rows = calibration.evaluate(base)
    new_rows = calibration.evaluate(fit.params)
    eval_s = time.perf_counter() - t1
    rows = compare(old_rows, new_rows)
    fitted = [r for r in rows if r["fitted"]]
    report = fit.report()
    dof = report["dof"]
    report["comparison"] = {
        "fit_grid": [config.n_radial, config.n_axial],
        "evaluation_grid": [401, 61],
        "dt_s": config.dt_s,
        "steps_requested": steps,
        "lm_requested": lm,
        "lr": lr,
        "fit_seconds": fit_s,
        "evaluation_seconds": eval_s,
        "chi2_start_fit_grid": fit.history[0] if fit.history else None,
        "chi2_old_default_grid": _chi2(rows, "old_z"),
        "chi2_new_default_grid": _chi2(rows, "new_z"),
        "chi2_per_dof_new_fit_grid": report["chi2"] / dof if dof > 0 else None,
        "old_fitted": _summary(fitted, "old_error_pct"),
        "new_fitted": _summary(fitted, "new_error_pct"),
        "old_all": _summary(rows, "old_error_pct"),
        "new_all": _summary(rows, "new_error_pct"),
        "outside_2sigma_new": [f"{r['case']} {r['label']}" for r in rows if r["outside_2sigma"]],
        "outside_2sigma_new_fitted": [f"{r['case']} {r['label']}" for r in fitted if r["outside_2sigma"]],
        "old_params": {f.path: float(cj.get_param(base, f.path)) for f in free},
        "rows": rows,
    }
    report["comparison"]["rho_c_as_one"] = fixed_one_std(report)
    from clutchjax.io.files import json_ready

    cj.save_params(fit.params, out / "calibrated.toml")
    save_posterior(fit.posterior, out / "posterior.json")
    cj.atomic_write_text(out / "report.json", json.dumps(json_ready(report), indent=2, allow_nan=False) + "\n")
    cj.atomic_write_text(out / "report.md", report_markdown(report))
    log(f"wrote {out / 'calibrated.toml'}, {out / 'posterior.json'}, {out / 'report.json'}, {out / 'report.md'}")
    return report


def _g(x, digits=4):
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "–"
    return f"{x:.{digits}g}"


def _pct(x):
    return "–" if x is None else f"{x:+.1f} %"


def _z(x):
    return "–" if x is None else f"{x:+.2f}"


def report_markdown(report) -> str:
    """The refit's report as Markdown."""
    c = report["comparison"]
    dof = report["dof"]
    of, nf = c["old_fitted"], c["new_fitted"]
    lines = [
        "# The paper refitted with stated uncertainties",
        "",
        f"χ² = Σ((model − paper)/σ)² over the {of['n']} fitted numbers, {len(report['free'])} free parameters, dof = {dof}. "
        f"Fit: {report['adam_steps']} Adam steps + {report['lm_iterations']} Levenberg–Marquardt iterations on the fit grid "
        f"{c['fit_grid'][0]} × {c['fit_grid'][1]} (dt = {c['dt_s']:g} s), {c['fit_seconds']:.0f} s; "
        f"everything below on the default {c['evaluation_grid'][0]} × {c['evaluation_grid'][1]} grid unless stated.",
        "",
        f"- χ² on the fit grid: start (old set) {_g(c['chi2_start_fit_grid'], 5)}, end {report['chi2']:.5g} (χ²/dof = {_g(c['chi2_per_dof_new_fit_grid'], 4)})",
        f"- χ² on the default grid: old {c['chi2_old_default_grid']:.5g}, new {c['chi2_new_default_grid']:.5g} "
        f"(χ²/dof {c['chi2_old_default_grid'] / dof:.3g} → {c['chi2_new_default_grid'] / dof:.3g})"
        if dof > 0
        else "",
        f"- fitted numbers, |error|: old median {of['median_abs_error_pct']:.1f} %, worst {of['worst_abs_error_pct']:.1f} % ({of['worst']}); "
        f"new median {nf['median_abs_error_pct']:.1f} %, worst {nf['worst_abs_error_pct']:.1f} % ({nf['worst']})",
        f"- all {c['old_all']['n']} numbers, |error|: old median {c['old_all']['median_abs_error_pct']:.1f} %, "
        f"worst {c['old_all']['worst_abs_error_pct']:.1f} %; new median {c['new_all']['median_abs_error_pct']:.1f} %, "
        f"worst {c['new_all']['worst_abs_error_pct']:.1f} %",
        "",
        "## Every number the paper reports",
        "",
        "z = (ours − paper)/σ. Fitted: in χ²; the others are shown with the reason they are not fitted.",
        "",
        "| case | quantity | unit | paper | σ | σ/paper | rule | old | old error | old z | new | new error | new z | fitted | reason for σ |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in c["rows"]:
        flag = " **(outside ±2σ)**" if r["outside_2sigma"] else ""
        lines.append(
            f"| {r['case']} | {r['label']} | {r['unit']} | {r['paper']:.6g} | {_g(r['sigma'], 3)} | "
            f"{'–' if r['rel_sigma_pct'] is None else format(r['rel_sigma_pct'], '.2g') + ' %'} | {r['rule']} | "
            f"{_g(r['old'])} | {_pct(r['old_error_pct'])} | {_z(r['old_z'])} | {_g(r['new'])} | {_pct(r['new_error_pct'])} | "
            f"{_z(r['new_z'])}{flag} | {'yes' if r['fitted'] else 'no'} | {r['reason']} |"
        )
    lines += [
        "",
        "## Free parameters, old → new",
        "",
        "Posterior std: Laplace (Gauss–Newton) at the optimum; at a bound it is not meaningful."
        + (f" Posterior {c['posterior_recomputed']}." if c.get("posterior_recomputed") else ""),
        "",
        "ρ and c enter the heat equation only as ρ·c, so the full posterior has an unbounded direction (ρ − c): their stds are "
        "infinite (–). The next column holds c at its value (ρ then stands for ρ·c); the last one is each parameter's std with "
        "all the others held (1/√F_jj).",
        "",
        "| parameter | old (default set) | new | posterior std | std, c held (ρ for ρ·c) | std/new, c held | conditional std | at bound | bounds | why |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    red = c.get("rho_c_as_one", {"std": {}, "conditional_std": {}})
    for path, f in report["free"].items():
        std, rstd, cstd = f["std"], red["std"].get(path), red["conditional_std"].get(path)
        rel = "–" if rstd is None or f["value"] == 0 else f"{100 * rstd / abs(f['value']):.3g} %"
        lines.append(
            f"| `{path}` | {c['old_params'][path]:.5g} | {f['value']:.5g} | {_g(std, 3)} | {_g(rstd, 3)} | {rel} | {_g(cstd, 3)} | "
            f"{'**yes**' if f['at_bound'] else 'no'} | [{f['lower']:g}, {f['upper']:g}] | {f['why']} |"
        )
    lines += ["", "## Identifiability", "", "```", *report["identifiability"], "```", "", "## The paper's numbers outside their ±2σ bands (new fit)", ""]
    outside = [r for r in c["rows"] if r["outside_2sigma"]]
    if not outside:
        lines.append("None.")
    for r in outside:
        lines.append(
            f"- {r['case']} {r['label']}: paper {r['paper']:.6g}, new {r['new']:.5g} {r['unit']} (z = {r['new_z']:+.2f}; "
            f"{'fitted' if r['fitted'] else 'not fitted'}: {r['reason']})"
        )
    lines.append("")
    return "\n".join(lines)


def _parser():
    from clutchjax import cli

    ap = cli.Parser(prog="python -m optimize.refit", description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT)
    ap.add_argument("--steps", type=int, default=60, help="Adam steps (default 60)")
    ap.add_argument("--lm", type=int, default=10, help="Levenberg–Marquardt iterations (default 10)")
    ap.add_argument("--lr", type=float, default=0.05)
    ap.add_argument("--restart", action="store_true")
    ap.add_argument(
        "--posterior-only", action="store_true", help="recompute the posterior of DIR/calibrated.toml with the current library (one Jacobian), no fit"
    )
    ap.add_argument("--report-only", action="store_true", help="rewrite report.md (and the derived parts of report.json) from DIR/report.json; no simulation")
    return ap


def recompute_posterior(out, log=print) -> dict:
    """The Laplace posterior and identifiability of the fitted set in ``out/calibrated.toml``
    recomputed with the current library (one Jacobian on the fit grid, no fit), written into
    ``out/posterior.json``, ``out/report.json`` and ``out/report.md`` (the comparison is kept)."""
    import jax.numpy as jnp

    import clutchjax as cj
    from clutchjax.studies import calibration, paper
    from clutchjax.io.files import json_ready, load_params
    from clutchjax.studies.posterior import Posterior, laplace, save_posterior

    out = Path(out)
    old = json.loads((out / "report.json").read_text(encoding="utf-8"))
    base = cj.default_params()
    targets = paper.paper_targets(base)
    free = paper.paper_free()
    fitted = load_params(out / "calibrated.toml")
    theta = np.array([float(cj.get_param(fitted, f.path)) for f in free])
    values = jnp.asarray([m.value for m in targets.measured])
    sigmas = jnp.asarray([m.sigma for m in targets.measured])
    t0 = time.perf_counter()
    _, jac = calibration.compile_fit(base, free, targets, calibration.FIT_CONFIG)
    r, j = (np.asarray(x) for x in jac(jnp.asarray(theta), values, sigmas))
    log(f"Jacobian at the fitted set in {time.perf_counter() - t0:.0f} s; chi2 {float(r @ r):.6g}")
    n = len(targets.measured)
    analysis = laplace(j, r, theta, free, n)
    summary = {k: analysis[k] for k in ("chi2", "dof", "condition_number", "identifiable", "singular_values")} | {"targets": targets.source, "n_targets": n}
    post = Posterior(free, theta, analysis["cov"], fitted, summary)
    fit = calibration.TargetFit(fitted, post, analysis, old["residuals"], old["chi2_history"], old["adam_steps"], old["lm_iterations"], targets, free)
    report = fit.report() | {"comparison": old["comparison"]}
    report["comparison"]["rho_c_as_one"] = fixed_one_std(report)
    report["comparison"]["posterior_recomputed"] = "with the current clutchjax.studies.posterior.laplace at the fitted set (python -m optimize.refit --posterior-only)"
    save_posterior(post, out / "posterior.json")
    cj.atomic_write_text(out / "report.json", json.dumps(json_ready(report), indent=2, allow_nan=False) + "\n")
    cj.atomic_write_text(out / "report.md", report_markdown(report))
    return report


def rewrite_report(out) -> dict:
    """Recompute the derived parts of ``out/report.json`` (no simulation) and rewrite it and
    ``out/report.md``."""
    import clutchjax as cj
    from clutchjax.io.files import json_ready

    out = Path(out)
    report = json.loads((out / "report.json").read_text(encoding="utf-8"))
    report["comparison"]["rho_c_as_one"] = fixed_one_std(report)
    cj.atomic_write_text(out / "report.json", json.dumps(json_ready(report), indent=2, allow_nan=False) + "\n")
    cj.atomic_write_text(out / "report.md", report_markdown(report))
    return report


def main(argv=None) -> int:
    """The study from the command line (``argv``, default ``sys.argv[1:]``): exit status 0,
    2 for bad input (one line), 130 when interrupted."""
    jax.config.update("jax_enable_x64", True)
    from clutchjax import cli

    def body():
        a = _parser().parse_args(argv)
        if a.report_only:
            rewrite_report(a.out)
            print((Path(a.out) / "report.md").read_text())
            return 0
        cli.enable_cache()
        if a.posterior_only:
            recompute_posterior(a.out, log=lambda m: print(m, file=sys.stderr, flush=True))
            print((Path(a.out) / "report.md").read_text())
            return 0
        t0 = time.perf_counter()
        refit(a.out, a.steps, a.lm, a.restart, a.lr, log=lambda m: print(m, file=sys.stderr, flush=True))
        print(f"total {time.perf_counter() - t0:.0f} s", file=sys.stderr)
        print((Path(a.out) / "report.md").read_text())
        return 0

    prog = "python -m optimize.refit"
    return cli.guarded(body, prog, f"{prog}: interrupted ({cli.RESUME_FROM_CHECKPOINT})")


if __name__ == "__main__":
    sys.exit(main())
