"""State files: a :class:`clutchjax.model.state.State` saved as a checksummed record
(format ``clutchjax-state/1``, :mod:`clutchjax.io.store`) and read back checked.
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import jax.numpy as jnp
import numpy as np

from ..model.control import ControlState
from ..model.params import ParameterError
from ..model.state import STATE_FORMAT, DrivelineState, State
from .input_log import note_input
from .store import RecordError, load_record, save_record

__all__ = ["save_state", "load_state"]


def save_state(state: State, path: str | os.PathLike) -> Path:
    """Write ``state`` to ``path`` (``.npz``) atomically, as a record of format
    :data:`STATE_FORMAT` with a checksum (:mod:`clutchjax.io.store`)."""
    if not isinstance(state, State):
        raise ParameterError(f"state must be a clutchjax.State, got {type(state).__name__}")
    arrays = {f"driveline.{f.name}": np.asarray(getattr(state.driveline, f.name)) for f in dataclasses.fields(DrivelineState)}
    if state.field_C is not None:
        arrays["field_C"] = np.asarray(state.field_C)
    if state.wear_depth_m is not None:
        arrays["wear_depth_m"] = np.asarray(state.wear_depth_m)
    if state.control is not None:
        arrays.update({f"control.{f.name}": np.asarray(getattr(state.control, f.name)) for f in dataclasses.fields(state.control)})
    return save_record(path, "state", STATE_FORMAT, **arrays)


def load_state(path: str | os.PathLike) -> State:
    """The :class:`State` saved at ``path`` by :func:`save_state`. Raises
    :class:`ParameterError` (naming the file) when it is missing, damaged, altered, of
    another format, or lacks a field; check it against a run's grid with
    :func:`check_state` (``simulate`` does)."""
    try:
        arrays = load_record(path, "state", STATE_FORMAT)
    except FileNotFoundError:
        raise ParameterError(f"state file {path}: no such file") from None
    except RecordError as e:
        reason = "written by another state format" if e.foreign else e.reason
        raise ParameterError(f"state file {path}: {reason}") from None
    try:
        note_input(path, "state file", Path(path).read_bytes())  # its size was checked by load_record
    except OSError as e:
        raise ParameterError(f"state file {path}: cannot be read: {e.strerror or e}") from None
    # a checksum that matches proves only that this is the file that was written: what it
    # holds must still be numbers (a record written by hand or another tool may not)
    for key, a in arrays.items():
        if a.dtype.kind not in "fiu" or a.dtype.itemsize > 8:
            raise ParameterError(f"state file {path}: {key} holds {a.dtype} values; a state holds real numbers (float64)")
    names = [f.name for f in dataclasses.fields(DrivelineState)]
    missing = [n for n in names if f"driveline.{n}" not in arrays]
    if missing:
        raise ParameterError(f"state file {path}: no driveline.{missing[0]}")
    driveline = DrivelineState(*(jnp.asarray(arrays[f"driveline.{n}"]) for n in names))
    field, wear = arrays.get("field_C"), arrays.get("wear_depth_m")
    control = None
    if any(k.startswith("control.") for k in arrays):
        cnames = [f.name for f in dataclasses.fields(ControlState)]
        missing = [n for n in cnames if f"control.{n}" not in arrays]
        if missing:
            raise ParameterError(f"state file {path}: no control.{missing[0]}")
        control = ControlState(*(jnp.asarray(arrays[f"control.{n}"]) for n in cnames))
    return State(driveline, None if field is None else jnp.asarray(field), None if wear is None else jnp.asarray(wear), control)
