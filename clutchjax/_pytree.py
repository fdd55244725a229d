"""One mechanism for every pytree: frozen dataclasses registered with
``jax.tree_util.register_dataclass``."""

from __future__ import annotations

import dataclasses

import jax


def pytree_dataclass(cls=None, *, static=()):
    """Make ``cls`` a frozen dataclass and a pytree. Fields named in ``static`` or marked
    ``metadata={"static": True}`` are static (part of the tree structure); the rest are
    leaves."""

    def wrap(cls):
        cls = dataclasses.dataclass(frozen=True)(cls)
        fields = dataclasses.fields(cls)
        meta = [f.name for f in fields if f.name in static or f.metadata.get("static")]
        data = [f.name for f in fields if f.name not in meta]
        return jax.tree_util.register_dataclass(cls, data_fields=data, meta_fields=meta)

    return wrap if cls is None else wrap(cls)
