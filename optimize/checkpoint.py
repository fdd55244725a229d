"""Checkpoints of the optimisation loops (profiles, calibration): the optimiser's state and
the run's arrays, stored as a :func:`clutchjax.save_record` record, so that a checkpoint is
resumed only by the run it belongs to, and a damaged one never is."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

import clutchjax as cj


def save(path, kind: str, ident: str, state, **arrays):
    """Write the optimiser ``state`` (a pytree) and ``arrays`` as one record, atomically."""
    leaves = {f"state_{i}": np.asarray(x) for i, x in enumerate(jax.tree_util.tree_leaves(state))}
    return cj.save_record(path, kind, ident, **arrays, **leaves)


def load(path, kind: str, ident: str, state, like: dict, log, foreign: str):
    """``(state, arrays)`` of the checkpoint at ``path`` when it is a whole record of this
    run whose arrays have the shapes of ``state`` and of ``like`` (name → array); else
    ``None``, having logged why in one line (``foreign``: what to say of another run's)."""
    try:
        data = cj.load_record(path, kind, ident)
        leaves, treedef = jax.tree_util.tree_flatten(state)
        stored = [data[f"state_{i}"] for i in range(len(leaves))]
        if any(s.shape != np.shape(leaf) for s, leaf in zip(stored, leaves)) or any(np.shape(data[k]) != np.shape(v) for k, v in like.items()):
            raise cj.RecordError(path, "its arrays do not have this run's shapes")
    except cj.RecordError as e:
        log(f"{path} {foreign}; starting afresh" if e.foreign else f"{path}: {e.reason}; starting afresh")
    except KeyError as e:
        log(f"{path}: no entry {e}; starting afresh")
    else:
        return jax.tree_util.tree_unflatten(treedef, [jnp.asarray(s, leaf.dtype) for s, leaf in zip(stored, leaves)]), data
    return None
