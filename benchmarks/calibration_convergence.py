"""Does a calibration to exact targets reach the truth, and say whether it did?

Targets are made by the model itself from a non-default parameter set (μ_s 0.33, μ_c 0.26,
fan load scale 100 N·m; two cases, sigmoid at 6000 r/min and linear at 4500 r/min) with a
relative σ of 0.5 %, then fitted from the defaults by ``fit_targets`` (60 Adam steps, up to
30 Levenberg–Marquardt iterations). Two sets of targets:

- ``smooth``: engagement time and friction work of each case;
- ``with_peak_torque``: the same plus the peak torque, a maximum over time steps whose
  sampled value jumps where lock-up crosses a step; the fit compares it with its continuous
  form (``peak_torque_continuous_Nm``).

Both must converge, with χ² below 1e-4 and every parameter within 0.1 σ of the truth, and
say so.

    python benchmarks/calibration_convergence.py   # writes benchmarks/results/calibration_convergence.json

When SciPy is installed (it is not a dependency of clutchjax), the same targets are also
fitted by ``scipy.optimize.least_squares(method="trf")`` with the bounds, on the same
residuals and Jacobian, against our Levenberg–Marquardt loop with no Adam steps, from the
defaults and from three random starts within ±15 % of them (inside the bounds): which reaches χ² < 1e-4 more often,
and with how many Jacobians.
"""

from __future__ import annotations

import sys
import time
import types
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import write_result  # noqa: E402

FREE = ["clutch.mu_static", "clutch.mu_coulomb", "fan.load_scale_Nm"]
TRUE = np.array([0.33, 0.26, 100.0])
CASES = (("sigmoid", 6000), ("linear", 4500))
SETS = {"smooth": ("engagement_time_s", "friction_work_J"), "with_peak_torque": ("engagement_time_s", "friction_work_J", "peak_torque_Nm")}


def _compare(fit_targets, targets, free, base, cfg):
    """Ours (LM only) against SciPy's trf from the same starts; None without SciPy."""
    try:
        from scipy.optimize import least_squares
    except ImportError:
        return None
    import clutchjax as cj
    from clutchjax.studies.calibration import compile_fit

    compiled = compile_fit(base, free, targets, cfg)
    values = jnp.asarray([m.value for m in targets.measured])
    sigmas = jnp.asarray([m.sigma for m in targets.measured])
    lo = np.array([f.lower for f in free])
    hi = np.array([f.upper for f in free])
    rng = np.random.default_rng(7)
    theta0 = np.array([float(cj.get_param(base, f.path)) for f in free])
    starts = [theta0] + [np.clip(theta0 * rng.uniform(0.85, 1.15, lo.size), lo, hi) for _ in range(3)]
    rows = []
    for k, start in enumerate(starts):
        start_base = cj.default_params()
        for f, v in zip(free, start):
            start_base = cj.set_param(start_base, f.path, float(v))
        t0 = time.perf_counter()
        ours = fit_targets(targets, free, start_base, cfg, steps=0, lm_iterations=50, log=lambda m: None, compiled=compiled)
        t_ours = time.perf_counter() - t0
        calls = {"n": 0}

        def jac(th):
            calls["n"] += 1
            return np.asarray(compiled[1](jnp.asarray(th), values, sigmas)[1])

        def res(th):
            return np.asarray(compiled[1](jnp.asarray(th), values, sigmas)[0])

        t0 = time.perf_counter()
        try:
            sp = least_squares(res, start, jac=jac, bounds=(lo, hi), method="trf", x_scale=hi - lo, xtol=1e-12, ftol=1e-12, gtol=1e-12, max_nfev=200)
        except ValueError as e:  # e.g. a start where a case never locks (non-finite residuals)
            sp = types.SimpleNamespace(fun=np.array([np.inf]), status=-1, message=str(e), nfev=0)
        t_sp = time.perf_counter() - t0
        chi2_sp = float(np.sum(sp.fun**2))
        rows.append(
            {
                "start": start.tolist(),
                "ours": {"chi2": ours.analysis["chi2"], "converged": ours.converged, "lm_iterations": ours.lm_iterations, "wall_s": round(t_ours, 1)},
                "scipy_trf": {"chi2": chi2_sp if np.isfinite(chi2_sp) else None, "status": int(sp.status), "message": sp.message, "jacobians": calls["n"], "residual_evaluations": int(sp.nfev), "wall_s": round(t_sp, 1)},
            }
        )
        print(f"  start {k}: ours chi2 {ours.analysis['chi2']:.3g} ({ours.lm_iterations} LM, converged {ours.converged}); scipy trf chi2 {chi2_sp:.3g} ({calls['n']} Jacobians, {sp.nfev} residuals)")
    return {
        "starts": rows,
        "ours_reached": sum(bool(r["ours"]["chi2"] < 1e-4) for r in rows),
        "scipy_reached": sum(r["scipy_trf"]["chi2"] is not None and r["scipy_trf"]["chi2"] < 1e-4 for r in rows),
    }


def main():
    jax.config.update("jax_enable_x64", True)
    import clutchjax as cj
    from clutchjax.model.config import SimConfig
    from clutchjax.studies.calibration import case_plans, fit_targets, model_values
    from clutchjax.studies.targets import free_parameters, targets_from_dict

    base, cfg = cj.default_params(), SimConfig(snapshot_times_s=())
    free = free_parameters(FREE, base)
    out = {"true": dict(zip(FREE, TRUE.tolist())), "rel_sigma": 0.005, "cases": [f"{s} @ {v} r/min" for s, v in CASES]}
    for name, metrics in SETS.items():

        def table(values=None):
            it = iter(values) if values is not None else None
            cases = [{"strategy": s, "speed_rpm": v, "targets": {m: {"value": float(next(it)) if it else 1.0, "rel_sigma": 0.005} for m in metrics}} for s, v in CASES]
            return {"case": cases}

        template, _ = targets_from_dict(table(), base)
        plans = case_plans(base, template, cfg)
        exact = np.asarray(jax.jit(lambda th: model_values(th, base, free, template, cfg, plans))(jnp.asarray(TRUE)))
        targets, _ = targets_from_dict(table(exact), base)
        t0 = time.perf_counter()
        fit = fit_targets(targets, free, base, cfg, steps=60, lm_iterations=30, log=lambda m: None)
        rep = fit.report()
        off = {p: (rep["free"][p]["value"] - TRUE[i]) / rep["free"][p]["std"] for i, p in enumerate(FREE)}
        out[name] = {
            "metrics": list(metrics),
            "chi2": rep["chi2"],
            "converged": rep["converged"],
            "convergence": rep["convergence"],
            "lm_iterations": rep["lm_iterations"],
            "fitted": {p: rep["free"][p]["value"] for p in FREE},
            "std": {p: rep["free"][p]["std"] for p in FREE},
            "error_in_sigma": off,
            "wall_s": round(time.perf_counter() - t0, 1),
        }
        print(f"{name}: chi2 {rep['chi2']:.3g}, {rep['convergence']}; (fitted - true)/std " + ", ".join(f"{p} {z:+.3g}" for p, z in off.items()))
        out[name]["scipy_comparison"] = _compare(fit_targets, targets, free, base, cfg)
    for name in SETS:
        r = out[name]
        out[f"{name}_ok"] = r["converged"] and r["chi2"] < 1e-4 and all(abs(z) < 0.1 for z in r["error_in_sigma"].values())
    print(f"wrote {write_result('calibration_convergence', out)}")
    return 0 if all(out[f"{name}_ok"] for name in SETS) else 1


if __name__ == "__main__":
    sys.exit(main())
