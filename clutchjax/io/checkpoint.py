"""Resumable checkpoints of the optimisation loops (``clutchjax optimize``,
``clutchjax calibrate``, and any loop built like them).

A checkpoint is one :func:`clutchjax.io.store.save_record` record holding the optimiser's state
(a pytree, leaf by leaf) and the run's own arrays (iterate, best point, history, step), under
the identity of the run's settings (:func:`run_identity`). It is resumed only by the run it
belongs to (same settings, same code, same versions), and a damaged or truncated one never
is: either case is reported in one line and the run starts afresh.
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from .store import RecordError, identity, load_record, save_record

__all__ = ["CHECKPOINT_FILE", "Checkpoint", "run_identity"]

CHECKPOINT_FILE = "checkpoint.npz"


def run_identity(**settings) -> str:
    """The identity (SHA-256, hex) of an optimisation run: :func:`clutchjax.io.store.identity` of
    ``settings`` (everything the run's numbers depend on: parameters, configuration, options,
    starting point; numbers, strings, arrays, dicts and dataclasses) and the optax version,
    together with the code identity :func:`~clutchjax.io.store.identity` adds."""
    import optax

    return identity(**settings, optax=optax.__version__)


@dataclasses.dataclass(frozen=True)
class Checkpoint:
    """The checkpoint file of one run.

    Attributes:
        path: the ``.npz`` file.
        kind: the record kind (e.g. ``"optimize-checkpoint"``): a record of another kind is
            never read as this one.
        identity: the run's :func:`run_identity`.
        foreign: what to say of a whole checkpoint of another run (it is then ignored).
    """

    path: str | os.PathLike
    kind: str
    identity: str
    foreign: str = "belongs to other settings"

    def save(self, state, **arrays) -> Path:
        """Write the optimiser ``state`` (a pytree) and ``arrays`` as one record, atomically."""
        leaves = {f"state_{i}": np.asarray(x) for i, x in enumerate(jax.tree_util.tree_leaves(state))}
        return save_record(self.path, self.kind, self.identity, **arrays, **leaves)

    def load(self, state, like: dict, log):
        """``(state, arrays)`` stored at :attr:`path` when it is a whole record of this run
        whose arrays have the shapes of ``state`` (the optimiser's fresh state, a template)
        and of ``like`` (name → array); else ``None``, having logged why in one line."""
        path = self.path
        try:
            data = load_record(path, self.kind, self.identity)
            leaves, treedef = jax.tree_util.tree_flatten(state)
            stored = [data[f"state_{i}"] for i in range(len(leaves))]
            if any(s.shape != np.shape(leaf) for s, leaf in zip(stored, leaves)) or any(np.shape(data[k]) != np.shape(v) for k, v in like.items()):
                raise RecordError(path, "its arrays do not have this run's shapes")
        except RecordError as e:
            log(f"{path} {self.foreign}; starting afresh" if e.foreign else f"{path}: {e.reason}; starting afresh")
        except KeyError as e:
            log(f"{path}: no entry {e}; starting afresh")
        else:
            return jax.tree_util.tree_unflatten(treedef, [jnp.asarray(s, leaf.dtype) for s, leaf in zip(stored, leaves)]), data
        return None

    def resume(self, state, like: dict, log, restart: bool = False):
        """:meth:`load` when the file exists and ``restart`` is false; else ``None``."""
        if restart or not Path(self.path).exists():
            return None
        return self.load(state, like, log)
