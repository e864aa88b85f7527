"""``cached_njit``: numba's ``njit(cache=True)`` that still works where no cache can be written.

Every numba kernel of the project (``fusion`` and ``planner``) is decorated
with it. numba invalidates its on-disk cache per source file, so a kernel
should only call kernels defined in its own file: a cached caller in another
file could keep a stale inlined copy of a changed callee.
"""

from __future__ import annotations

import os
import warnings

import numba

__all__ = ["cached_njit"]

#: Whether :func:`cached_njit` has warned about a missing cache in this process.
_cache_warned = False


def cached_njit(fn=None, **kwargs):
    """``numba.njit(cache=True)`` that survives an install where no cache can be written.

    numba stores its cache in the directory ``NUMBA_CACHE_DIR`` names when it
    is set, else in ``__pycache__`` next to the source, else in the user cache
    directory (``~/.cache/numba``), using the first that is writable; when none is, it
    raises ``RuntimeError`` at decoration time. Then this decorator compiles
    without a cache instead (the code still works; each new process pays the
    compile on first call) and warns once per process, not once per kernel.
    Set ``NUMBA_CACHE_DIR`` to a writable folder to keep caching on a
    read-only install. Nothing is compiled at decoration (import) time.
    Kernels use ``error_model="numpy"`` (IEEE division, no per-division
    checks) unless told otherwise; every division in them needs a guarded
    denominator.

    Parameters
    ----------
    fn : callable, optional
        The function to compile; omitted, ``cached_njit(**kwargs)`` returns
        the decorator.
    **kwargs
        Passed to ``numba.njit`` (``cache`` is always set here).
    """
    kwargs.setdefault("error_model", "numpy")  # no ZeroDivisionError checks in hot loops

    def wrap(f):
        global _cache_warned
        try:
            return numba.njit(cache=True, **kwargs)(f)
        except RuntimeError as exc:  # no cache locator available
            if not _cache_warned:
                _cache_warned = True
                warnings.warn(
                    f"numba cannot cache {f.__name__} ({exc}); the kernels are compiled "
                    "without a cache (each new process compiles them on first use). "
                    "Set NUMBA_CACHE_DIR to a writable directory (now "
                    f"{os.environ.get('NUMBA_CACHE_DIR', 'unset')}).",
                    stacklevel=2,
                )
            return numba.njit(cache=False, **kwargs)(f)

    return wrap if fn is None else wrap(fn)
