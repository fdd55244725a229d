"""``clutchjax doctor``: what a bug report needs (versions, devices, precision, the
compilation cache) and a short self-check against stored reference values."""

from __future__ import annotations

import math
import sys
import time

from .parser import HelpFormatter

__all__ = ["add_parser", "run", "SELF_CHECK"]


def add_parser(sub):
    """``doctor`` (no options of its own)."""
    return sub.add_parser("doctor", help="print versions, devices and precision, and run a short self-check (for bug reports)", formatter_class=HelpFormatter)


# The self-check case: the paper's sigmoid engagement at 6000 r/min, thermal grid 21 x 11,
# 1.5 s. Reference values measured in float64 on x86-64 CPU with jax 0.10 (2026-12-13); the peak
# temperature with the default (modal) solver (2026-12-21: the explicit stencil at its 1e-2 s
# step on this grid reads 130.30550, its time error, which the modal solver does not have).
SELF_CHECK = {"friction_work_J": 141148.3757, "engagement_time_s": 1.1106535, "peak_temperature_C": 130.16476}


def run(args, x64_before: bool):
    """``clutchjax doctor``: versions, devices, precision and the cache, then the self-check
    (:data:`SELF_CHECK`); status 1 when it disagrees. ``x64_before``: whether float64 was on
    before the command line switched it on."""
    import importlib.metadata
    import platform

    import jax

    print(f"clutchjax {importlib.metadata.version('clutchjax')}  python {platform.python_version()}  {platform.platform()}")
    for pkg in ("jax", "jaxlib", "optax", "numpy", "scipy", "matplotlib"):
        try:
            version = importlib.metadata.version(pkg)
        except importlib.metadata.PackageNotFoundError:
            version = "not installed"
        print(f"  {pkg:<11} {version}")
    print(f"  backend     {jax.default_backend()}; devices: {', '.join(str(d) for d in jax.devices())}")
    hint = "the CLI turns it on; in scripts: jax.config.update('jax_enable_x64', True)"
    print(f"  x64         {'on' if x64_before else 'off'} in this process before the check ({hint})")
    print(f"  cache       {_cache_line(args.no_cache)}")
    from ..model.config import SimConfig
    from ..model.params import default_params
    from ..sim.simulate import simulate

    t0 = time.perf_counter()
    res = jax.block_until_ready(simulate(default_params(), "sigmoid", SimConfig(n_radial=21, n_axial=11, t_end_s=1.5, save_dt_s=1e-2, snapshot_times_s=())))
    elapsed = time.perf_counter() - t0
    m = res.metrics_dict()
    problems = [] if m["finite"] and m["locked"] else ["the self-check engagement did not lock up with finite values"]
    for key, want in SELF_CHECK.items():
        got = m[key]
        ok = got is not None and math.isclose(got, want, rel_tol=1e-5)
        print(f"  self-check  {key:<20} {got!s:>20}  expected {want}  {'ok' if ok else 'MISMATCH'}")
        if not ok:
            problems.append(f"{key} = {got} differs from the expected {want:g}")
    print(f"  self-check  {'time (with compilation)':<20} {elapsed:>19.1f} s")
    if problems:
        print("clutchjax doctor: " + "; ".join(problems), file=sys.stderr)
        return 1
    print("clutchjax doctor: all good")
    return 0


def _cache_line(no_cache: bool) -> str:
    """``clutchjax doctor``'s line on the persistent compilation cache."""
    from ..io.compile_cache import NO_CACHE_ENV, cache_info

    info = cache_info()
    if info["active"]:
        state = "on"
    elif no_cache:
        state = "off (--no-cache)"
    elif info["disabled"]:
        state = f"off ({NO_CACHE_ENV} is set)"
    else:
        state = "off (the folder cannot be used; see the warning)"
    held = f"{info['entries']} entries, {info['size_bytes'] / 2**20:.1f} MiB, safe to delete" if info["exists"] else "not created"
    return f"{state}: {info['path']} ({held}; --no-cache or {NO_CACHE_ENV}=1 turns it off)"
