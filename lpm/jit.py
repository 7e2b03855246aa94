"""Plain Python kernels, run as they are or compiled by numba: one source for both.

A kernel is an ordinary function of floats, NumPy arrays and :class:`typing.NamedTuple` records (numba
types a named tuple's fields by their values, so a record reads ``p.k_N_per_m``, never ``p[2]``).  The
interpreter runs the function itself; :func:`compile_kernels` compiles *the same function objects'*
code with numba, each calling its fellow kernels' compiled versions.  There is no second copy to drift.

numba is imported only when something is compiled (the import costs ~0.6 s); machine code is cached on
disk under a directory named by a digest of every kernel's source and numba's version, so an edit of
any kernel (a callee in another module included, which numba's own per-file cache would miss) compiles
afresh instead of reusing stale code.
"""

from __future__ import annotations

import hashlib
import importlib.util
import inspect
import os
import types
from collections.abc import Callable, Sequence

__all__ = ["HAVE_NUMBA", "compile_kernels", "entry_point"]

#: Whether numba can be imported (found without importing it).
HAVE_NUMBA = importlib.util.find_spec("numba") is not None

_compiled: dict[tuple, dict[str, Callable]] = {}


def _digest(functions: Sequence[Callable], version: str) -> str:
    h = hashlib.sha256(version.encode())
    for f in functions:
        h.update(f.__module__.encode() + b"." + f.__qualname__.encode())
        h.update(inspect.getsource(f).encode())
    return h.hexdigest()[:16]


def compile_kernels(functions: Sequence[Callable], cache_root: str | None = None) -> dict[str, Callable]:
    """Compile ``functions`` with numba; return ``{name: dispatcher}``.

    Each function is rebuilt from its own code object with a copy of its module's globals in which
    every name of ``functions`` refers to the compiled kernel, so a kernel calling another runs compiled
    code.  The same tuple of functions is compiled once per process.

    Parameters
    ----------
    functions : sequence of callables
        Kernels: plain functions that call no Python function outside ``functions`` (``math`` and the
        NumPy functions numba supports are fine).
    cache_root : str, optional
        Directory for numba's on-disk cache (default: ``__pycache__`` beside this module); a digest of the
        sources names the subdirectory.
    """
    key = tuple(functions)
    if key in _compiled:
        return _compiled[key]
    import numba

    names = {f.__name__ for f in functions}
    if len(names) != len(functions):
        raise ValueError("compile_kernels: two kernels share a name")
    root = cache_root or os.path.join(os.path.dirname(os.path.abspath(__file__)), "__pycache__")
    cache_dir = os.path.join(root, "numba-" + _digest(functions, numba.__version__))
    namespaces = []
    out: dict[str, Callable] = {}
    saved = numba.config.CACHE_DIR
    numba.config.CACHE_DIR = cache_dir  # read when a dispatcher chooses its cache locator
    try:
        for f in functions:
            ns = dict(f.__globals__)
            clone = types.FunctionType(f.__code__, ns, f.__name__, f.__defaults__, f.__closure__)
            clone.__qualname__, clone.__module__, clone.__doc__ = f.__qualname__, f.__module__, f.__doc__
            try:
                out[f.__name__] = numba.njit(cache=True, nogil=True)(clone)
            except RuntimeError:  # no writable cache location (a read-only install): compile every process
                out[f.__name__] = numba.njit(nogil=True)(clone)
            namespaces.append(ns)
    finally:
        numba.config.CACHE_DIR = saved
    for ns in namespaces:  # resolved when a kernel is first compiled, i.e. after this
        ns.update(out)
    _compiled[key] = out
    return out


def entry_point(kernel: Callable, *args) -> Callable:
    """Return a callable for ``kernel`` at the argument types of ``args``, without the dispatcher's type resolution.

    A numba dispatcher types its arguments on every call; for the plant's nested records that costs ~12 us, three
    times the step itself.  The compiled overload's entry point takes the same arguments (of the same types:
    every later call must pass values typed like ``args``).  An interpreted kernel is returned as it is.
    """
    overloads = getattr(kernel, "overloads", None)
    if overloads is None:
        return kernel
    import numba

    kernel(*args)  # compiles (or loads) the overload for these types
    return overloads[tuple(numba.typeof(a) for a in args)].entry_point
