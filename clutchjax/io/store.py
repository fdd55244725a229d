"""Stored results that know what they are the result of: batch chunks and optimiser checkpoints.

A record is an ``.npz`` file written atomically (:func:`clutchjax.io.files.atomic_save_npz`)
holding the arrays of a result plus four entries of its own:

- ``__format__``: :data:`RECORD_FORMAT`, the layout of records;
- ``__kind__``: what the record is (``"batch-chunk"``, ``"optimize-checkpoint"``, ...);
- ``__identity__``: a SHA-256 over everything the result depends on (:func:`identity`): the
  inputs the caller names (sample values, parameters, configuration, settings) and the code
  that computed it (:func:`code_identity`: this package's source, the JAX version, the
  precision and the backend);
- ``__checksum__``: a SHA-256 over the names, dtypes, shapes and bytes of the arrays.

:func:`load_record` returns the arrays only when all four match; otherwise it raises
:class:`RecordError` saying why in one line (unreadable or truncated, another format, another
run's record, a checksum mismatch). A caller then recomputes, or refuses: a record is never
reused for a run it does not belong to, and a damaged one never yields a number.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
from pathlib import Path

import numpy as np

from ..model.params import ParameterError
from .files import atomic_save_npz, check_input_file

__all__ = ["RECORD_FORMAT", "RecordError", "identity", "code_identity", "save_record", "load_record"]

RECORD_FORMAT = "clutchjax-record/1"
_OWN = ("__format__", "__kind__", "__identity__", "__checksum__")


class RecordError(Exception):
    """A stored record that cannot be used: ``path``, a one-line ``reason``, and ``foreign``:
    true when the record is whole but the result of other inputs (another run's), false when
    it is damaged, truncated or not a record at all."""

    def __init__(self, path, reason: str, foreign: bool = False):
        self.path, self.reason, self.foreign = Path(path), reason, foreign
        super().__init__(f"{path}: {reason}")


def _canonical(x):
    """A JSON-ready form of ``x`` in which equal inputs give equal text and different inputs
    different text: floats exactly (``float.hex``), arrays by dtype, shape and a hash of
    their bytes, dataclasses (parameters, profiles, configurations) field by field."""
    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        return {"__type__": type(x).__qualname__, **{f.name: _canonical(getattr(x, f.name)) for f in dataclasses.fields(x)}}
    if isinstance(x, dict):
        return {str(k): _canonical(v) for k, v in sorted(x.items(), key=lambda kv: str(kv[0]))}
    if isinstance(x, (list, tuple)):
        return [_canonical(v) for v in x]
    if isinstance(x, (bool, str)) or x is None:
        return x
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        return float(x).hex() if math.isfinite(x) else repr(float(x))
    if callable(x) and not hasattr(x, "__array__"):
        # A plain Python function (a FunctionProfile): its name does not say what it computes
        # (every lambda of one factory has the same), so it has no identity to store.
        raise TypeError(f"a function ({getattr(x, '__qualname__', repr(x))}) has no identity that can be stored")
    a = np.asarray(x)
    if a.dtype == object:
        raise TypeError(f"cannot fingerprint a value of type {type(x).__name__}")
    a = np.ascontiguousarray(a)
    return {"dtype": a.dtype.str, "shape": list(a.shape), "sha256": hashlib.sha256(a.tobytes()).hexdigest()}


_CODE = {}


def code_identity() -> dict:
    """What the numbers depend on besides the inputs: a hash of this package's files (its
    source and its data, such as the paper's reported values), the versions of jax and
    jaxlib, whether x64 is on, the backend and the device count. Any change to the model's
    code or data makes earlier records another run's."""
    import jax

    if "source" not in _CODE:
        h = hashlib.sha256()
        root = Path(__file__).resolve().parents[1]  # the whole package, every layer
        for p in sorted(root.rglob("*")):
            if p.is_file() and "__pycache__" not in p.parts and p.suffix not in (".pyc", ".pyo"):
                h.update(p.relative_to(root).as_posix().encode() + b"\0" + p.read_bytes() + b"\0")
        _CODE["source"] = h.hexdigest()
    try:
        import jaxlib

        jaxlib_version = jaxlib.__version__
    except (ImportError, AttributeError):
        jaxlib_version = "?"
    return {
        "source": _CODE["source"],
        "jax": jax.__version__,
        "jaxlib": jaxlib_version,
        "x64": bool(jax.config.jax_enable_x64),
        "backend": jax.default_backend(),
        "devices": jax.device_count(),
    }


def identity(**inputs) -> str:
    """SHA-256 (hex) of ``inputs`` (any mix of numbers, strings, arrays, dicts, lists and
    dataclasses) together with :func:`code_identity` and :data:`RECORD_FORMAT`."""
    text = json.dumps({"format": RECORD_FORMAT, "code": code_identity(), "inputs": _canonical(inputs)}, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def _checksum(arrays: dict) -> str:
    h = hashlib.sha256()
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name])
        h.update(f"{name}\0{a.dtype.str}\0{a.shape}\0".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def save_record(path: str | os.PathLike, kind: str, ident: str, **arrays) -> Path:
    """Write ``arrays`` as a record of ``kind`` with identity ``ident``, atomically."""
    bad = [k for k in arrays if k in _OWN]
    if bad:
        raise ValueError(f"array name {bad[0]!r} is reserved")
    arrays = {k: np.asarray(v) for k, v in arrays.items()}
    for k, v in arrays.items():
        if v.dtype == object:
            raise TypeError(f"record array {k!r} has dtype object")
    own = {
        "__format__": np.asarray(RECORD_FORMAT),
        "__kind__": np.asarray(kind),
        "__identity__": np.asarray(ident),
        "__checksum__": np.asarray(_checksum(arrays)),
    }
    return atomic_save_npz(path, **own, **arrays)


# The largest record read back [bytes]: a state file is about 0.2 MB, a checkpoint a few MB.
MAX_RECORD_BYTES = 2 * 1024**3


def load_record(path: str | os.PathLike, kind: str, ident: str) -> dict:
    """The arrays of the record at ``path`` if it is a whole, unaltered record of ``kind``
    with identity ``ident``; raises :class:`RecordError` otherwise (``FileNotFoundError``
    when there is no file)."""
    path = Path(path)
    try:
        check_input_file(path, "the file", MAX_RECORD_BYTES)
    except ParameterError as e:
        raise RecordError(path, str(e).removeprefix("the file ")) from None
    try:
        # our own handle: np.load leaves a file it fails to read open
        with open(path, "rb") as fh, np.load(fh, allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}
    except FileNotFoundError:
        raise
    except Exception as e:  # noqa: BLE001 - zipfile alone raises BadZipFile, RuntimeError, NotImplementedError, struct.error...
        raise RecordError(path, f"unreadable or truncated ({type(e).__name__}: {e})".replace("\n", " ")[:300]) from None
    missing = [k for k in _OWN if k not in arrays]
    if missing:
        raise RecordError(path, f"not a clutchjax record (no {missing[0]})")
    own = {k: arrays.pop(k) for k in _OWN}
    try:
        own = {k: str(v.item()) if v.shape == () else None for k, v in own.items()}
    except (ValueError, TypeError):
        raise RecordError(path, "not a clutchjax record (malformed header)") from None
    if own["__format__"] != RECORD_FORMAT:
        raise RecordError(path, f"record format {own['__format__']!r}, this version reads {RECORD_FORMAT!r}")
    if own["__kind__"] != kind:
        raise RecordError(path, f"a {own['__kind__']!r} record where a {kind!r} record was expected")
    if own["__checksum__"] != _checksum(arrays):
        raise RecordError(path, "checksum mismatch (the file was altered or damaged)")
    if own["__identity__"] != ident:
        raise RecordError(path, "the result of other inputs (another run, or a file copied from one)", foreign=True)
    return arrays
