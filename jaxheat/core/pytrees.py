"""The classes a pytree is built of, as a static jit argument.

jax 0.10.2 compares the tree structures of two ``flax.struct`` dataclasses (nodes registered
with ``jax.tree_util.register_dataclass``) as equal when their fields line up, whatever
their classes: ``jax.tree.structure(LatestStart()) == jax.tree.structure(CheapestSteps())``
is True, though their hashes differ. A jitted function's C++ cache then sometimes hands one
class the executable compiled for the other (a hash-table probe that compares equal): in one
process, 16 of 59 distinct field-less controllers run through ``jaxheat.evaluation.evaluator`` acted as
another one (``tests/test_evaluate.py``). Passing :func:`type_signature` of those arguments
as a static argument makes the cache tell them apart, since classes compare by identity.
"""

from __future__ import annotations

import dataclasses
from typing import Any


def type_signature(tree: Any) -> tuple:
    """The classes of every dataclass node of ``tree``, nested as the tree is (hashable)."""
    if dataclasses.is_dataclass(tree) and not isinstance(tree, type):
        return (type(tree),) + tuple(
            type_signature(getattr(tree, f.name))
            for f in dataclasses.fields(tree)
            if f.metadata.get("pytree_node", True)
        )
    if isinstance(tree, (tuple, list)):
        return (type(tree),) + tuple(type_signature(item) for item in tree)
    if isinstance(tree, dict):
        return (dict,) + tuple(
            (key, type_signature(value)) for key, value in sorted(tree.items(), key=lambda kv: str(kv[0]))
        )
    return ()
