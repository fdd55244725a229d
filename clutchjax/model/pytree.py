"""One mechanism for every pytree: frozen dataclasses registered as JAX pytrees."""

from __future__ import annotations

import dataclasses

import jax


def pytree_dataclass(cls=None, *, static=()):
    """Make ``cls`` a frozen dataclass and a pytree. Fields named in ``static`` or marked
    ``metadata={"static": True}`` are static (part of the tree structure); the rest are
    leaves.

    Rebuilding a node from its leaves does not call ``__init__`` (nor ``__post_init__``):
    JAX rebuilds pytrees whose leaves are not values of the field's meaning (gradients,
    tangents, batching placeholders), and a validation that rejects, say, a negative time
    span would reject the gradient with respect to it (as in equinox)."""

    def wrap(cls):
        cls = dataclasses.dataclass(frozen=True)(cls)
        fields = dataclasses.fields(cls)
        meta = tuple(f.name for f in fields if f.name in static or f.metadata.get("static"))
        data = tuple(f.name for f in fields if f.name not in meta)
        keys = tuple(jax.tree_util.GetAttrKey(n) for n in data)

        def flatten_with_keys(obj):
            return [(k, getattr(obj, n)) for k, n in zip(keys, data)], tuple(getattr(obj, n) for n in meta)

        def flatten(obj):
            return [getattr(obj, n) for n in data], tuple(getattr(obj, n) for n in meta)

        def unflatten(aux, children):
            obj = object.__new__(cls)
            for n, v in zip(data, children):
                object.__setattr__(obj, n, v)
            for n, v in zip(meta, aux):
                object.__setattr__(obj, n, v)
            return obj

        jax.tree_util.register_pytree_with_keys(cls, flatten_with_keys, unflatten, flatten)
        return cls

    return wrap if cls is None else wrap(cls)
