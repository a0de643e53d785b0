"""JSON values as types, and reading them back checked (the comparison's ``summary.json``, a
baseline report's, the phases' caches).

:data:`JsonValue` is any value :func:`json.loads` gives (and :func:`studies.outputs.json_ready`
makes); :data:`JsonObject` a JSON object.  The readers (:func:`as_object`, :func:`as_float`,
...) narrow one value to what a typed record needs, or raise a one-line ``ValueError`` naming
where in the file it is.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import TypeAlias

__all__ = [
    "JsonObject",
    "JsonValue",
    "as_bool",
    "as_float",
    "as_int",
    "as_list",
    "as_object",
    "as_opt_float",
    "as_opt_int",
    "as_opt_str",
    "as_pair",
    "as_str",
]

#: A JSON value: what :func:`json.loads` returns (read-only views of arrays and objects).
JsonValue: TypeAlias = (
    str | int | float | bool | Sequence["JsonValue"] | Mapping[str, "JsonValue"] | None
)
#: A JSON object.
JsonObject: TypeAlias = Mapping[str, JsonValue]


def _bad(where: str, want: str, value: JsonValue) -> ValueError:
    return ValueError(f"{where} = {value!r:.80} must be {want}")


def as_object(value: JsonValue, where: str) -> JsonObject:
    """``value`` as a JSON object."""
    if not isinstance(value, Mapping):
        raise _bad(where, "an object", value)
    return value


def as_list(value: JsonValue, where: str) -> Sequence[JsonValue]:
    """``value`` as a JSON array."""
    if isinstance(value, str) or not isinstance(value, Sequence):
        raise _bad(where, "an array", value)
    return value


def as_str(value: JsonValue, where: str) -> str:
    if not isinstance(value, str):
        raise _bad(where, "a text", value)
    return value


def as_opt_str(value: JsonValue, where: str) -> str | None:
    return None if value is None else as_str(value, where)


def as_bool(value: JsonValue, where: str) -> bool:
    if not isinstance(value, bool):
        raise _bad(where, "true or false", value)
    return value


def as_int(value: JsonValue, where: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise _bad(where, "an integer", value)
    return value


def as_opt_int(value: JsonValue, where: str) -> int | None:
    return None if value is None else as_int(value, where)


def as_float(value: JsonValue, where: str) -> float:
    """A number (an integer stays one, so it is written back as it was); ``null`` is NaN
    (strict JSON writes NaN as ``null``)."""
    if value is None:
        return math.nan
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise _bad(where, "a number", value)
    return value


def as_opt_float(value: JsonValue, where: str) -> float | None:
    return None if value is None else as_float(value, where)


def as_pair(value: JsonValue, where: str) -> tuple[float, float]:
    """A two-number array, e.g. an interval."""
    items = as_list(value, where)
    if len(items) != 2:
        raise _bad(where, "an array of two numbers", value)
    return as_float(items[0], f"{where}[0]"), as_float(items[1], f"{where}[1]")
