"""Batched runs: vmap the simulation over any set of parameter and profile leaves, in
chunks, sharded across all devices.

A sample set is a dict ``{path: values}`` of equal-length 1-D arrays, where a path names a
scalar leaf: ``"engine.speed_rpm"``, ``"clutch.mu_static"``, ``"thermal.conductivity_W_m_K"``
or ``"profile.rate_per_s"`` (a field of the pressure profile). :func:`run_batch` evaluates
them in chunks of ``chunk_size`` samples: each chunk is one jit-compiled, vmapped call whose
batch axis is sharded over a 1-D device mesh (``jax.sharding.Mesh`` and ``NamedSharding``),
so the same code runs on one CPU, several CPU devices, a GPU, or several processes (hosts)
after ``jax.distributed.initialize``. With ``out=DIR`` each finished chunk is written to
``DIR`` atomically and a rerun skips the chunks already there: an interrupted sweep keeps
what it finished.

Chunks are balanced and of one length, so there is one compilation: n samples with a
requested ``chunk_size`` run as ``ceil(n / chunk_size)`` chunks of ``ceil(n / chunks)``
samples, rounded up to a whole number per device. Only the last chunk is padded (with copies
of a valid sample, whose results are dropped), by at most ``chunks - 1`` samples plus the
device rounding: 20 samples at ``chunk_size=16`` run as 2 × 10, not 16 + 16. The padding is
stated in the progress lines and in :attr:`BatchResult.padding`.

Several processes: every process calls :func:`run_batch` with the same arguments and builds
the same sample matrix; each provides the shards of its own devices
(``jax.make_array_from_callback``) and receives every result
(``multihost_utils.process_allgather``). Only process 0 reads and writes ``out`` and calls
``progress`` and ``on_start``; whether a chunk is already stored, and its stored values, are
broadcast from it, so the processes never disagree on what to compute (and the other
processes need not see the folder at all).
"""

from __future__ import annotations

import dataclasses
import math
import os
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from ..sim import limits
from ..model.config import SimConfig
from ..model.driveline import check_step
from .files import remove_stale_temporaries
from ..model.params import ParameterError, Params, param_path, get_param, set_param, validate
from ..model.pressure import as_profile
from ..sim.metric_table import METRIC_NAMES, metric_unit
from ..sim.results import Metrics, ThermalMetrics, plain_value
from ..sim.simulate import rollout
from .store import RecordError, identity, load_record, save_record
from ..model.thermal import ThermalPlan, thermal_plan

__all__ = ["run_batch", "sharded_map", "BatchResult", "set_leaf", "get_leaf", "metric_unit", "METRIC_NAMES"]


def _split(path: str):
    parts = path.split(".") if isinstance(path, str) else []
    if len(parts) != 2:
        raise ParameterError(f"sample path {path!r} must be 'subsystem.field' or 'profile.field'")
    return parts


def _check_path(params: Params, profile, path: str):
    root, field = _split(path)
    if root == "profile":
        if profile is None or not dataclasses.is_dataclass(profile) or field not in {f.name for f in dataclasses.fields(profile)}:
            fields = ", ".join(f.name for f in dataclasses.fields(profile)) if dataclasses.is_dataclass(profile) else "none"
            raise ParameterError(f"sample path {path!r} names no parameter or profile field (the profile's fields: {fields})")
        return root, field
    try:
        param_path(params, path)
    except ParameterError as e:
        raise ParameterError(f"sample path {path!r} names no parameter or profile field: {e}") from None
    return root, field


def get_leaf(params: Params, profile, path: str):
    """The value at ``path``: a parameter (``'subsystem.field'``, :func:`~clutchjax.model.params.get_param`)
    or a field of the profile (``'profile.field'``)."""
    root, field = _check_path(params, profile, path)
    return getattr(profile, field) if root == "profile" else get_param(params, path)


def set_leaf(params: Params, profile, path: str, value):
    """``(params, profile)`` with the leaf at ``path`` replaced by ``value``: a parameter
    through :func:`~clutchjax.model.params.set_param`, or a field of the profile (rebuilt with
    ``dataclasses.replace``, so a concrete value is checked by the profile's constructor)."""
    root, field = _check_path(params, profile, path)
    if root == "profile":
        return params, dataclasses.replace(profile, **{field: value})
    return set_param(params, path, value), profile


@dataclasses.dataclass
class BatchResult:
    """Per-sample metrics: ``samples`` (path → values), ``metrics`` (name → values), ``units``
    (name → unit), the timing of the batched calls, and the chunk layout: ``chunks`` calls of
    ``chunk_length`` samples, ``padding`` of them padded runs (see the module docstring)."""

    samples: dict
    metrics: dict
    units: dict
    compile_time_s: float
    run_time_s: float
    chunk_length: int = 0  #: samples per compiled call (balanced, a whole number per device)
    chunks: int = 0  #: compiled calls (or stored chunks reused)
    padding: int = 0  #: padded runs in the last chunk, computed and dropped: chunks × chunk_length − n

    def to_pandas(self):
        """A :class:`pandas.DataFrame` with one row per sample: the sampled values, then the
        metrics, columns named as in :meth:`rows` (SI units in the names; ``units`` holds
        them). pandas is not a dependency of clutchjax: this needs it installed
        (``pip install pandas``)."""
        try:
            import pandas as pd
        except ImportError:
            raise ImportError("BatchResult.to_pandas needs pandas, which clutchjax does not install: pip install pandas") from None
        return pd.DataFrame(self.rows())

    def rows(self) -> list[dict]:
        """One dict per sample: the sampled values (by path), then every metric."""
        n = len(next(iter(self.samples.values())))
        out = []
        for i in range(n):
            row = {k: float(v[i]) for k, v in self.samples.items()}
            for k, v in self.metrics.items():
                row[k] = plain_value(v[i])
            out.append(row)
        return out


def _mesh(devices):
    devices = list(devices if devices is not None else jax.devices())
    if jax.process_count() > 1:
        missing = sorted(set(range(jax.process_count())) - {d.process_index for d in devices})
        if missing:
            raise ParameterError(f"devices must include a device of every process (none of process {missing[0]}): each process computes its own shards")
    return Mesh(np.array(devices), ("batch",))


def _plan_for(params, profile, config, samples):
    """The thermal plan that is stable for every sample (and the step check for each)."""
    n = len(next(iter(samples.values())))
    plan = None
    for i in range(n):
        p, q = params, profile
        for path, values in samples.items():
            p, q = set_leaf(p, q, path, float(values[i]))
        check_step(p, config)
        if config.thermal:
            this = thermal_plan(p, config)
            plan = this if plan is None or this.dt_s < plan.dt_s else plan
    return plan


CHUNK_KIND = "batch-chunk"
# Part of every run's identity: chunks of another layout (before the chunks were balanced,
# the last one padded up to the requested size) are another run's, never read as this one's.
CHUNK_LAYOUT = "balanced/1"


def _metric_names(config) -> tuple:
    """The metrics one batched run returns (the thermal ones with the field on)."""
    names = tuple(f.name for f in dataclasses.fields(Metrics))
    return names + (tuple(f.name for f in dataclasses.fields(ThermalMetrics)) if config.thermal else ())


def chunk_files(folder) -> list:
    """The chunk files in ``folder`` (of any run)."""
    folder = Path(folder)
    return sorted(folder.glob("chunk-*.npz")) if folder.is_dir() else []


def clear_chunks(folder) -> int:
    """Delete every chunk file in ``folder`` (``--force``: start afresh); returns how many."""
    files = chunk_files(folder)
    for p in files:
        p.unlink(missing_ok=True)
    return len(files)


def run_batch(
    params: Params,
    profile,
    config: SimConfig,
    samples: dict,
    chunk_size: int = 16,
    *,
    devices=None,
    out: str | os.PathLike | None = None,
    progress=None,
    plan: ThermalPlan | None = None,
    chunk_option: str = "chunk_size",
    runs_option: str | None = None,
    runs_per_unit: int = 1,
    on_start=None,
) -> BatchResult:
    """Simulate every sample; see the module docstring.

    Args:
        params, profile: the base case; ``profile`` a profile pytree or a strategy name.
        config: static :class:`~clutchjax.model.config.SimConfig` shared by all samples.
        samples: ``{path: 1-D array}``, all of one length n ≥ 1.
        chunk_size: at most this many samples per compiled call (bounds memory); the chunks
            are balanced (``ceil(n / chunk_size)`` chunks of ``ceil(n / chunks)``) and rounded
            up to a whole number per device; see the module docstring.
        devices: devices to shard over (default: all, ``jax.devices()``; with several
            processes, every process's).
        out: folder for per-chunk results; a rerun resumes from it. Each chunk file records
            what it is the result of (:mod:`clutchjax.io.store`: the run's inputs, the chunk's
            sample values, the code) and is reused only when all of that matches and its
            checksum holds; anything else there is recomputed or left alone, never mixed in.
        progress: callable receiving a line on the layout (chunks, length, padding), then one
            per chunk (process 0 only, with several processes; as ``on_start``).
        plan: the thermal sub-cycling (default: the most restrictive over the samples).
        chunk_option, runs_option, runs_per_unit: how messages name the chunk size and the
            number of runs when they exceed this machine (:func:`clutchjax.sim.limits.check_budget`).
        on_start: called once every input has been checked, before anything is read from
            ``out`` or computed (the command line clears an overwritten folder there).

    Returns:
        :class:`BatchResult` with one entry per sample and metric (driveline and thermal), and
        the chunk layout; on every process.
    """
    profile, arrays, n, plan = _checked_inputs(params, profile, config, samples, chunk_size, plan)
    mesh = _mesh(devices)
    n_dev = mesh.devices.size
    chunk = balanced_chunk_length(chunk_size, n, n_dev)
    n_chunks = int(math.ceil(n / chunk))
    # The memory check takes the requested size (capped at the batch, a whole number per
    # device): an upper bound of the balanced chunk, and the number the user gave.
    requested = _whole_per_device(min(int(chunk_size), n), n_dev)
    limits.check_budget(config, plan, runs=n, chunk=requested, chunk_option=chunk_option, runs_option=runs_option, runs_per_unit=runs_per_unit)
    sharding = NamedSharding(mesh, PartitionSpec("batch"))
    paths = list(arrays)
    runner = _Runner(_batched_call(params, profile, config, plan, paths, sharding), sharding)
    lead = jax.process_index() == 0  # the one process that reads and writes files and reports
    say = progress if lead else None

    if on_start is not None and lead:
        on_start()
    out_dir = Path(out) if out is not None else None
    matrix = np.stack([arrays[p] for p in paths], axis=1)
    if say:
        pad = n_chunks * chunk - n
        say(f"{n} sample(s) in {n_chunks} chunk(s) of {chunk} (one compilation); {pad} padded run(s)" + (" in the last chunk" if pad else ""))
    run_id = _open_folder(out_dir, params, profile, config, plan, paths, chunk, matrix, say, lead)
    results = []
    for ch in _plan_chunks(n, chunk, out_dir, run_id, matrix):
        stored = _shared(_load_chunk(ch, config, say) if lead else None)
        results.append(stored if stored is not None else _compute_chunk(runner, matrix, ch, chunk, say, lead))
    return _assemble(arrays, results, runner, chunk, n_chunks)


def _sample_arrays(params, profile, samples):
    """The sample set as float 1-D arrays (each path and its values checked) and their common length."""
    if not isinstance(samples, dict) or not samples:
        raise ParameterError("samples must be a non-empty dict {path: values}")
    arrays = {}
    for path, values in samples.items():
        get_leaf(params, profile, path)
        v = np.asarray(values, dtype=float)
        if v.ndim != 1 or v.size == 0:
            raise ParameterError(f"samples[{path!r}] must be a non-empty 1-D array, got shape {v.shape}")
        if not np.all(np.isfinite(v)):
            raise ParameterError(f"samples[{path!r}] contains non-finite values")
        arrays[path] = v
    n = {v.size for v in arrays.values()}
    if len(n) != 1:
        raise ParameterError(f"all sample arrays must have the same length, got {sorted(n)}")
    return arrays, n.pop()


def _validate_samples(params, profile, arrays):
    """Validate every sample's parameters at once (ranges, radii order), before any computation."""
    batched_params = params
    for path, v in arrays.items():
        if not path.startswith("profile."):
            batched_params, _ = set_leaf(batched_params, profile, path, v)
    validate(batched_params)


def _checked_inputs(params, profile, config, samples, chunk_size, plan):
    """Validate and normalise every input: returns the profile pytree, the sample arrays, their length and the thermal plan."""
    profile = as_profile(profile)
    arrays, n = _sample_arrays(params, profile, samples)
    if isinstance(chunk_size, bool) or not isinstance(chunk_size, (int, np.integer)) or chunk_size < 1:
        raise ParameterError(f"chunk_size = {chunk_size!r} must be an integer >= 1")
    if not isinstance(config, SimConfig):
        raise ParameterError(f"config = {config!r} must be a clutchjax.SimConfig")
    limits.check_grid(config)  # before the thermal plan builds the grid
    _validate_samples(params, profile, arrays)
    needed = _plan_for(params, profile, config, arrays)  # also checks every sample's time step
    return profile, arrays, n, (needed if plan is None else plan)


def _whole_per_device(k, n_dev):
    return int(math.ceil(k / n_dev) * n_dev)


def balanced_chunk_length(chunk_size, n, n_dev):
    """Samples per compiled call, balanced: the fewest chunks of at most ``chunk_size`` (and
    at most the batch), ``ceil(n / chunk_size)``, share the n samples as evenly as one length
    allows, ``ceil(n / chunks)``, then a whole number per device. A padded run costs as much
    as a real one, so the padding is at most ``chunks - 1`` plus the device rounding."""
    n_chunks = int(math.ceil(n / min(int(chunk_size), n)))
    return _whole_per_device(int(math.ceil(n / n_chunks)), n_dev)


def _batched_call(params, profile, config, plan, paths, sharding):
    """The jit-compiled, vmapped map from a sharded block of sample rows (one value per path) to their metrics."""

    def one(values):
        p, q = params, profile
        for path, x in zip(paths, values):
            p, q = set_leaf(p, q, path, x)
        r = rollout(p, q, config, plan)
        out = {k: getattr(r.metrics, k) for k in METRIC_NAMES if hasattr(r.metrics, k)}
        if r.thermal is not None:
            out.update({k: getattr(r.thermal.metrics, k) for k in METRIC_NAMES if hasattr(r.thermal.metrics, k)})
        return out

    return jax.jit(jax.vmap(lambda v: one(list(v))), in_shardings=sharding, out_shardings=sharding)


@dataclasses.dataclass
class _Runner:
    """The batched call, compiled at its first block, with the time spent compiling it and running it."""

    batched: object
    sharding: object
    compiled: object = None
    compile_s: float = 0.0
    run_s: float = 0.0

    def run(self, block):
        """Place a block on the mesh and run it (compiling first if need be); returns the sharded outputs and when the run began."""
        x = _global_array(jnp.asarray(block), self.sharding)
        if self.compiled is None:
            t0 = time.perf_counter()
            self.compiled = self.batched.lower(x).compile()
            self.compile_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        res = jax.block_until_ready(self.compiled(x))
        self.run_s += time.perf_counter() - t0
        return res, t0


def _open_folder(out_dir, params, profile, config, plan, paths, chunk, matrix, progress, lead=True):
    """Prepare the output folder (process 0 only) and return the run's record identity (None without a folder)."""
    if out_dir is None:
        return None
    try:
        run_id = identity(params=params, profile=profile, config=config, plan=plan, paths=paths, chunk=chunk, layout=CHUNK_LAYOUT, samples=matrix)
    except TypeError:
        raise ParameterError(f"a profile of type {type(profile).__name__} cannot be stored and resumed; use a profile pytree, or out=None") from None
    if not lead:
        return run_id
    out_dir.mkdir(parents=True, exist_ok=True)
    remove_stale_temporaries(out_dir)  # what a killed run was writing; its finished chunks stay
    tag = run_id[:16]
    others = [p for p in chunk_files(out_dir) if not p.name.startswith(f"chunk-{tag}-")]
    if others and progress:
        progress(f"{out_dir}: {len(others)} chunk file(s) of other runs there are left alone, never read")
    return run_id


@dataclasses.dataclass(frozen=True)
class _Chunk:
    """One chunk: its index of ``count``, its samples ``lo:hi``, and its file and record identity (None without a folder)."""

    index: int
    count: int
    lo: int
    hi: int
    path: Path | None
    ident: str | None

    @property
    def label(self) -> str:
        """How progress lines name the chunk."""
        return f"chunk {self.index + 1}/{self.count}"


def _plan_chunks(n, chunk, out_dir, run_id, matrix):
    """Yield the chunks in order, each with its file and record identity (computed as it is reached)."""
    n_chunks = int(math.ceil(n / chunk))
    for c in range(n_chunks):
        lo, hi = c * chunk, min(n, (c + 1) * chunk)
        if out_dir is None:
            yield _Chunk(c, n_chunks, lo, hi, None, None)
            continue
        # A chunk's identity: this run, its position and its own sample values, so that a
        # file copied over another, or left by another run, is never taken for it.
        chunk_id = identity(run=run_id, index=c, lo=lo, hi=hi, samples=matrix[lo:hi])
        yield _Chunk(c, n_chunks, lo, hi, out_dir / f"chunk-{run_id[:16]}-{c:05d}.npz", chunk_id)


def _load_chunk(ch: _Chunk, config, progress):
    """The chunk's stored result if its file is there, verified and of the expected metrics and length; else None."""
    if ch.path is None:
        return None
    try:
        stored = load_record(ch.path, CHUNK_KIND, ch.ident)
    except FileNotFoundError:
        stored = None
    except RecordError as e:
        stored = None
        if progress:
            progress(f"{ch.label}: {ch.path} {e.reason}; recomputing it")
    if stored is not None and set(stored) == set(_metric_names(config)) and all(v.shape[:1] == (ch.hi - ch.lo,) for v in stored.values()):
        if progress:
            progress(f"{ch.label}: samples {ch.lo}-{ch.hi - 1} already done ({ch.path.name}, verified)")
        return stored
    return None


def _compute_chunk(runner: _Runner, matrix, ch: _Chunk, chunk, progress, lead=True):
    """Compute one chunk (padded to the compiled size with a valid sample), store it when there is a folder (process 0), and report it."""
    real = ch.hi - ch.lo
    block = np.empty((chunk, matrix.shape[1]))
    block[:real] = matrix[ch.lo : ch.hi]
    block[real:] = matrix[ch.hi - 1]  # pad with a valid sample; dropped below
    res, t0 = runner.run(block)
    res = {k: _gather(v)[:real] for k, v in res.items()}
    if ch.path is not None and lead:
        save_record(ch.path, CHUNK_KIND, ch.ident, **res)
    if progress:
        progress(f"{ch.label}: samples {ch.lo}-{ch.hi - 1} ({real} + {chunk - real} padding) in {time.perf_counter() - t0:.2f} s")
    return res


def _assemble(arrays, results, runner: _Runner, chunk, n_chunks) -> BatchResult:
    """The BatchResult: the samples, each metric joined over the chunks in order, the units, the timings and the layout."""
    metrics = {k: np.concatenate([r[k] for r in results]) for k in results[0]}
    n = len(next(iter(arrays.values())))
    return BatchResult(arrays, metrics, {k: metric_unit(k) for k in metrics}, runner.compile_s, runner.run_s, chunk, n_chunks, n_chunks * chunk - n)


def _global_array(x, sharding):
    """Place a host array on the mesh (every process holds the whole sample matrix, so
    each can provide its own shards: works on one host and on several)."""
    if jax.process_count() == 1:
        return jax.device_put(x, sharding)
    host = np.asarray(x)
    return jax.make_array_from_callback(host.shape, sharding, lambda idx: host[idx])


def sharded_map(fn, axes, devices=None):
    """``fn(shared, batched)`` vmapped over axis 0 of the leaves of ``batched`` whose entry in
    ``axes`` (a pytree like ``batched``, as ``vmap``'s ``in_axes``) is 0, with that axis sharded
    over the devices of every process (the mesh of :func:`run_batch`) and ``shared`` replicated.
    Returns ``call(shared, batched, n)``: the results of the ``n`` samples as NumPy arrays, on
    every process. Every process passes the same values; a batch that is not a whole number
    per device is padded with copies of its last sample, whose results are dropped. One
    compilation per batch length."""
    mesh = _mesh(devices)
    n_dev = mesh.devices.size
    spread, whole = NamedSharding(mesh, PartitionSpec("batch")), NamedSharding(mesh, PartitionSpec())
    mapped = jax.jit(jax.vmap(fn, in_axes=(None, axes)), out_shardings=spread)

    def call(shared, batched, n):
        length = _whole_per_device(n, n_dev)

        def place(x, a):
            x = np.asarray(x)
            if a is None:
                return _global_array(x, whole)
            return _global_array(np.concatenate([x, np.repeat(x[-1:], length - n, axis=0)], axis=0), spread)

        placed = jax.tree_util.tree_map(place, batched, axes)
        shared = jax.tree_util.tree_map(lambda x: _global_array(np.asarray(x), whole), shared)
        return jax.tree_util.tree_map(lambda y: _gather(y)[:n], mapped(shared, placed))

    return call


def _gather(x):
    """The whole of a sharded result, on every process."""
    if jax.process_count() == 1:
        return np.asarray(x)
    from jax.experimental import multihost_utils

    return np.asarray(multihost_utils.process_allgather(x, tiled=True))


def _shared(stored):
    """Process 0's answer to "is this chunk stored, and with what values", on every process
    (itself with one process): the processes must agree on which chunks they compute
    together, and the others may not see process 0's folder at all."""
    if jax.process_count() == 1:
        return stored
    import io

    from jax.experimental import multihost_utils

    blob = b""
    if stored is not None:
        buf = io.BytesIO()
        np.savez(buf, **stored)
        blob = buf.getvalue()
    size = int(multihost_utils.broadcast_one_to_all(np.int64(len(blob))))
    if size == 0:
        return None
    data = np.frombuffer(blob, dtype=np.uint8) if jax.process_index() == 0 else np.zeros(size, dtype=np.uint8)
    data = np.asarray(multihost_utils.broadcast_one_to_all(data), dtype=np.uint8)
    with np.load(io.BytesIO(data.tobytes()), allow_pickle=False) as f:
        return {k: f[k] for k in f.files}
