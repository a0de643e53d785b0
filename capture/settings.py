"""Reading settings files: one TOML loader, one ``[quick]`` overlay, one unknown-key check.

Every settings file of tethernet (capture configs, the policy config, the study configs) is
read with :func:`load_toml`; a file may carry a ``[quick]`` table of reduced settings that
:func:`apply_quick` merges over the rest (``[quick.section]`` into ``[section]``); loaders then
check each table's keys with :func:`check_keys`.  Every failure is an
:class:`~capture.validation.InputError` naming the file.  A config class reads its file with
:func:`read_config_file` and writes its sections back with :func:`plain_table`.
"""

from __future__ import annotations

import dataclasses
import os
import stat
import tomllib
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Any, TypeVar

from capture.validation import InputError

__all__ = ["apply_quick", "check_keys", "load_toml", "plain_table", "read_config_file"]

_T = TypeVar("_T")


#: The largest settings file read (the biggest shipped one is a few kB).
MAX_CONFIG_BYTES = 1 << 20


def read_regular_file(path: Path, limit: int, what: str) -> bytes:
    """The bytes of ``path``, a regular file of at most ``limit`` bytes.

    Opened non-blocking and checked with ``fstat`` before reading, so a FIFO (which would
    block for ever), a device such as ``/dev/zero`` (which never ends) or a folder is refused
    at once, and no more than ``limit + 1`` bytes are ever read.

    :raises InputError: one line naming the file and what is wrong.
    """
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    except OSError as err:
        raise InputError(f"cannot read {what} {path}: {err.strerror or err}") from err
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            kind = "a folder" if stat.S_ISDIR(st.st_mode) else "a FIFO, device or socket"
            raise InputError(f"{what} {path} is not a regular file ({kind})")
        if st.st_size > limit:
            raise InputError(f"{what} {path} is {st.st_size:,} bytes, over the {limit:,} allowed")
        with os.fdopen(fd, "rb", closefd=False) as fh:
            raw = fh.read(limit + 1)
    except OSError as err:
        raise InputError(f"cannot read {what} {path}: {err.strerror or err}") from err
    finally:
        os.close(fd)
    if len(raw) > limit:
        raise InputError(f"{what} {path} is over the {limit:,} bytes allowed")
    return raw


def load_toml(path: str | Path) -> dict[str, Any]:
    """The parsed contents of a UTF-8 TOML file.

    :raises InputError: if the file cannot be read, is not UTF-8 or is not valid TOML (the
        message names the file, and the line and column where tomllib gives them).
    """
    path = Path(path)
    raw = read_regular_file(path, MAX_CONFIG_BYTES, "config file")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as err:
        raise InputError(f"{path} is not UTF-8 text ({err.reason} at byte {err.start})") from err
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise InputError(f"malformed TOML in {path}: {err}") from err


def _merge(base: Mapping[str, Any], over: Mapping[str, Any]) -> dict[str, Any]:
    """``base`` with ``over`` merged in: tables recursively, every other value replaced."""
    out = dict(base)
    for key, value in over.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
            out[key] = _merge(out[key], value)
        else:
            out[key] = value
    return out


def apply_quick(data: Mapping[str, Any], *, quick: bool, path: str | Path) -> dict[str, Any]:
    """``data`` without its ``[quick]`` table, merged over it first when ``quick`` is true.

    Nested tables merge key by key (``[quick.grid] n = 10`` replaces only ``[grid] n``); any
    other value replaces the one it overlays.  ``data`` is not modified.

    :param path: the file ``data`` came from (for the message).
    :raises InputError: if ``quick`` is true and ``data`` has no ``[quick]`` table, or its
        ``quick`` entry is not a table.
    """
    rest = {k: v for k, v in data.items() if k != "quick"}
    if "quick" in data and not isinstance(data["quick"], Mapping):
        raise InputError(f"{path}: [quick] must be a table, got {data['quick']!r}")
    if not quick:
        return rest
    if "quick" not in data:
        raise InputError(
            f"{path} has no [quick] section; add one with the reduced settings or drop --quick"
        )
    return _merge(rest, data["quick"])


def check_keys(data: Mapping[str, Any], allowed: Iterable[str], *, where: str) -> None:
    """Refuse keys of ``data`` that are not in ``allowed``.

    :param where: the table in messages, e.g. ``"studies/baseline.toml [grid]"``.
    :raises InputError: ``"unknown key 'x' in <where>; allowed keys: a, b"`` (the first
        unknown key in sorted order).
    """
    names = list(allowed)
    unknown = sorted(str(k) for k in data if k not in names)
    if unknown:
        raise InputError(
            f"unknown key {unknown[0]!r} in {where}; allowed keys: {', '.join(sorted(names))}"
        )


def read_config_file(
    path: str | Path, build: Callable[[dict[str, Any]], _T], error: type[InputError]
) -> _T:
    """``build(load_toml(path))``, every failure raised as ``error``: the file's own (it names
    the file already) as it is, a bad section, key or value of ``build`` prefixed with
    ``"<path>: "``."""
    try:
        data = load_toml(path)
    except InputError as err:
        raise error(str(err)) from err
    try:
        return build(data)
    except error as err:
        raise error(f"{path}: {err}") from err


def plain_table(section: Any, *, drop_none: bool = False) -> dict[str, Any]:
    """A config section dataclass as a TOML table: tuples as lists (None values left out
    with ``drop_none``, as TOML has no null)."""
    return {
        k: list(v) if isinstance(v, tuple) else v
        for k, v in dataclasses.asdict(section).items()
        if not (drop_none and v is None)
    }
