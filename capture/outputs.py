"""Output folders that never touch what is not theirs, and writes that never follow a link.

One mechanism for every command that writes a folder (``baseline``, ``report``, ``design``,
``train``, and ``evaluate``'s writes into a run folder):

* :func:`check_output_dir` (no side effects) accepts a folder that does not exist yet, an
  empty one, or one holding this tool's :data:`MARKER`; anything else is refused, ``--force``
  or not.  A folder holding a symbolic link anywhere below it is refused too (tethernet makes
  none, so a link there is someone else's and a write could go through it).
* :func:`claim_output_dir` (after the command's inputs have validated) creates the folder and
  writes the marker.  With ``force`` it first removes the files the marker's manifest lists
  as written by tethernet: regular files only, never a link, never a link's target, never a
  file outside the folder, never anything not listed.
* :func:`record_outputs` adds the regular files a command created in a claimed folder to its
  manifest (the ``tethernet`` command line calls it when a command ends, on error and Ctrl-C
  too), so that a later ``--force`` can remove them and only them.
* :func:`write_bytes` / :func:`write_text` write atomically (a fresh temporary file opened
  ``O_EXCL | O_NOFOLLOW``, then a rename), refuse a path that is a symbolic link, and with
  ``inside`` refuse a path that resolves outside that folder.

This module is the lowest layer's (it imports only :mod:`capture.validation`), so ``policy``
and ``studies`` share it.
"""

from __future__ import annotations

import hashlib
import json
import os
import stat
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

from capture.validation import InputError

__all__ = [
    "MANIFEST_FORMAT",
    "MARKER",
    "OutputDir",
    "check_no_links",
    "check_output_dir",
    "claim_output_dir",
    "file_sha256",
    "marker_command",
    "record_outputs",
    "resolve_inside",
    "write_bytes",
    "write_text",
]

#: The file naming the command that wrote a folder, with the manifest of what it wrote.
MARKER = ".tethernet-output.json"
MANIFEST_FORMAT = "tethernet-output/2"

#: Folders claimed in this process: resolved path -> (command, files present but not ours).
_CLAIMED: dict[str, tuple[str, frozenset[str]]] = {}


@dataclass(frozen=True)
class OutputDir:
    """A checked output folder (:func:`check_output_dir`), not yet touched."""

    path: Path
    command: str
    force: bool
    exists: bool
    previous: str | None = None  #: the command the marker names (None: no marker)
    listed: tuple[str, ...] = field(default=())  #: files the marker's manifest lists


def _read_marker(path: Path) -> tuple[str | None, tuple[str, ...]] | None:
    """``(command, listed files)`` of the marker in ``path``; None when there is no valid one."""
    marker = path / MARKER
    try:
        st = marker.lstat()
    except OSError:
        return None
    if not stat.S_ISREG(st.st_mode) or st.st_size > 64 << 20:
        return None
    try:
        data = json.loads(marker.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(data, dict) or not isinstance(data.get("command"), str):
        return None
    files = data.get("files", [])
    if not isinstance(files, list):
        files = []
    return data["command"], tuple(f for f in files if isinstance(f, str) and _safe_rel(f))


def marker_command(path: Path) -> str | None:
    """The command the marker in folder ``path`` names, or None."""
    got = _read_marker(Path(path))
    return None if got is None else got[0]


def _safe_rel(rel: str) -> bool:
    p = Path(rel)
    return bool(rel) and not p.is_absolute() and ".." not in p.parts and p.name != MARKER


def _walk(path: Path) -> Iterable[tuple[str, os.stat_result]]:
    """``(relative path, lstat)`` of every entry below ``path``, never following a link."""
    stack = [path]
    while stack:
        folder = stack.pop()
        try:
            entries = list(os.scandir(folder))
        except OSError:
            continue
        for entry in entries:
            full = Path(entry.path)
            try:
                st = full.lstat()
            except OSError:
                continue
            yield full.relative_to(path).as_posix(), st
            if stat.S_ISDIR(st.st_mode):
                stack.append(full)


def check_no_links(path: Path, what: str = "output folder") -> None:
    """Refuse a folder holding a symbolic link anywhere below it (tethernet makes none).

    :raises InputError: naming the first link found."""
    for rel, st in _walk(Path(path)):
        if stat.S_ISLNK(st.st_mode):
            raise InputError(
                f"{what} {path} holds a symbolic link {rel} that tethernet did not make; "
                "tethernet never writes through links: remove it or choose another folder"
            )


def check_output_dir(path: Path, command: str, *, force: bool = False) -> OutputDir:
    """Check that ``command`` (e.g. ``"tethernet baseline"``) may write folder ``path``;
    changes nothing.

    :raises InputError: (one line) when ``path`` is a link, a file, unwritable, holds a link,
        or is a non-empty folder without this tool's marker, or with the marker of another
        command and no ``force``.
    """
    path = Path(path)
    if path.is_symlink():
        raise InputError(f"output folder {path} is a symbolic link; give the folder itself")
    if path.exists() and not path.is_dir():
        raise InputError(f"output folder {path} exists and is not a directory")
    if not path.exists():
        parent = next((p for p in path.absolute().parents if p.exists()), None)
        if parent is None or not parent.is_dir():
            raise InputError(f"cannot write to output directory {path}: {parent} is not a folder")
        if not os.access(parent, os.W_OK | os.X_OK):
            raise InputError(f"cannot write to output directory {path}: {parent} cannot be written")
        return OutputDir(path, command, force, exists=False)
    if not os.access(path, os.W_OK | os.X_OK):
        raise InputError(f"cannot write to output directory {path}: permission denied")
    try:
        empty = not any(path.iterdir())
    except OSError as err:
        raise InputError(f"cannot read output folder {path}: {err.strerror or err}") from None
    if empty:
        return OutputDir(path, command, force, exists=True)
    got = _read_marker(path)
    if got is None:
        raise InputError(
            f"output folder {path} is not empty and holds no {MARKER} (tethernet did not "
            "write it); choose a new or empty folder (--force removes only files tethernet "
            "wrote, so it cannot help here)"
        )
    previous, listed = got
    if previous != command and not force:
        raise InputError(
            f"output folder {path} is not a previous output of `{command}` (it was written "
            f"by `{previous}`); choose another --out, or pass --force to remove the "
            f"{len(listed)} files tethernet wrote there and reuse it"
        )
    check_no_links(path)
    return OutputDir(path, command, force, exists=True, previous=previous, listed=listed)


def resolve_inside(folder: Path, path: Path) -> Path:
    """``path`` after checking that it is not a link and that its folder resolves inside
    ``folder``.

    :raises InputError: otherwise."""
    folder, path = Path(folder), Path(path)
    if path.is_symlink():
        raise InputError(
            f"{path} is a symbolic link; tethernet never writes through links: remove it"
        )
    root = os.path.realpath(folder)
    where = os.path.realpath(path.parent)
    if where != root and not where.startswith(root.rstrip(os.sep) + os.sep):
        raise InputError(f"{path} resolves outside the folder {folder}; refused")
    return path


def _remove_listed(out: OutputDir) -> None:
    root = out.path
    folders: set[Path] = set()
    for rel in out.listed:
        p = root / rel
        try:
            resolve_inside(root, p)
            st = p.lstat()
        except (InputError, OSError):
            continue
        if stat.S_ISREG(st.st_mode):  # never a link, a folder or a special file
            p.unlink()
            folders.update(q for q in p.parents if q != root and root in q.parents)
    for folder in sorted(folders, key=lambda q: len(q.parts), reverse=True):
        try:
            if not folder.is_symlink():
                folder.rmdir()  # only when empty
        except OSError:
            pass


def _write_marker(path: Path, command: str, files: Iterable[str]) -> None:
    data = {"format": MANIFEST_FORMAT, "command": command, "files": sorted(set(files))}
    write_text(path / MARKER, json.dumps(data, indent=1) + "\n")


def claim_output_dir(path: Path | OutputDir, command: str = "", *, force: bool = False) -> Path:
    """Make ``path`` the output folder of ``command``; returns it.

    ``path`` is a folder (checked first with :func:`check_output_dir`) or the result of that
    check.  Call it only once the command's inputs have validated: with ``force`` it removes
    the files the previous marker's manifest lists (regular files inside the folder only).

    :raises InputError: as :func:`check_output_dir`, or when the folder cannot be written.
    """
    out = path if isinstance(path, OutputDir) else check_output_dir(path, command, force=force)
    root = out.path
    keep: tuple[str, ...] = out.listed
    try:
        if out.force and out.listed:
            _remove_listed(out)
            keep = ()
        elif out.previous is not None and out.previous != out.command:
            keep = ()
        root.mkdir(parents=True, exist_ok=True)
        _write_marker(root, out.command, keep)
    except OSError as err:
        raise InputError(f"cannot write to output folder {root}: {err.strerror or err}") from err
    present = frozenset(rel for rel, _ in _walk(root)) - set(keep) - {MARKER}
    _CLAIMED[os.path.realpath(root)] = (out.command, present)
    return root


def record_outputs(path: Path | None = None) -> None:
    """Add the regular files created in claimed folders (``path``, or every folder this
    process claimed) since they were claimed to their marker's manifest."""
    keys = list(_CLAIMED) if path is None else [os.path.realpath(path)]
    for key in keys:
        if key not in _CLAIMED:
            continue
        command, foreign = _CLAIMED[key]
        root = Path(key)
        got = _read_marker(root)
        if got is None or got[0] != command:
            continue
        new = [
            rel
            for rel, st in _walk(root)
            if stat.S_ISREG(st.st_mode)
            and rel not in foreign
            and rel != MARKER
            and not rel.endswith(".tmp")
        ]
        try:
            _write_marker(root, command, [*got[1], *new])
        except (OSError, InputError):
            pass
        if path is None:
            del _CLAIMED[key]


def write_bytes(path: Path, data: bytes, *, inside: Path | None = None) -> None:
    """Write ``data`` to ``path`` atomically, never through a link.

    :param inside: the folder ``path`` must resolve inside (see :func:`resolve_inside`).
    :raises InputError: when ``path`` is a link (or resolves outside ``inside``).
    """
    path = Path(path)
    if inside is not None:
        resolve_inside(inside, path)
    elif path.is_symlink():
        raise InputError(
            f"{path} is a symbolic link; tethernet never writes through links: remove it"
        )
    tmp = path.with_name(path.name + ".tmp")
    try:
        st = tmp.lstat()
    except FileNotFoundError:
        pass
    else:
        if not stat.S_ISREG(st.st_mode):
            raise InputError(f"{tmp} is not a regular file; tethernet does not write there")
        tmp.unlink()  # a leftover of an interrupted write of ours
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0)
    fd = os.open(tmp, flags, 0o644)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.replace(tmp, path)  # replaces the name: never writes into another file's inode
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_text(path: Path, text: str, *, inside: Path | None = None) -> None:
    """:func:`write_bytes` of ``text`` in UTF-8."""
    write_bytes(path, text.encode("utf-8"), inside=inside)


def file_sha256(path: Path) -> str:
    """Hex SHA-256 of a file's bytes."""
    h = hashlib.sha256()
    with path.open("rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()
