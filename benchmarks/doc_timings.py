"""The run times the README and the docs quote, measured: every command they time, cold (an
empty compilation cache, as on a fresh install) and warm (the same command again, the cache
filled by the cold run), each in a fresh process on this machine.

    python benchmarks/doc_timings.py                 # every command below
    python benchmarks/doc_timings.py --only sweep,reproduce
    python benchmarks/doc_timings.py --skip calibrate-paper
    python benchmarks/doc_timings.py --only calibrate-paper --cold-only calibrate-paper

Writes ``benchmarks/results/doc_timings.json`` (one entry per command, kept across runs: a
later run with ``--only`` adds to it, and records the commit each entry was measured on) and
``docs/TIMINGS.md``, the table the docs point to. Each command writes into a fresh temporary
folder (``--keep DIR`` keeps each warm run's as ``DIR/<name>``); the wall time is that of the whole process (import, checks, compilation, run,
files). The cold run's cache folder is fresh and empty (``CLUTCHJAX_CACHE_DIR``); the warm
run reuses it. Run it on a quiet machine: another job on the cores inflates every number.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import RESULTS, write_result  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
BENCH = "docs/calibration_example/bench.toml"
BENCH_FREE = "clutch.mu_coulomb,clutch.mu_static,clutch.inertia_driven_kg_m2"

# name -> (argv after "clutchjax", where the docs quote it, what it is); "{out}" is a fresh folder
COMMANDS = {
    "reproduce": (["reproduce", "--out", "{out}"], "README (quick start)", "the paper's cases, tables and figures (401 × 61)"),
    "simulate": (["simulate", "--strategy", "sigmoid", "--json"], "README", "one engagement with its field (401 × 61)"),
    "sweep": (["sweep", "--strategy", "linear", "--speed-rpm", "1500:6000:500", "--out", "{out}"], "README", "10 speeds, batched (401 × 61)"),
    "sensitivity-small": (["sensitivity", "--samples", "8", "--out", "{out}"], "README", "elasticities and Sobol' at N = 8"),
    "sensitivity": (["sensitivity", "--out", "{out}"], "README", "elasticities and Sobol' at the default N = 128 (401 × 61)"),
    "cycle": (["cycle", "--out", "{out}"], "docs/MODEL.md §10, notebook 04", "the built-in conversion duty cycle (401 × 61)"),
    "optimize": (["optimize", "--json", "--out", "{out}"], "docs/OPTIMIZATION.md", "profile optimisation, default settings"),
    "control-small": (
        ["optimize", "--controller", "slip-pi", "--robust", "--samples", "4", "--steps", "5", "--mc-samples", "32", "--json", "--out", "{out}"],
        "docs/CONTROL.md, .ci/run",
        "robust slip control, small (4 clutches, 5 steps, 32 held out)",
    ),
    "control": (["optimize", "--controller", "slip-pi", "--robust", "--json", "--out", "{out}"], "docs/CONTROL.md, notebook 05", "robust slip control, default (16, 60, 256)"),
    "calibrate-targets-small": (
        ["calibrate", "--targets", BENCH, "--free", BENCH_FREE, "--steps", "10", "--lm", "5", "--out", "{out}"],
        "docs/CALIBRATION.md",
        "the bench example, small (10 Adam steps, 5 LM)",
    ),
    "calibrate-targets": (["calibrate", "--targets", BENCH, "--free", BENCH_FREE, "--out", "{out}"], "docs/CALIBRATION.md", "the bench example, default (60 Adam, 30 LM)"),
    "calibrate-paper-small": (["calibrate", "--steps", "5", "--out", "{out}"], "docs/REPRODUCTION.md", "the paper fit, 5 Adam steps"),
    "calibrate-paper": (["calibrate", "--out", "{out}"], "docs/REPRODUCTION.md", "the paper fit, default (150 Adam steps)"),
}


def _commit() -> str:
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def _run(argv, cache: Path, timeout_s: float, keep: Path | None = None) -> dict:
    out = Path(tempfile.mkdtemp(prefix="clutchjax-timing-")) if keep is None else keep
    shutil.rmtree(out, ignore_errors=True)  # the commands create their own folder
    env = {**os.environ, "CLUTCHJAX_CACHE_DIR": str(cache)}
    env.pop("CLUTCHJAX_NO_CACHE", None)
    args = [sys.executable, "-m", "clutchjax"] + [a.replace("{out}", str(out)) for a in argv]
    t0 = time.perf_counter()
    p = subprocess.run(args, cwd=ROOT, env=env, capture_output=True, text=True, timeout=timeout_s)
    wall = time.perf_counter() - t0
    if keep is None:
        shutil.rmtree(out, ignore_errors=True)
    if p.returncode != 0:
        raise RuntimeError(f"clutchjax {' '.join(argv)} exited {p.returncode}: {p.stderr.strip()[-400:]}")
    return {"wall_s": round(wall, 1)}


def _fmt(s) -> str:
    if s is None:
        return "not measured"
    m, sec = divmod(float(s), 60.0)
    return f"{sec:.0f} s" if m == 0 else f"{int(m)} min {sec:02.0f} s"


def write_table(results: dict) -> Path:
    from clutchjax.io.files import atomic_write_text

    lines = [
        "# Measured run times",
        "",
        "Written by `python benchmarks/doc_timings.py` (do not edit by hand). Each command ran in a",
        "fresh process on 2 CPU cores: **cold** with an empty compilation cache (a fresh install, or",
        "`CLUTCHJAX_NO_CACHE=1`), **warm** right after, with the cache the cold run filled",
        "(`~/.cache/clutchjax/jax-cache` by default). The times are whole-process wall times: import,",
        "checks, compilation, the run and its files.",
        "",
        "| command | what | quoted in | cold | warm | measured |",
        "|---|---|---|---|---|---|",
    ]
    for name, (argv, where, what) in COMMANDS.items():
        r = results.get(name)
        shown = " ".join(a.replace("{out}", "DIR") for a in argv)
        if r is None:
            lines.append(f"| `clutchjax {shown}` | {what} | {where} | not measured | not measured | |")
        else:
            lines.append(f"| `clutchjax {shown}` | {what} | {where} | {_fmt(r['cold_s'])} | {_fmt(r['warm_s'])} | {r['date']} on {r['commit']} |")
    path = ROOT / "docs" / "TIMINGS.md"
    atomic_write_text(path, "\n".join(lines) + "\n")
    return path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", default=None, help="comma-separated command names (default: all)")
    ap.add_argument("--skip", default="", help="comma-separated command names to leave out")
    ap.add_argument("--timeout", type=float, default=3600.0, help="seconds per run (default 3600)")
    ap.add_argument("--cold-only", default="", help="comma-separated command names to time cold only (their warm column says not measured)")
    ap.add_argument("--keep", type=Path, default=None, metavar="DIR", help="keep each warm run's output folder (the cold one's with --cold-only) as DIR/<name> (replaced if there)")
    args = ap.parse_args(argv)
    names = list(COMMANDS) if args.only is None else [n.strip() for n in args.only.split(",") if n.strip()]
    skip = {n.strip() for n in args.skip.split(",") if n.strip()}
    cold_only = {n.strip() for n in args.cold_only.split(",") if n.strip()}
    unknown = [n for n in names + sorted(skip | cold_only) if n not in COMMANDS]
    if unknown:
        print(f"doc_timings: unknown command name(s) {', '.join(unknown)}; known: {', '.join(COMMANDS)}", file=sys.stderr)
        return 2
    path = RESULTS / "doc_timings.json"
    results = json.loads(path.read_text())["commands"] if path.is_file() else {}
    commit = _commit()
    for name in names:
        if name in skip:
            continue
        argv_ = COMMANDS[name][0]
        cache = Path(tempfile.mkdtemp(prefix="clutchjax-timing-cache-"))
        try:
            kept = None if args.keep is None else args.keep / name
            cold = _run(argv_, cache, args.timeout, kept if name in cold_only else None)
            warm = {"wall_s": None} if name in cold_only else _run(argv_, cache, args.timeout, kept)
        finally:
            shutil.rmtree(cache, ignore_errors=True)
        results[name] = {"argv": argv_, "cold_s": cold["wall_s"], "warm_s": warm["wall_s"], "commit": commit, "date": time.strftime("%Y-%m-%d")}
        print(f"{name:24s} cold {_fmt(cold['wall_s']):>12s}   warm {_fmt(warm['wall_s']):>12s}", flush=True)
        write_result("doc_timings", {"commands": results})
        write_table(results)
    print(f"wrote {RESULTS / 'doc_timings.json'} and {write_table(results)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
