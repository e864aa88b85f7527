"""Bounded reprs of untrusted values, for error messages.

A value read from a user's file (a YAML field, an array name) may be huge or
a deeply shared structure; quoting it whole in a ``ValueError`` could take
unbounded time and memory, so the readers quote it through
:func:`short_repr`.
"""

from __future__ import annotations

import reprlib
from typing import Any

__all__ = ["short_repr"]

_REPR = reprlib.Repr()
_REPR.maxlevel, _REPR.maxlist, _REPR.maxdict = 2, 4, 4
_REPR.maxstring = _REPR.maxother = 80


def short_repr(value: Any) -> str:
    """Return a bounded repr of ``value``.

    Parameters
    ----------
    value : object
        Anything; containers are cut after 4 items and 2 levels, strings and
        other reprs after about 80 characters.

    Returns
    -------
    str
    """
    return _REPR.repr(value)
