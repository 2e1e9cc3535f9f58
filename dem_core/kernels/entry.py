"""Calling a compiled kernel without the dispatcher's per-call typing.

Numba's dispatcher types every argument of every call; for an argument that
holds compiled functions (the :class:`~dem_core.laws.SceneLaws` of a scene)
this costs hundreds of microseconds, more than a step of a small scene.
:class:`ResolvedKernel` types the arguments once, keeps the compiled entry
point and calls it directly as long as the same objects come back.

Contract: the arguments named ``volatile`` are built by the caller for each
call with fixed types (``int``/``float``/``bool`` scalars, containers of
arrays of fixed dtype, dimension and layout); every other argument is part of
the key by identity, a container of :mod:`~dem_core.kernels.containers` by
the identity of its items (``None`` for an absent one is a key too): when one
of them is another object than at the last call, the arguments are typed
again. The key objects are held, so their ``id`` cannot be reused by another
object while the entry is cached. An entry point does not check the types of
what it is given: this is why the key is checked.
"""
from __future__ import annotations

import inspect

from . import containers as _ct

#: argument types held by their items (the containers), not whole
_CONTAINERS = frozenset(getattr(_ct, name) for name in ("Bodies", "Pairs", "Walls", "Bonds", "Bridges", "Facets",
                                                         "Clumps", "Cell", "Settings", "Work"))

#: Numba types of the law tuples (typing their functions is the slow part), by ``id``, with
#: the tuple held so that the id stays its own
_LAW_TYPES: dict[int, tuple] = {}


def _is_function_tuple(value) -> bool:
    return isinstance(value, tuple) and all(hasattr(x, "py_func") for x in value)


def _typeof(dispatcher, value):
    if _is_function_tuple(value):
        hit = _LAW_TYPES.get(id(value))
        if hit is None or hit[0] is not value:
            hit = _LAW_TYPES[id(value)] = (value, dispatcher.typeof_pyval(value))
        return hit[1]
    return dispatcher.typeof_pyval(value)


class ResolvedKernel:
    """A kernel called through its entry point for the last seen argument types.

    Parameters
    ----------
    dispatcher : numba Dispatcher
        The ``@njit``/``kernel()`` function (compiled or loaded from the cache on
        the first call with new argument types). Anything else (a profiler's
        wrapper, a plain function under ``NUMBA_DISABLE_JIT``) is called as it is.
    volatile : tuple of str
        Parameters built anew for each call with fixed types.
    """

    def __init__(self, dispatcher, volatile=()):
        self.dispatcher = dispatcher
        self._key = None
        self._held = None
        self._entry = None
        self._plain = not hasattr(dispatcher, "typeof_pyval")
        if self._plain:
            return
        names = list(inspect.signature(dispatcher.py_func).parameters)
        unknown = set(volatile) - set(names)
        if unknown:
            raise ValueError(f"{dispatcher.py_func.__name__} has no parameters {sorted(unknown)}")
        self._keyed = tuple(k for k, name in enumerate(names) if name not in volatile)

    def _held_objects(self, args) -> tuple:
        held = ()
        for k in self._keyed:
            a = args[k]
            held += a if type(a) in _CONTAINERS else (a,)
        return held

    def __call__(self, *args):
        """``dispatcher(*args)``, through the cached entry point."""
        if self._plain:
            return self.dispatcher(*args)
        held = self._held_objects(args)
        ids = tuple(map(id, held))
        if ids != self._key:
            d = self.dispatcher
            self._entry = d.compile(tuple(_typeof(d, a) for a in args))
            self._key = ids
            self._held = held
        return self._entry(*args)
