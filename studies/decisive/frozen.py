"""The decisive comparison's rules, frozen before the first held-out flight (protocol §3–§4).

The rules live in one TOML file of ``[[rules]]`` tables (as ``tethernet flights --rules``
reads them, ``docs/rules.md``), each under its protocol key (:data:`PROTOCOL_KEYS`: ``F_star``,
``F_BO``, ``SA``, ``C``, ``L_thr``, ``L_bi``, ``PPO_seed``, ``PPO_rel``).  :func:`freeze` builds
every rule and writes a manifest beside it (``frozen.json``):

- each rule's id, the id its held-out outcomes are stored under (content-derived for a
  policy, ``policy:<sha256 of its weights>``, and for a learned rule, ``learned:<sha256 of its
  document>``; ``fixed:<t>`` for a close time);
- the SHA-256 of every file the rule reads (a policy's weights and its JSON, a learned rule's
  JSON and npz) and of the rules file itself;
- which key stands for the protocol's L* (the best state-aware learned rule, chosen on the
  selection flights).

:func:`load_frozen` reads the manifest back and refuses, in one line, any file whose bytes or
any rule whose id changed since it was frozen, so the analysis can only read the held-out
outcomes of the rules the protocol froze.  Nothing on this path unpickles.
"""

from __future__ import annotations

import datetime as _dt
import json
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from capture.outputs import file_sha256
from capture.validation import InputError

__all__ = [
    "L_STAR_CANDIDATES",
    "MANIFEST_FORMAT",
    "PRIMARY_KEYS",
    "PROTOCOL_KEYS",
    "FrozenRule",
    "FrozenRules",
    "freeze",
    "load_frozen",
    "relative_path",
    "write_rules_file",
]

#: ``[[rules]]`` key -> the rule's name in the protocol (§4).
PROTOCOL_KEYS: dict[str, str] = {
    "F_star": "F*",
    "F_BO": "F_BO",
    "SA": "SA",
    "C": "C",
    "L_thr": "L_thr",
    "L_bi": "L_bi",
    "PPO_seed": "PPO_seed",
    "PPO_rel": "PPO_rel",
}
#: The rules among which L* is chosen (protocol §4), in the protocol's order.
L_STAR_CANDIDATES: tuple[str, ...] = ("SA", "C", "L_thr", "L_bi")
#: The manifest's format tag.
MANIFEST_FORMAT = "tethernet-decisive-frozen/1"
#: Files beside a rule's ``parameters.path`` that the rule also reads.
_SIBLING_SUFFIXES = (".json", ".safetensors", ".npz")


def _rule_files(parameters: Mapping[str, object]) -> list[Path]:
    """The files a rule reads: its ``path`` and the siblings of the same stem."""
    given = parameters.get("path")
    if not isinstance(given, str):
        return []
    path = Path(given)
    found = {path, *(path.with_suffix(s) for s in _SIBLING_SUFFIXES)}
    return sorted(p for p in found if p.is_file())


@dataclass(frozen=True)
class FrozenRule:
    """One frozen rule of the protocol.

    :ivar key: its ``[[rules]]`` key (:data:`PROTOCOL_KEYS`).
    :ivar kind: its registered rule kind (``"fixed"``, ``"policy"``, ``"learned"``, ...).
    :ivar rule_id: the id its outcomes are stored under.
    :ivar files: (path relative to the manifest's folder, SHA-256) of each file it reads.
    """

    key: str
    kind: str
    rule_id: str
    files: tuple[tuple[str, str], ...] = ()

    @property
    def name(self) -> str:
        """Its name in the protocol (``"F*"`` for ``F_star``)."""
        return PROTOCOL_KEYS[self.key]


@dataclass(frozen=True)
class FrozenRules:
    """The manifest :func:`freeze` writes: every frozen rule, and which stands for L*.

    :ivar rules: the rules, in the rules file's order.
    :ivar l_star: the key of the rule that is L* (one of :data:`L_STAR_CANDIDATES`).
    :ivar rules_file: the rules file, relative to the manifest's folder.
    :ivar rules_file_sha256: its SHA-256.
    :ivar frozen_utc: when it was frozen (ISO 8601, UTC).
    """

    rules: tuple[FrozenRule, ...]
    l_star: str
    rules_file: str
    rules_file_sha256: str
    frozen_utc: str

    def rule_ids(self) -> dict[str, str]:
        """Protocol name -> stored rule id, L* included (the chosen rule's id)."""
        out = {r.name: r.rule_id for r in self.rules}
        out["L*"] = out[PROTOCOL_KEYS[self.l_star]]
        return out

    def to_json(self) -> dict[str, object]:
        """The manifest as JSON."""
        return {
            "format": MANIFEST_FORMAT,
            "frozen_utc": self.frozen_utc,
            "rules_file": self.rules_file,
            "rules_file_sha256": self.rules_file_sha256,
            "l_star": self.l_star,
            "rules": [
                {"key": r.key, "kind": r.kind, "rule_id": r.rule_id, "files": dict(r.files)}
                for r in self.rules
            ],
        }

    @classmethod
    def from_json(cls, data: object, where: str) -> FrozenRules:
        """The manifest of :meth:`to_json`; a one-line :class:`InputError` naming the field."""
        if not isinstance(data, dict) or data.get("format") != MANIFEST_FORMAT:
            raise InputError(f"{where}: not a frozen-rules manifest (format {MANIFEST_FORMAT})")
        try:
            rules = tuple(
                FrozenRule(
                    str(r["key"]),
                    str(r["kind"]),
                    str(r["rule_id"]),
                    tuple((str(k), str(v)) for k, v in dict(r["files"]).items()),
                )
                for r in data["rules"]
            )
            out = cls(
                rules,
                str(data["l_star"]),
                str(data["rules_file"]),
                str(data["rules_file_sha256"]),
                str(data["frozen_utc"]),
            )
        except (KeyError, TypeError, ValueError, AttributeError) as err:
            raise InputError(f"{where}: malformed manifest ({err!r})") from None
        _check_keys([r.key for r in rules], out.l_star, where)
        return out


def _check_keys(keys: Sequence[str], l_star: str, where: str) -> None:
    unknown = [k for k in keys if k not in PROTOCOL_KEYS]
    if unknown:
        raise InputError(
            f"{where}: rule key(s) {', '.join(unknown)} are not the protocol's; allowed: "
            + ", ".join(PROTOCOL_KEYS)
        )
    required = ("F_star", "F_BO", "PPO_seed")
    missing = [k for k in required if k not in keys]
    if missing:
        raise InputError(f"{where}: the primary family needs the rule(s) {', '.join(missing)}")
    if l_star not in L_STAR_CANDIDATES or l_star not in keys:
        raise InputError(
            f"{where}: l_star = {l_star!r} must be the key of one of its rules among "
            + ", ".join(L_STAR_CANDIDATES)
        )


def _build(rules_file: Path) -> list[tuple[str, str, str, list[Path]]]:
    """(key, kind, rule id, files read) of every rule of ``rules_file``, each built."""
    from studies.compare.settings import load_rules_file, settings_rule

    out = []
    for entry in load_rules_file(rules_file).rules:
        rule = settings_rule(entry)
        params = entry["parameters"]
        out.append(
            (
                str(entry["key"]),
                str(entry["kind"]),
                rule.rule_id,
                _rule_files(params if isinstance(params, dict) else {}),
            )
        )
    return out


def relative_path(path: str | Path, folder: Path) -> str:
    """``path`` relative to ``folder`` (``..`` where it lies outside), in POSIX form: what a
    committed manifest or rules file records, so it reads the same in any clone."""
    return Path(os.path.relpath(Path(path).resolve(), folder.resolve())).as_posix()


def write_rules_file(path: Path, entries: Sequence[Mapping[str, object]], header: str) -> None:
    """Write ``[[rules]]`` tables (key, kind, label, parameters) as the rules file ``path``
    (what ``tethernet flights --rules`` reads), after a ``#`` comment ``header``."""
    import tomli_w

    path.write_text(header + tomli_w.dumps({"rules": list(entries)}), encoding="utf-8")


#: The primary family's rules (protocol §5) by key, L* aside.
PRIMARY_KEYS: tuple[str, ...] = ("F_star", "F_BO", "PPO_seed")


def _write_primary(rules_file: Path, l_star: str, out: Path) -> None:
    """The entries of the primary family's rules (``F_star``, ``F_BO``, ``PPO_seed`` and the
    L* rule) of ``rules_file``, as a rules file of their own at ``out`` (paths relative to
    it): the contact-robustness flights need these four only."""
    from studies.compare.settings import load_rules_file

    keep = {*PRIMARY_KEYS, l_star}
    entries = []
    for entry in load_rules_file(rules_file).rules:
        if entry["key"] not in keep:
            continue
        params = dict(entry["parameters"])  # type: ignore[arg-type]
        path = params.get("path")
        if isinstance(path, str):
            params["path"] = relative_path(path, out.parent)
        entries.append({**entry, "parameters": params})
    header = (
        f"# The primary family's rules of {rules_file.name} (written by `python -m "
        f"studies.decisive freeze`, L* = {l_star}): the contact-robustness flights' rules.\n"
    )
    write_rules_file(out, entries, header)


def freeze(rules_file: str | Path, manifest: str | Path, *, l_star: str) -> FrozenRules:
    """Build every rule of ``rules_file`` and write the manifest ``manifest`` (JSON), and
    beside it ``primary_rules.toml``: the primary family's four rules alone.

    :param rules_file: the ``[[rules]]`` file of the protocol's rules (keys of
        :data:`PROTOCOL_KEYS`; ``F_star``, ``F_BO`` and ``PPO_seed`` required).
    :param manifest: where the manifest is written (e.g. ``frozen.json`` beside it).
    :param l_star: the key of the rule chosen as L* on the selection flights.
    :raises InputError: on a bad rules file, an unknown key, a missing primary rule, or an
        ``l_star`` that is not one of the file's candidates.
    """
    rules_file, manifest = Path(rules_file), Path(manifest)
    built = _build(rules_file)
    _check_keys([k for k, _, _, _ in built], l_star, str(rules_file))
    folder = manifest.parent
    frozen = FrozenRules(
        tuple(
            FrozenRule(
                key, kind, rid, tuple((relative_path(p, folder), file_sha256(p)) for p in files)
            )
            for key, kind, rid, files in built
        ),
        l_star,
        relative_path(rules_file, folder),
        file_sha256(rules_file),
        _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
    )
    folder.mkdir(parents=True, exist_ok=True)
    manifest.write_text(json.dumps(frozen.to_json(), indent=2) + "\n", encoding="utf-8")
    _write_primary(rules_file, l_star, folder / "primary_rules.toml")
    return frozen


def load_frozen(manifest: str | Path, *, rebuild: bool = True) -> FrozenRules:
    """The manifest at ``manifest``, checked against the files on disk.

    :param rebuild: also build every rule again and check its id (loads the policies).
    :raises InputError: one line naming the file whose bytes, or the rule whose id, differ
        from what was frozen (or a malformed manifest).
    """
    manifest = Path(manifest)
    try:
        data = json.loads(manifest.read_text(encoding="utf-8"))
    except (OSError, ValueError) as err:
        raise InputError(f"{manifest}: cannot read the frozen-rules manifest ({err})") from None
    frozen = FrozenRules.from_json(data, str(manifest))
    folder = manifest.parent
    rules_file = folder / frozen.rules_file
    checks = [(rules_file, frozen.rules_file_sha256, "the rules file")]
    checks += [(folder / p, h, f"rule {r.key}") for r in frozen.rules for p, h in r.files]
    for path, expected, what in checks:
        if not path.is_file():
            raise InputError(f"{manifest}: {what}'s file {path} is missing")
        if file_sha256(path) != expected:
            raise InputError(
                f"{manifest}: {what}'s file {path} changed since it was frozen (SHA-256 differs)"
            )
    if rebuild:
        ids = {key: rid for key, _, rid, _ in _build(rules_file)}
        for r in frozen.rules:
            if ids.get(r.key) != r.rule_id:
                raise InputError(
                    f"{manifest}: rule {r.key} was frozen as {r.rule_id!r}; the rules file now "
                    f"gives {ids.get(r.key)!r}"
                )
    return frozen
