"""JSON values as types, and reading them back checked (the comparison's ``summary.json``, a
baseline report's, the phases' caches).

A JSON value is a :data:`studies.outputs.JSONValue` (what :func:`json.loads` gives and
:func:`studies.outputs.json_ready` makes); :data:`JsonObject` is a JSON object read back (a
read-only view).  The readers (:func:`as_object`, :func:`as_float`, ...) narrow one value to
what a typed record needs, or raise a one-line ``ValueError`` naming where in the file it is.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from typing import TypeAlias, TypeVar

from studies.outputs import JSONValue

__all__ = [
    "JsonObject",
    "as_bool",
    "as_float",
    "as_int",
    "as_list",
    "as_object",
    "as_opt_bool",
    "as_opt_float",
    "as_opt_int",
    "as_opt_str",
    "as_pair",
    "as_str",
]

#: A JSON object read back (:data:`studies.outputs.JSONObject` is one being built).
JsonObject: TypeAlias = Mapping[str, JSONValue]


def _bad(where: str, want: str, value: JSONValue) -> ValueError:
    return ValueError(f"{where} = {value!r:.80} must be {want}")


def as_object(value: JSONValue, where: str) -> JsonObject:
    """``value`` as a JSON object."""
    if not isinstance(value, Mapping):
        raise _bad(where, "an object", value)
    return value


def as_list(value: JSONValue, where: str) -> Sequence[JSONValue]:
    """``value`` as a JSON array."""
    if isinstance(value, str) or not isinstance(value, Sequence):
        raise _bad(where, "an array", value)
    return value


def as_str(value: JSONValue, where: str) -> str:
    if not isinstance(value, str):
        raise _bad(where, "a text", value)
    return value


def as_bool(value: JSONValue, where: str) -> bool:
    if not isinstance(value, bool):
        raise _bad(where, "true or false", value)
    return value


def as_int(value: JSONValue, where: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise _bad(where, "an integer", value)
    return value


def as_float(value: JSONValue, where: str) -> float:
    """A number (an integer stays one, so it is written back as it was); ``null`` is NaN
    (strict JSON writes NaN as ``null``)."""
    if value is None:
        return math.nan
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise _bad(where, "a number", value)
    return value


def as_pair(value: JSONValue, where: str) -> tuple[float, float]:
    """A two-number array, e.g. an interval."""
    items = as_list(value, where)
    if len(items) != 2:
        raise _bad(where, "an array of two numbers", value)
    return as_float(items[0], f"{where}[0]"), as_float(items[1], f"{where}[1]")


_T = TypeVar("_T")


def _or_null(read: Callable[[JSONValue, str], _T]) -> Callable[[JSONValue, str], _T | None]:
    """``read``, and ``null`` read as None."""

    def read_or_none(value: JSONValue, where: str) -> _T | None:
        return None if value is None else read(value, where)

    return read_or_none


#: :func:`as_str` (:func:`as_bool`, ...), and ``null`` read as None.
as_opt_str = _or_null(as_str)
as_opt_bool = _or_null(as_bool)
as_opt_int = _or_null(as_int)
as_opt_float = _or_null(as_float)
