"""What a study writes: strict JSON, and report folders that are never overwritten by surprise.

- :func:`json_ready` / :func:`dumps`: every ``--json`` output and every ``summary.json`` is
  strict JSON (``null`` for NaN and infinities, no bare ``NaN``).
- :func:`claim_output_dir`: a ``tethernet baseline`` / ``tethernet report`` folder is refused
  when it is not empty and not a previous output of the same command (marked by
  :data:`MARKER`), unless ``force``; symlinks inside a claimed folder are removed (the links
  only), and :func:`write_text` never writes through one.
- :func:`progress_printer`: a study's progress lines (``say``), silent when not wanted.
"""

from __future__ import annotations

import json
import math
import os
import sys
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from capture.validation import InputError

__all__ = ["MARKER", "claim_output_dir", "dumps", "json_ready", "progress_printer", "write_text"]

#: The file naming the command that wrote a folder.
MARKER = ".tethernet-output.json"


def json_ready(x: Any) -> Any:
    """NaN/inf -> None, tuples -> lists, numpy scalars -> Python (strict JSON)."""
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
    try:
        v = float(x)
    except (TypeError, ValueError):
        return str(x)
    return v if math.isfinite(v) else None


def dumps(obj: Any, **kwargs: Any) -> str:
    """``json.dumps`` of :func:`json_ready` ``(obj)``: strict JSON (raises on a bare NaN)."""
    return json.dumps(json_ready(obj), allow_nan=False, **kwargs)


def _marker_command(path: Path) -> str | None:
    marker = path / MARKER
    if marker.is_symlink() or not marker.is_file():
        return None
    try:
        data = json.loads(marker.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return data.get("command") if isinstance(data, dict) else None


def claim_output_dir(path: Path, command: str, *, force: bool = False) -> Path:
    """Make ``path`` the output folder of ``command`` (e.g. ``"tethernet baseline"``).

    A missing or empty folder, or one a previous run of the same command wrote (its
    :data:`MARKER` names the command), is used; anything else is refused unless ``force``.
    Symlinks inside the folder are removed (the links, not their targets), so nothing the
    command writes there (figures, stores, reports) goes through one.

    :raises InputError: when ``path`` is a file, a symlink, unwritable, or a non-empty folder
        that is not a previous output of ``command`` (and ``force`` is false).
    """
    path = Path(path)
    if path.is_symlink():
        raise InputError(f"output folder {path} is a symlink; give the folder itself")
    if path.exists() and not path.is_dir():
        raise InputError(f"output directory {path} exists and is not a directory")
    if path.is_dir() and any(path.iterdir()) and not force:
        previous = _marker_command(path)
        if previous != command:
            found = f"it was written by `{previous}`" if previous else f"no {MARKER}"
            raise InputError(
                f"output folder {path} is not empty and is not a previous output of "
                f"`{command}` ({found}); choose another --out, or pass --force to overwrite it"
            )
    try:
        path.mkdir(parents=True, exist_ok=True)
        _drop_symlinks(path)
        write_text(path / MARKER, json.dumps({"command": command}) + "\n")
    except OSError as err:
        raise InputError(f"cannot write to output directory {path}: {err.strerror or err}") from err
    return path


def _drop_symlinks(path: Path) -> None:
    """Remove every symlink inside ``path`` (the links, never what they point to), so that no
    file the command writes there goes through one."""
    for root, dirs, files in os.walk(path, followlinks=False):
        for name in [*dirs, *files]:
            entry = Path(root) / name
            if entry.is_symlink():
                entry.unlink()


def write_text(path: Path, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path``, replacing a symlink there instead of following it."""
    path = Path(path)
    if path.is_symlink():
        path.unlink()
    flags = os.O_WRONLY | os.O_CREAT | os.O_TRUNC | getattr(os, "O_NOFOLLOW", 0)
    fd = os.open(path, flags, 0o644)
    with os.fdopen(fd, "w", encoding="utf-8") as fh:
        fh.write(text)


def progress_printer(
    enabled: bool, *, prefix: str = "", stderr: bool = False
) -> Callable[[str], None]:
    """A study's ``say(msg)``: prints ``prefix + msg`` and flushes (on stdout, or on stderr
    with ``stderr``; the stream is looked up at each call), or does nothing unless ``enabled``."""

    def say(msg: str) -> None:
        if enabled:
            print(f"{prefix}{msg}", file=sys.stderr if stderr else None, flush=True)

    return say
