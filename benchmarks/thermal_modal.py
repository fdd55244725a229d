"""Accuracy and speed of the modal thermal solver against the explicit one, in one run.

    python benchmarks/thermal_modal.py [--repeats 7] [--quick] [--out FILE]

Accuracy: on three cases (the paper case, sigmoid at 6000 r/min; linear at 3000 r/min; a
two-way case whose μ(T) fade sets in early, at 60 °C), every thermal metric of the explicit
solver at its default step and of the modal solver at its default K, each against a
converged reference: the explicit solver on the same macro steps (the same forcing and
sampling) with 1, 2 and 4 thermal sub-steps, Richardson-extrapolated for its first order in
time (2·f(Δt/4) − f(Δt/2); the three-level extrapolation's difference from it is reported as
the reference's own uncertainty). Speed: forward time of both solvers (best of
``--repeats`` rounds that call each once, same process; the modal one also with the parameters
passed in, which builds the operator in the program), the modal gradient of W_f/1.4e5 + T_smooth/130 with respect to
the profile's coefficients and of T_smooth with respect to three thermal parameters, each in
forward passes; compile times of both forwards in this (cold) process. Writes
``benchmarks/results/thermal_modal.json`` and prints the table.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

jax.config.update("jax_enable_x64", True)

import clutchjax as cj  # noqa: E402

HERE = Path(__file__).resolve().parent

SCALARS = [
    ("peak_temperature_C", 2e-4),
    ("peak_temperature_smooth_C", 2e-4),
    ("max_axial_delta_C", 4e-3),
    ("max_radial_delta_C", 4e-4),
    ("uniformity_radial_max", 1e-6),
    ("uniformity_axial_max", 1e-4),
    ("final_peak_temperature_C", 1.5e-2),
]
TIMES = ["peak_temperature_time_s", "max_axial_delta_time_s", "max_radial_delta_time_s", "uniformity_radial_max_time_s", "uniformity_axial_max_time_s"]
LINES = [("radial_line_C", 1.5e-2), ("axial_line_C", 1.5e-2)]


def cases():
    base = cj.default_params()
    fade = dataclasses.replace(base.thermal, coupling="two-way", fade_temperatures_C=(0.0, 60.0, 120.0, 200.0), fade_factors=(1.0, 1.0, 0.85, 0.6))
    return {
        "paper (sigmoid, 6000 r/min)": (base, "sigmoid"),
        "linear, 3000 r/min": (cj.set_param(base, "engine.speed_rpm", 3000.0), "linear"),
        "two-way, fade from 60 °C": (dataclasses.replace(base, thermal=fade), "sigmoid"),
    }


def explicit_run(params, profile, config, substeps):
    plan = cj.thermal_plan(params, config)
    plan = dataclasses.replace(plan, substeps=plan.substeps * substeps, dt_s=plan.dt_s / substeps)
    return jax.block_until_ready(cj.rollout(params, cj.strategy(profile), config, plan))


def numbers(result):
    m, h = result.thermal.metrics, result.thermal.history
    out = {k: float(getattr(m, k)) for k, _ in SCALARS + [(t, 0) for t in TIMES]}
    out["thermal_energy_residual_J"] = float(m.thermal_energy_residual_J)
    lines = {k: np.asarray(getattr(h, k)) for k, _ in LINES}
    return out, lines, np.asarray(result.thermal.field_C)


def accuracy(name, params, profile, macro_s):
    config = cj.SimConfig(thermal_solver="explicit")
    runs = [numbers(explicit_run(params, profile, config, s)) for s in (1, 2, 4)]
    modal = numbers(jax.block_until_ready(cj.simulate(params, profile, cj.SimConfig(thermal_solver="modal"))))
    (e1, l1, f1), (e2, l2, f2), (e4, l4, f4) = runs

    def ref(a1, a2, a4):
        return 2 * a4 - a2, abs((8 * a4 - 6 * a2 + a1) / 3 - (2 * a4 - a2))

    rows = []
    for key, target in SCALARS:
        r, u = ref(e1[key], e2[key], e4[key])
        rows.append({"metric": key, "target": target, "reference": r, "reference_uncertainty": float(np.max(u)), "explicit_error": abs(e1[key] - r), "modal_error": abs(modal[0][key] - r)})
    for key in TIMES:
        rows.append({"metric": key, "target": macro_s, "reference": e4[key], "explicit_error": abs(e1[key] - e4[key]), "modal_error": abs(modal[0][key] - e4[key])})
    for key, target in LINES:
        r, u = ref(l1[key], l2[key], l4[key])
        rows.append({"metric": key, "target": target, "reference_uncertainty": float(np.max(u)), "explicit_error": float(np.max(np.abs(l1[key] - r))), "modal_error": float(np.max(np.abs(modal[1][key] - r)))})
    r, u = ref(f1, f2, f4)
    rows.append({"metric": "snapshots_C", "target": 1.5e-2, "reference_uncertainty": float(np.max(u)), "explicit_error": float(np.max(np.abs(f1 - r))), "modal_error": float(np.max(np.abs(modal[2] - r)))})
    rows.append({"metric": "thermal_energy_residual_J", "target": 1e-6, "explicit_error": abs(e1["thermal_energy_residual_J"]), "modal_error": abs(modal[0]["thermal_energy_residual_J"])})
    for row in rows:
        row["modal_within_target"] = bool(row["modal_error"] <= row["target"])
        row["explicit_within_target"] = bool(row["explicit_error"] <= row["target"])
    return rows


def best(f, repeats):
    jax.block_until_ready(f())
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(f())
        times.append(time.perf_counter() - t0)
    return min(times)


def alternating_best(fns: dict, repeats):
    """The best time of each of ``fns`` over ``repeats`` rounds, one call of each per round,
    so that a change in the machine's load between them moves both alike."""
    for f in fns.values():
        jax.block_until_ready(f())
    times = {k: [] for k in fns}
    for _ in range(repeats):
        for k, f in fns.items():
            t0 = time.perf_counter()
            jax.block_until_ready(f())
            times[k].append(time.perf_counter() - t0)
    return {k: min(v) for k, v in times.items()}


def speed(repeats):
    params = cj.default_params()
    out = {}
    sims, runs = {}, {}
    for solver in ("explicit", "modal"):
        config = cj.SimConfig(thermal_solver=solver)
        sim = cj.Simulation(params, config)
        t0 = time.perf_counter()
        runs[solver] = sim.compile("sigmoid")
        out[f"{solver}_compile_forward_s"] = time.perf_counter() - t0
        sims[solver] = sim
    # the modal run with the parameters passed in, as a gradient with respect to them runs
    # it: the operator (eigen-decompositions, row weights) built in the program
    traced = sims["modal"].compile("sigmoid", params=jax.tree_util.tree_map(lambda x: x, params))
    best_of = alternating_best(
        {"explicit": lambda: runs["explicit"]("sigmoid"), "modal": lambda: runs["modal"]("sigmoid"), "modal_params": lambda: traced("sigmoid", params=params)}, repeats
    )
    out["explicit_forward_s"], out["modal_forward_s"] = best_of["explicit"], best_of["modal"]
    out["modal_forward_with_operator_s"] = best_of["modal_params"]
    out["forward_speedup"] = out["explicit_forward_s"] / out["modal_forward_s"]
    sim = sims["modal"]
    profile = cj.strategy("sigmoid")

    def loss_profile(q):
        r = sim(q)
        return r.metrics.friction_work_J / 1.4e5 + r.thermal.metrics.peak_temperature_smooth_C / 130

    t0 = time.perf_counter()
    g_profile = jax.jit(jax.grad(loss_profile)).lower(profile).compile()
    out["modal_compile_gradient_profile_s"] = time.perf_counter() - t0
    out["modal_gradient_profile_s"] = best(lambda: g_profile(profile), repeats)

    def loss_thermal(x):
        th = dataclasses.replace(params.thermal, conductivity_W_m_K=x[0], heat_partition=x[1], thickness_m=x[2])
        return sim("sigmoid", dataclasses.replace(params, thermal=th)).thermal.metrics.peak_temperature_smooth_C

    x0 = jnp.array([params.thermal.conductivity_W_m_K, params.thermal.heat_partition, params.thermal.thickness_m])
    t0 = time.perf_counter()
    g_thermal = jax.jit(jax.grad(loss_thermal)).lower(x0).compile()
    out["modal_compile_gradient_thermal_s"] = time.perf_counter() - t0
    out["modal_gradient_thermal_s"] = best(lambda: g_thermal(x0), repeats)
    out["gradient_profile_in_forward_passes"] = out["modal_gradient_profile_s"] / out["modal_forward_s"]
    out["gradient_thermal_in_forward_passes"] = out["modal_gradient_thermal_s"] / out["modal_forward_s"]
    out["gradient_thermal_in_forwards_with_operator"] = out["modal_gradient_thermal_s"] / out["modal_forward_with_operator_s"]
    # the thermal gradient against central differences of the same (modal) forward
    f = jax.jit(loss_thermal)
    g = np.asarray(g_thermal(x0))
    fd = []
    for i in range(3):
        h = 1e-5 * float(x0[i])
        e = jnp.zeros(3).at[i].set(h)
        fd.append(float((f(x0 + e) - f(x0 - e)) / (2 * h)))
    out["thermal_gradient"] = g.tolist()
    out["thermal_gradient_fd"] = fd
    out["thermal_gradient_rel_error"] = [abs(a - b) / abs(b) for a, b in zip(g.tolist(), fd)]
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--quick", action="store_true", help="the paper case only")
    ap.add_argument("--out", type=Path, default=HERE / "results" / "thermal_modal.json")
    args = ap.parse_args(argv)
    params = cj.default_params()
    plan = cj.thermal_plan(params, cj.SimConfig(thermal_solver="modal"))
    macro_s = plan.dt_s
    result = {"device": str(jax.devices()[0]), "modes": plan.modes, "macro_step_s": macro_s, "accuracy": {}}
    for i, (name, (p, profile)) in enumerate(cases().items()):
        if args.quick and i:
            break
        result["accuracy"][name] = accuracy(name, p, profile, macro_s)
        for row in result["accuracy"][name]:
            print(f"{name:28s} {row['metric']:32s} explicit {row['explicit_error']:.2e}  modal {row['modal_error']:.2e}  target {row['target']:.1e}  {'ok' if row['modal_within_target'] else 'MISSED'}", flush=True)
    result["speed"] = speed(args.repeats)
    for k, v in result["speed"].items():
        print(f"{k:40s} {v}")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    tmp = args.out.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(result, indent=2) + "\n")
    tmp.replace(args.out)
    missed = [(n, r["metric"]) for n, rows in result["accuracy"].items() for r in rows if not r["modal_within_target"]]
    print("modal within every target" if not missed else f"missed: {missed}")
    return 0 if not missed else 1


if __name__ == "__main__":
    raise SystemExit(main())
