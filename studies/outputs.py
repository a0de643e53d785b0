"""What a study writes: strict JSON, and report folders that are never overwritten by surprise.

- :func:`json_ready` / :func:`dumps`: every ``--json`` output and every ``summary.json`` is
  strict JSON (``null`` for NaN and infinities, no bare ``NaN``).
- :func:`check_output_dir` / :func:`claim_output_dir` / :func:`write_text`: the one
  output-folder mechanism of every command (:mod:`capture.outputs`): a new or empty folder, or
  one holding tethernet's :data:`MARKER`; ``--force`` removes only the files the marker's
  manifest lists; writes never go through a link.
- :func:`progress_printer`: a study's progress lines (``say``), silent when not wanted.
"""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Callable, Mapping, Sequence
from typing import Any, SupportsFloat, TypeAlias

from capture.outputs import (
    MARKER,
    check_output_dir,
    claim_output_dir,
    record_outputs,
    write_text,
)

__all__ = [
    "MARKER",
    "JSONObject",
    "JSONValue",
    "check_output_dir",
    "claim_output_dir",
    "dumps",
    "json_ready",
    "progress_printer",
    "record_outputs",
    "write_text",
]


#: A value of strict JSON: what :func:`json_ready` gives and a ``summary.json`` holds (read-only
#: containers, so that e.g. a ``dict[str, float]`` is one).
JSONValue: TypeAlias = (
    "str | int | float | bool | Sequence[JSONValue] | Mapping[str, JSONValue] | None"
)

#: A JSON object being built (a ``summary.json``, an entry of one).
JSONObject: TypeAlias = "dict[str, JSONValue]"


def json_ready(x: object) -> Any:  # a JSONValue; Any while callers index into it unchecked
    """NaN/inf -> None, tuples -> lists, numpy scalars -> Python (strict JSON): a
    :data:`JSONValue`."""
    if isinstance(x, Mapping):
        return {str(k): json_ready(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [json_ready(v) for v in x]
    if isinstance(x, bool) or x is None or isinstance(x, str):
        return x
    if isinstance(x, int):
        return int(x)
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if not isinstance(x, SupportsFloat):  # a numpy scalar is one
        return str(x)
    try:
        v = float(x)
    except (TypeError, ValueError):
        return str(x)
    return v if math.isfinite(v) else None


def dumps(obj: object, *, indent: int | None = None, sort_keys: bool = False) -> str:
    """``json.dumps`` of :func:`json_ready` ``(obj)``: strict JSON (raises on a bare NaN);
    ``indent`` and ``sort_keys`` as :func:`json.dumps`'s."""
    return json.dumps(json_ready(obj), allow_nan=False, indent=indent, sort_keys=sort_keys)


def progress_printer(
    enabled: bool, *, prefix: str = "", stderr: bool = False
) -> Callable[[str], None]:
    """A study's ``say(msg)``: prints ``prefix + msg`` and flushes (on stdout, or on stderr
    with ``stderr``; the stream is looked up at each call), or does nothing unless ``enabled``."""

    def say(msg: str) -> None:
        if enabled:
            print(f"{prefix}{msg}", file=sys.stderr if stderr else None, flush=True)

    return say
