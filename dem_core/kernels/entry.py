"""Calling a compiled kernel without the dispatcher's per-call typing.

Numba's dispatcher types every argument of every call; for an argument that
holds compiled functions (the :class:`~dem_core.laws.SceneLaws` of a scene)
this costs hundreds of microseconds, more than a step of a small scene.
:class:`ResolvedKernel` types the arguments once, keeps the compiled entry
point and calls it directly as long as the same argument objects come back.

Contract: the arguments named ``volatile`` (scalars, a clock array allocated
per call) must always be passed with the same type (``int``, ``float``,
``bool``, a float64 array); every other argument is part of the key by
identity: when one of them is another object than at the last call, the
arguments are typed again. The key objects are held, so their ``id`` cannot
be reused by another object while the entry is cached. An entry point does
not check the types of what it is given: this is why the key is checked.
"""
from __future__ import annotations

import inspect
from operator import itemgetter

#: Numba types of tuple arguments (law tuples: typing their functions is the slow part), by
#: ``id``, with the object held so that the id stays its own
_TUPLE_TYPES: dict[int, tuple] = {}


def _typeof(dispatcher, value):
    if isinstance(value, tuple):
        hit = _TUPLE_TYPES.get(id(value))
        if hit is None or hit[0] is not value:
            hit = _TUPLE_TYPES[id(value)] = (value, dispatcher.typeof_pyval(value))
        return hit[1]
    return dispatcher.typeof_pyval(value)


class ResolvedKernel:
    """A kernel called through its entry point for the last seen argument types.

    Parameters
    ----------
    dispatcher : numba Dispatcher
        The ``@njit``/``kernel()`` function (compiled or loaded from the cache on
        the first call with new argument types).
    volatile : tuple of str
        Parameters that change from call to call with a fixed type.
    """

    def __init__(self, dispatcher, volatile=()):
        self.dispatcher = dispatcher
        self._key = None
        self._held = None
        self._entry = None
        self._plain = not hasattr(dispatcher, "typeof_pyval")
        if self._plain:   # NUMBA_DISABLE_JIT, or a wrapper (a profiler's): called as it is
            return
        py_func = dispatcher.py_func
        names = list(inspect.signature(py_func).parameters)
        unknown = set(volatile) - set(names)
        if unknown:
            raise ValueError(f"{py_func.__name__} has no parameters {sorted(unknown)}")
        keep = [k for k, name in enumerate(names) if name not in volatile]
        self._pick = itemgetter(*keep) if len(keep) > 1 else (lambda args: (args[keep[0]],))

    def __call__(self, *args):
        """``dispatcher(*args)``, through the cached entry point."""
        if self._plain:
            return self.dispatcher(*args)
        held = self._pick(args)
        ids = tuple(map(id, held))
        if ids != self._key:
            d = self.dispatcher
            self._entry = d.compile(tuple(_typeof(d, a) for a in args))
            self._key = ids
            self._held = held
        return self._entry(*args)

    def forget(self) -> None:
        """Drop the cached entry (and the objects it holds)."""
        self._key = self._held = self._entry = None
