"""What a calibration to measured targets leaves on disk, and its figure.

:func:`write_fit` writes into a folder, each file atomically: ``calibrated.toml`` (the
fitted parameter set, loadable by ``--params``), ``posterior.json`` (the Laplace posterior,
for ``clutchjax sweep --posterior``), ``report.json`` (:meth:`TargetFit.report`),
``report.md`` (the same, for people) and ``fit.png`` (normalised residuals, the correlation
matrix and the singular values).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ..io.files import atomic_save_figure, atomic_write_text, save_params  # noqa: E402
from ..studies.posterior import POOR_REL_STD, chi2_p_value, save_posterior  # noqa: E402
from ..io.files import json_ready

__all__ = ["FIT_FILES", "write_fit", "report_markdown", "fit_figure"]

FIT_FILES = ("calibrated.toml", "posterior.json", "report.json", "report.md", "fit.png")


def _fmt(x, spec=".5g"):
    return "n/a" if x is None or (isinstance(x, float) and not math.isfinite(x)) else format(x, spec)


def report_markdown(report: dict) -> str:
    """The fit as Markdown: χ², the free parameters with their posterior std, the
    identifiability statement, and every target with its normalised residual."""
    p = chi2_p_value(report["chi2"], report["dof"])
    fit_text = " (no spare degrees of freedom)"
    if p is not None:
        fit_text = f" (χ²/dof = {report['chi2'] / report['dof']:.3g}; P(χ² ≥ this | model and σ right) = {p:.3g})"
    lines = [
        "# Calibration to measured targets",
        "",
        f"Targets: {report.get('targets', '')}. χ² = {report['chi2']:.4g} (the data's terms"
        + (f"; with the priors' terms {report['chi2_with_priors']:.4g}" if report.get("chi2_with_priors") != report["chi2"] else "")
        + f") with {report['dof']} degrees of freedom"
        + fit_text
        + f"; {report['adam_steps']} Adam steps, {report['lm_iterations']} Levenberg–Marquardt iterations.",
        "",
        ("The fit converged" if report.get("converged") else "**The fit did not converge**")
        + f" ({report.get('convergence', 'no convergence test recorded')}).",
        "",
        "| free parameter | fitted | posterior std | bounds | at a bound | prior | bounds from |",
        "|---|---|---|---|---|---|---|",
    ]
    for path, f in report["free"].items():
        prior = "none" if f["prior"] is None else f"{f['prior']['mean']:g} ± {f['prior']['sigma']:g}"
        bound = "YES" if f["at_bound"] else "no"
        lines.append(f"| `{path}` | {f['value']:.6g} | {_fmt(f['std'], '.3g')} | [{f['lower']:g}, {f['upper']:g}] | {bound} | {prior} | {f['why']} |")
    lines += ["", report["fit_quality"], "", "## What the data determine", "", *[f"    {line}" for line in report["identifiability"]], ""]
    lines += [
        f"A combination is *poorly determined* when its relative std exceeds {POOR_REL_STD:.0%}. The std of a parameter at a bound is not meaningful.",
        "",
        "## Targets",
        "",
        "| case | metric | measured | σ | model | (model − measured)/σ | note |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in report["residuals"]:
        z = r["normalised_residual"]
        lines.append(f"| {r['case']} | {r['metric']} [{r['unit']}] | {r['value']:.6g} | {r['sigma']:.3g} | {r['model']:.6g} | {z:+.2f} | {r['note']} |")
    return "\n".join(lines) + "\n"


def fit_figure(report: dict, path):
    """Three panels: each target's normalised residual (with the ±1 and ±2 bands), the
    posterior correlation matrix of the free parameters, and the relative std of each
    parameter combination (1/singular value; above the dashed line: poorly determined)."""
    paths = list(report["free"])
    short = [p.split(".")[-1] for p in paths]
    n = len(paths)
    fig, ax = plt.subplots(1, 3, figsize=(16, 4.8), gridspec_kw={"width_ratios": [1.4, 1, 1]})
    res = report["residuals"]
    z = np.array([r["normalised_residual"] for r in res])
    y = np.arange(len(res))
    ax[0].axvspan(-2, 2, color="0.92")
    ax[0].axvspan(-1, 1, color="0.82")
    ax[0].barh(y, z, color=np.where(np.abs(z) > 2, "tab:red", "tab:blue"))
    ax[0].set_yticks(y, [f"{r['case']}: {r['metric']}" for r in res], fontsize=7)
    ax[0].invert_yaxis()
    ax[0].set(xlabel="(model − measured) / σ", title=f"normalised residuals; χ² = {report['chi2']:.3g}, dof = {report['dof']}")
    corr = np.array([[np.nan if report["correlation"][p][q] is None else report["correlation"][p][q] for q in paths] for p in paths])
    im = ax[1].imshow(corr, vmin=-1, vmax=1, cmap="RdBu_r")
    for i in range(n):
        for j in range(n):
            dark = np.isfinite(corr[i, j]) and abs(corr[i, j]) > 0.6
            text = "∞" if not np.isfinite(corr[i, j]) else f"{corr[i, j]:.2f}"
            ax[1].text(j, i, text, ha="center", va="center", fontsize=7 if n > 6 else 9, color="white" if dark else "black")
    ax[1].set_xticks(range(n), short, rotation=60, ha="right", fontsize=7)
    ax[1].set_yticks(range(n), short, fontsize=7)
    fig.colorbar(im, ax=ax[1], fraction=0.046, pad=0.04, label="posterior correlation [-]")
    ax[1].set_title("posterior correlation" + ("" if report["identifiable"] else "\n(NOT IDENTIFIABLE: ∞ = unbounded)"))
    s = np.array(report["singular_values"])
    rel = np.where(s > 0, 1 / np.where(s > 0, s, 1), np.inf)
    finite = np.isfinite(rel)
    k = np.arange(1, s.size + 1)
    ax[2].semilogy(k[finite], 100 * rel[finite], "o-")
    if (~finite).any():
        ax[2].plot(k[~finite], np.full((~finite).sum(), 100 * np.nanmax(np.where(finite, rel, np.nan), initial=1.0) * 10), "rx", ms=10, label="unbounded")
    ax[2].axhline(100 * POOR_REL_STD, ls="--", color="0.4", label=f"poorly determined above {POOR_REL_STD:.0%}")
    ax[2].legend(fontsize=8)
    ax[2].set(xlabel="parameter combination (strongest first)", ylabel="relative std of the combination [%]", title="what the data determine")
    ax[2].set_xticks(k)
    fig.tight_layout()
    out = atomic_save_figure(fig, path, dpi=110)
    plt.close(fig)
    return out


def write_fit(fit, out, *, figure: bool = True) -> dict:
    """Write a :class:`~clutchjax.studies.calibration.TargetFit` into the folder ``out`` (see the
    module docstring); returns the report with ``params_file`` and ``posterior_file``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    report = {"targets": fit.targets.source, **fit.report()}
    params_file = save_params(fit.params, out / "calibrated.toml")
    posterior_file = save_posterior(fit.posterior, out / "posterior.json")
    report = {"params_file": str(params_file), "posterior_file": str(posterior_file), **report}

    atomic_write_text(out / "report.json", json.dumps(json_ready(report), indent=1, allow_nan=False) + "\n")
    atomic_write_text(out / "report.md", report_markdown(report))
    if figure:
        fit_figure(report, out / "fit.png")
    return report
