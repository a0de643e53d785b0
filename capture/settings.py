"""Settings files: one way to declare a settings section, one loader, one ``[quick]`` overlay.

A settings class is a frozen dataclass whose fields are declared with :func:`setting`: the
TOML ``[section] key`` it is read from, its unit, range or choices, and its meaning::

    @dataclass(frozen=True)
    class GridSettings:
        step_s: float = setting(1.0, toml="grid.step_s", unit="s", minimum=0.0,
                                exclusive_minimum=True, doc="grid spacing")
        quick: dict[str, Any] = field(default_factory=dict, repr=False)

        def __post_init__(self) -> None:
            check_settings(self)  # every declared type, range and choice

:func:`load_settings_file` is the one loader of such a class: it reads the file with
:func:`load_toml`, refuses an unknown section or key (naming the file and listing the known
ones), maps ``[section] key`` onto the fields, builds the class (whose validation messages are
prefixed with the file) and, with ``quick``, lays the file's ``[quick]`` table over it with
:func:`apply_quick`.  ``[quick]`` has the same schema as the file (``[quick.grid] step_s =
2.0``; a flat ``[quick]`` key naming a settings *field*, ``grid_step_s = 2.0``, is read as
before): its values replace the full ones (tables merge key by key) and the settings are marked
``reduced``.  Every failure is one line, an :class:`~capture.validation.InputError` naming the
file, the field, the value and the allowed range.  Config classes with nested section
dataclasses (the capture and policy configs) read their file with :func:`read_config_file`
and write it back with :func:`plain_table`.
"""

from __future__ import annotations

import dataclasses
import os
import stat
import tomllib
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

from capture.validation import InputError, check_choice, check_float, check_int

__all__ = [
    "Setting",
    "apply_quick",
    "check_keys",
    "check_settings",
    "load_settings_file",
    "load_toml",
    "plain_table",
    "read_config_file",
    "section_values",
    "setting",
    "setting_label",
    "settings_keys",
    "settings_reference",
]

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


# --- declaring a settings section ---------------------------------------------------------

#: The metadata key of a :func:`setting` field.
SETTING = "tethernet.setting"

#: The value kinds :meth:`Setting.check` knows (``""``: checked by the class itself).
KINDS = ("int", "float", "bool", "choice", "text", "path", "numbers", "table", "")


@dataclass(frozen=True)
class Setting:
    """How one field of a settings dataclass is written in a TOML file and what it allows.

    :param section: the TOML table (``"optimiser"``).
    :param key: its key in that table (``"budget_runs"``); ``""``: the whole table (or the
        top-level array of tables) is the field's value.
    :param kind: ``"int"``, ``"float"``, ``"bool"``, ``"choice"``, ``"text"``, ``"path"``
        (a file, relative to the settings file when ``relative``), ``"numbers"`` (``size``
        numbers), ``"table"`` or ``""`` (checked by the class).
    :param unit: the unit of the value (``"s"``, ``"m"``, ``"runs"``; documentation).
    :param minimum: smallest allowed value (int, float, numbers), inclusive unless
        ``exclusive_minimum``.
    :param maximum: largest allowed value (inclusive).
    :param choices: the allowed values of a ``"choice"``.
    :param optional: None is allowed (the field's "unset").
    :param size: how many numbers a ``"numbers"`` value has.
    :param relative: a ``"path"`` written relative to the settings file is resolved against
        the file's folder when the file is read.
    :param doc: what the setting means.
    """

    section: str
    key: str
    kind: str = ""
    unit: str = ""
    minimum: float | None = None
    maximum: float | None = None
    exclusive_minimum: bool = False
    choices: tuple[str, ...] | None = None
    optional: bool = False
    size: int | None = None
    relative: bool = False
    doc: str = ""

    @property
    def label(self) -> str:
        """``[section] key`` as the file writes it (``[section]`` for a whole table)."""
        return f"[{self.section}] {self.key}" if self.key else f"[{self.section}]"

    def check(self, value: Any) -> None:
        """Refuse a value of the wrong type or outside the range.

        :raises InputError: ``"[section] key = value: expected ..."``.
        """
        if value is None and self.optional:
            return
        label, kind = self.label, self.kind
        if kind == "int":
            lo, hi = self.minimum, self.maximum
            check_int(label, value, minimum=_int_or_none(lo), maximum=_int_or_none(hi))
        elif kind == "float":
            check_float(
                label,
                value,
                minimum=self.minimum,
                maximum=self.maximum,
                exclusive_minimum=self.exclusive_minimum,
            )
        elif kind == "bool" and not isinstance(value, bool):
            raise InputError(f"{label} = {value!r}: expected true or false")
        elif kind == "choice":
            check_choice(label, value, self.choices or ())
        elif kind in ("text", "path") and not isinstance(value, str):
            raise InputError(
                f"{label} = {value!r}: expected a {'path' if kind == 'path' else 'text'}"
            )
        elif kind == "numbers":
            if not isinstance(value, tuple | list) or len(value) != self.size:
                raise InputError(f"{label} = {value!r}: expected {self.size} numbers")
            for v in value:
                check_float(label, v, minimum=self.minimum, maximum=self.maximum)
        elif kind == "table" and not isinstance(value, Mapping):
            raise InputError(f"{label} = {value!r}: expected a table")


def _int_or_none(value: float | None) -> int | None:
    return None if value is None else int(value)


def setting(
    default: Any = dataclasses.MISSING,
    *,
    toml: str,
    kind: str | None = None,
    unit: str = "",
    minimum: float | None = None,
    maximum: float | None = None,
    exclusive_minimum: bool = False,
    choices: tuple[str, ...] | None = None,
    size: int | None = None,
    relative: bool = False,
    optional: bool | None = None,
    doc: str = "",
    default_factory: Callable[[], Any] | None = None,
    repr: bool = True,
) -> Any:
    """A settings dataclass field read from the TOML key ``toml`` (``"section.key"``, or
    ``"section"`` for a whole table); the other arguments are :class:`Setting`'s.

    ``kind`` defaults from ``default``: a bool, int, float, or a str with ``choices``;
    ``optional`` (None allowed) defaults to a None default.
    """
    section, _, key = toml.partition(".")
    if kind is None:
        sample = default
        kind = (
            "choice" if choices is not None
            else "bool" if isinstance(sample, bool)
            else "int" if isinstance(sample, int)
            else "float" if isinstance(sample, float)
            else "table" if default_factory is dict
            else ""
        )  # fmt: skip
    if kind not in KINDS:
        raise ValueError(f"setting {toml!r}: kind {kind!r} is not one of {KINDS}")
    meta = Setting(
        section=section,
        key=key,
        kind=kind,
        unit=unit,
        minimum=minimum,
        maximum=maximum,
        exclusive_minimum=exclusive_minimum,
        choices=choices,
        optional=default is None if optional is None else optional,
        size=size,
        relative=relative,
        doc=doc,
    )
    if default_factory is not None:
        return dataclasses.field(
            default_factory=default_factory, metadata={SETTING: meta}, repr=repr
        )
    return dataclasses.field(default=default, metadata={SETTING: meta}, repr=repr)


def _settings_of(cls: Any) -> list[tuple[str, Setting]]:
    return [(f.name, f.metadata[SETTING]) for f in dataclasses.fields(cls) if SETTING in f.metadata]


def settings_keys(cls: Any) -> dict[tuple[str, str], str]:
    """``(section, key) -> field name`` of a settings class (``key`` ``""``: a whole table)."""
    return {(s.section, s.key): name for name, s in _settings_of(cls)}


def setting_label(cls: Any, name: str) -> str:
    """``[section] key`` of field ``name`` of a settings class (the name if undeclared)."""
    meta = next((s for n, s in _settings_of(cls) if n == name), None)
    return name if meta is None else meta.label


def section_values(settings: Any, section: str) -> dict[str, Any]:
    """``{key: value}`` of one ``[section]`` of a settings object, keyed as its file writes
    them (so a section whose keys are another settings class's fields passes on whole)."""
    return {
        s.key: getattr(settings, name) for name, s in _settings_of(settings) if s.section == section
    }


def _number_words(value: float) -> str:
    return str(int(value)) if float(value).is_integer() else f"{value:g}"


def _range_words(meta: Setting) -> str:
    """``[1, 64]``, ``> 0``, ``>= 0``, ``3 numbers``, or the kind."""
    lo, hi = meta.minimum, meta.maximum
    if lo is not None and hi is not None:
        words = f"{'(' if meta.exclusive_minimum else '['}{_number_words(lo)}, {_number_words(hi)}]"
    elif lo is not None:
        words = f"{'>' if meta.exclusive_minimum else '>='} {_number_words(lo)}"
    elif hi is not None:
        words = f"<= {_number_words(hi)}"
    else:
        words = "" if meta.kind == "numbers" else meta.kind
    if meta.kind == "numbers":
        words = f"{meta.size} numbers {words}".strip()
    return words


def settings_reference(cls: Any) -> str:
    """A Markdown table of the settings a file of class ``cls`` may hold, from the fields'
    declarations: ``[section] key``, default, unit, allowed values and meaning, in field
    order."""
    rows = ["| key | default | unit | allowed | meaning |", "|---|---|---|---|---|"]
    for f in dataclasses.fields(cls):
        meta = f.metadata.get(SETTING)
        if meta is None:
            continue
        if f.default is not dataclasses.MISSING:
            default = repr(f.default)
        elif f.default_factory is not dataclasses.MISSING:
            default = repr(f.default_factory())
        else:
            default = ""
        if meta.choices is not None:
            allowed = ", ".join(repr(c) for c in meta.choices)
        else:
            allowed = _range_words(meta)
        if meta.optional:
            allowed = f"{allowed} or unset" if allowed else "or unset"
        rows.append(f"| `{meta.label}` | `{default}` | {meta.unit} | {allowed} | {meta.doc} |")
    return "\n".join(rows) + "\n"


def check_settings(obj: Any) -> None:
    """Check every declared field of a settings dataclass (:meth:`Setting.check`), in field
    order; a class calls it first in its ``__post_init__``, then checks what its fields must
    satisfy together."""
    for name, meta in _settings_of(obj):
        meta.check(getattr(obj, name))


# --- the one loader and the one [quick] overlay --------------------------------------------


def _nested_quick(cls: Any, quick: Mapping[str, Any], path: Path) -> dict[str, Any]:
    """A ``[quick]`` table in the file's own schema: ``[quick.section]`` tables as they are,
    a flat key naming a settings field (the older form) moved into its section."""
    keys = settings_keys(cls)
    sections = {s for s, _ in keys}
    where = {name: (section, key) for (section, key), name in keys.items()}
    nested: dict[str, Any] = {}
    for name, value in quick.items():
        if name in sections and (isinstance(value, Mapping) or (name, "") in keys):
            nested[name] = (
                _merge(nested.get(name, {}), value) if isinstance(value, Mapping) else value
            )
        elif name in where:
            section, key = where[name]
            if key:
                nested.setdefault(section, {})[key] = value
            else:
                nested[section] = value
        else:
            raise InputError(
                f"unknown key {name!r} in {path} [quick]; allowed: [quick.<section>] tables "
                f"({', '.join(sorted(sections))}) or the settings fields "
                f"{', '.join(sorted(where))}"
            )
    return nested


def _field_values(cls: Any, data: Mapping[str, Any], path: Path, prefix: str) -> dict[str, Any]:
    """``{field: value}`` of the sections of ``data`` (TOML arrays as tuples); unknown
    sections and keys refused, naming the file and the known ones."""
    keys = settings_keys(cls)
    sections = sorted({s for s, _ in keys})
    metas = dict(_settings_of(cls))
    values: dict[str, Any] = {}
    for section, table in data.items():
        if section not in sections:
            raise InputError(
                f"unknown section [{prefix}{section}] in {path}; allowed sections: "
                f"{', '.join(f'[{prefix}{s}]' for s in sections)}"
            )
        if (section, "") in keys:
            values[keys[(section, "")]] = dict(table) if isinstance(table, Mapping) else table
            continue
        if not isinstance(table, Mapping):
            raise InputError(f"{path} [{prefix}{section}] must be a table, got {table!r}")
        check_keys(table, [k for s, k in keys if s == section], where=f"{path} [{prefix}{section}]")
        for key, value in table.items():
            name = keys[(section, key)]
            if isinstance(value, list):
                value = tuple(value)
            if metas[name].relative and isinstance(value, str) and value:
                p = Path(value)
                value = str(p if p.is_absolute() else (path.parent / p).resolve())
            values[name] = value
    return values


def _prefixed(err: InputError, where: object) -> InputError:
    out = type(err)(f"{where} {err}")
    out.__cause__ = err
    return out


def apply_quick(settings: _T, over: Mapping[str, Any] | None = None, *, where: object = None) -> _T:
    """``settings`` with the ``[quick]`` values ``over`` (default: its ``quick`` field, as
    :func:`load_settings_file` stores it) in place of the full ones and marked ``reduced``
    (and ``quick_applied``, where the class has that field).

    The one meaning of ``[quick]``: each value replaces the full one; a table (a ``dict``
    field) merges key by key.  The class validates the result as it validates any settings.

    :param over: ``{field name: value}``.
    :param where: how a validation message names the settings (e.g. ``"f.toml (with
        [quick])"``); None: the message as it is.
    :raises InputError: the class's, prefixed with ``where``.
    """
    if over is None:
        over = settings.quick  # type: ignore[attr-defined]
    names = {f.name for f in dataclasses.fields(settings)}  # type: ignore[arg-type]
    changes: dict[str, Any] = {}
    for name, value in over.items():
        current = getattr(settings, name)
        both = isinstance(current, Mapping) and isinstance(value, Mapping)
        changes[name] = _merge(current, value) if both else value
    flags = {flag: True for flag in ("reduced", "quick_applied") if flag in names}
    try:
        return dataclasses.replace(settings, **changes, **flags)  # type: ignore[type-var]
    except InputError as err:
        raise (err if where is None else _prefixed(err, where)) from err


def load_settings_file(
    cls: Callable[..., _T],
    path: str | Path,
    *,
    quick: bool = False,
    prepare: Callable[[dict[str, Any], Path], dict[str, Any]] | None = None,
    **extra: Any,
) -> _T:
    """The settings of class ``cls`` (declared with :func:`setting`) in the TOML file
    ``path``, its ``[quick]`` table applied when ``quick`` (:func:`apply_quick`).

    The ``[quick]`` overlay is validated whether or not it is applied (a file is checked
    whole).  A class with a ``quick`` field keeps the ``[quick]`` values there (``{field:
    value}``), so that :func:`apply_quick` can apply them later.

    :param prepare: rewrites the parsed file first (e.g. an older form of a table).
    :param extra: more field values (not from the file).
    :raises InputError: one line naming the file: unreadable or malformed, an unknown section
        or key (with the known ones), a bad value (its ``[section] key``, the value and the
        allowed range; ``(with [quick])`` when the overlay made it), or ``quick`` on a file
        without ``[quick]``.
    """
    path = Path(path)
    data = load_toml(path)
    if prepare is not None:
        data = prepare(data, path)
    quick_table = data.pop("quick", None)
    if quick_table is not None and not isinstance(quick_table, Mapping):
        raise InputError(f"{path}: [quick] must be a table, got {quick_table!r}")
    if quick and quick_table is None:
        raise InputError(
            f"{path} has no [quick] section; add one with the reduced settings or drop --quick"
        )
    values = _field_values(cls, data, path, "")
    over = (
        _field_values(cls, _nested_quick(cls, quick_table, path), path, "quick.")
        if quick_table
        else {}
    )
    if "quick" in {f.name for f in dataclasses.fields(cls)}:  # type: ignore[arg-type]
        values["quick"] = over
    try:
        settings = cls(**values, **extra)
    except InputError as err:
        raise _prefixed(err, path) from err
    if quick_table is None:
        return settings
    # the overlay is validated whether or not it is applied: a file is checked whole
    reduced = apply_quick(settings, over, where=f"{path} (with [quick])")
    return reduced if quick else settings
