"""Memoising the verdict's design-level computations across the tries of one question.

``check`` from the ground tries a ladder of lead-ins (:func:`~gcs_regulator.verdict.retime.lead_in`):
every try is a new mission but the same :class:`~gcs_regulator.theory.design.Design`, the same
internal model and the same segment durations after the lead-in, so the loop as flown's period
map, the exosystem's powers and the transition matrices over a segment are the same matrices.
A design is a frozen dataclass of arrays (not hashable), so :func:`by_identity` keys on the
identity of such arguments and on the value of hashable ones, and keeps the arguments of every
entry alive (an identity is never reused while its entry exists).  Only functions of frozen
objects and plain values use it: the result is the one computed the first time, to the last bit.
"""

from __future__ import annotations

import functools
from collections import OrderedDict

#: entries kept per memoised function: a check holds one design, a sweep a few at a time
MAXSIZE = 16


def _key(v):
    try:
        hash(v)
    except TypeError:
        return ("id", id(v))
    return ("value", type(v), v)


def by_identity(fn):
    """``fn`` memoised on its arguments: identity for unhashable ones (designs, internal
    models), value for hashable ones (rates, durations, tuples of floats); the last
    :data:`MAXSIZE` calls are kept."""
    store: OrderedDict = OrderedDict()

    @functools.wraps(fn)
    def memoised(*args, **kwargs):
        key = tuple(_key(a) for a in args) + tuple((k, _key(v)) for k, v in sorted(kwargs.items()))
        hit = store.get(key)
        if hit is not None:
            store.move_to_end(key)
            return hit[1]
        value = fn(*args, **kwargs)
        store[key] = ((args, kwargs), value)  # the arguments kept alive: their ids stay theirs
        if len(store) > MAXSIZE:
            store.popitem(last=False)
        return value

    memoised.cache_clear = store.clear
    return memoised
