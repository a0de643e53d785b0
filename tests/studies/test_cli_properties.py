"""Property-based probes of the command line (issue 35): every bad input exits 2 with one line,
and touches nothing.

Hypothesis generates, for every command, values outside each numeric option's allowed range
(NaN, infinities, huge, negative, just past a bound) and bad files of every kind for the file
inputs (malformed or out-of-range TOML, binary garbage, folders, FIFOs, devices, dangling links;
non-stores for ``--store``).  Each probe runs ``tethernet`` in this process and must exit 2 with
exactly one ``tethernet: error: ...`` line on stderr, before any capture run.  Beside the output
folder lies a sentinel tree of files and symbolic links (a file link, a folder link, a dangling
link), and the output folder itself may hold links into it; after every probe, ``--force``
included, both are byte-identical to before (links compared by target, never followed).

Quick tier: a few hundred generated inputs in all (the ``max_examples`` below), well under a
minute on one core; no probe simulates anything.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import os
import stat
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from capture.outputs import MARKER
from capture.validation import MAX_RUNS
from studies.cli import main

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")

#: Shared by every property: no deadline (the first probe of a command imports its modules),
#: the module-scoped sentinel tree is reused on purpose.
PROBE = settings(
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
    derandomize=True,  # the same inputs on every run: a failure reproduces
)


# ---------------------------------------------------------------------------- the sentinel
def _tree(root: Path) -> dict[str, Any]:
    out: dict[str, Any] = {}
    if not root.exists() and not root.is_symlink():
        return {"": "absent"}
    for dirpath, dirnames, filenames in os.walk(root, followlinks=False):
        for name in [*dirnames, *filenames]:
            p = Path(dirpath) / name
            st_ = p.lstat()
            rel = str(p.relative_to(root))
            if stat.S_ISLNK(st_.st_mode):
                out[rel] = ("link", os.readlink(p))
            elif stat.S_ISDIR(st_.st_mode):
                out[rel] = ("dir", st_.st_mode)
            elif stat.S_ISREG(st_.st_mode):
                out[rel] = ("file", p.read_bytes(), st_.st_mode)
            else:
                out[rel] = ("special", st_.st_mode)
    return out


@pytest.fixture(scope="module")
def place(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """``place/sentinel``: files, a file link, a folder link, a dangling link;
    ``place/foreign``: a user's folder (files and links into the sentinel);
    ``place/marked``: a folder another tethernet command wrote, whose manifest is forged to
    list the sentinel's files; ``place/out``: absent (a new output folder)."""
    place = tmp_path_factory.mktemp("probe")
    s = place / "sentinel"
    (s / "sub").mkdir(parents=True)
    (s / "notes.txt").write_text("the user's notes\n")
    (s / "sub" / "data.bin").write_bytes(bytes(range(256)))
    (s / "link_file").symlink_to("notes.txt")
    (s / "link_dir").symlink_to("sub", target_is_directory=True)
    (s / "dangling").symlink_to("nowhere")
    f = place / "foreign"
    f.mkdir()
    (f / "thesis.tex").write_text("precious\n")
    (f / "to_notes").symlink_to(s / "notes.txt")
    (f / "to_sub").symlink_to(s / "sub", target_is_directory=True)
    m = place / "marked"
    m.mkdir()
    (m / "summary.json").write_text("{}\n")
    forged = ["summary.json", "../sentinel/notes.txt", str(s / "sub" / "data.bin"), "../sentinel"]
    (m / MARKER).write_text(json.dumps({"command": "tethernet report", "files": forged}))
    (m / "to_notes").symlink_to(s / "notes.txt")
    os.mkfifo(place / "fifo")
    (place / "folder").mkdir()
    (place / "dangling.toml").symlink_to(place / "no-such.toml")
    return place


@contextlib.contextmanager
def _untouched(place: Path) -> Iterator[None]:
    names = ("sentinel", "foreign", "marked", "out")
    before = {n: _tree(place / n) for n in names}
    yield
    for n in names:
        assert _tree(place / n) == before[n], f"{n} changed"


def _refused(place: Path, argv: list[str]) -> str:
    """Run ``tethernet argv`` here: exit 2, one line, nothing touched; returns the line."""
    err = io.StringIO()
    with (
        _untouched(place),
        contextlib.redirect_stderr(err),
        contextlib.redirect_stdout(io.StringIO()),
    ):
        code = main(argv)
    lines = err.getvalue().strip().splitlines()
    assert code == 2, (argv, code, lines[-5:])
    assert len(lines) == 1 and lines[0].startswith("tethernet: error: "), (argv, lines)
    return lines[0]


# ---------------------------------------------------------------------------- numeric options
def _bad_ints(lo: int, hi: int) -> st.SearchStrategy[int]:
    return st.one_of(
        st.integers(max_value=lo - 1, min_value=lo - 10**6),
        st.integers(min_value=hi + 1, max_value=hi + 10**30),
        st.sampled_from([lo - 1, hi + 1, -(2**63), 2**64]),
    )


def _bad_floats(lo: float, hi: float, lo_open: bool, hi_open: bool) -> st.SearchStrategy[float]:
    below = st.floats(max_value=lo, exclude_max=not lo_open, allow_nan=False, allow_infinity=True)
    above = st.floats(min_value=hi, exclude_min=not hi_open, allow_nan=False, allow_infinity=True)
    edges = [math.nan, math.inf, -math.inf, 1e300, -1e300, 1e-300 if lo > 1e-300 else -1e-300]
    return st.one_of(below, above, st.sampled_from(edges)).filter(
        lambda x: not ((lo < x < hi) or (x == lo and not lo_open) or (x == hi and not hi_open))
    )


WORKERS = (1, 1024)
#: command prefix (``OUT`` is the new output folder), option, kind, range
INT_OPTIONS: list[tuple[list[str], str, tuple[int, int]]] = [
    (["reliability", "--preset", "small"], "--n", (1, MAX_RUNS)),
    (["reliability", "--preset", "small"], "--seed", (0, 2**63 - 1)),
    (
        ["reliability", "--preset", "small", "--target-halfwidth", "0.1"],
        "--batch-size",
        (1, MAX_RUNS),
    ),
    (["reliability", "--preset", "small"], "--workers", WORKERS),
    (["sensitivity", "--preset", "small"], "--n-base", (2, MAX_RUNS)),
    (["sensitivity", "--preset", "small"], "--max-runs", (1, MAX_RUNS)),
    (["sensitivity", "--preset", "small"], "--workers", WORKERS),
    (["evaluate", "nowhere.safetensors"], "--n", (1, MAX_RUNS)),
    (["evaluate", "nowhere.safetensors"], "--n-eval", (1, MAX_RUNS)),
    (["evaluate", "nowhere.safetensors"], "--seed", (0, 2**63 - 1)),
    (["evaluate", "nowhere.safetensors"], "--workers", WORKERS),
    (["train", "--out", "OUT"], "--total-steps", (1, 10**10)),
    (["train", "--out", "OUT"], "--envs", (1, 256)),
    (["train", "--out", "OUT"], "--seeds", (1, 100)),
    (["baseline", "--quick", "--out", "OUT"], "--workers", WORKERS),
    (["report", "--quick", "--out", "OUT"], "--workers", WORKERS),
    (["design", "--quick", "--out", "OUT"], "--workers", WORKERS),
    (["flights", "--preset", "small", "--store", "OUT"], "--n", (1, MAX_RUNS)),
    (["flights", "--preset", "small", "--store", "OUT"], "--seed", (0, 2**63 - 1)),
    (["flights", "--preset", "small", "--store", "OUT"], "--workers", WORKERS),
    (["flights", "--preset", "small", "--store", "OUT"], "--start", (0, MAX_RUNS)),
]
FLOAT_OPTIONS: list[tuple[list[str], str, tuple[float, float, bool, bool]]] = [
    (["reliability", "--preset", "small"], "--close-time-s", (0.0, 60.0, False, False)),
    (["reliability", "--preset", "small"], "--target-halfwidth", (1e-3, 0.5, False, True)),
    (["reliability", "--preset", "small"], "--scheduler-timeout-s", (0.0, 3600.0, True, False)),
    (["sensitivity", "--preset", "small"], "--noise-scale-max", (0.0, 10.0, True, False)),
    (["sensitivity", "--preset", "small"], "--close-time-s", (0.0, 60.0, False, False)),
    (["simulate", "--preset", "small"], "--close-time-s", (0.0, 60.0, False, False)),
    (["simulate", "--preset", "small"], "--record-interval-s", (0.0, math.inf, True, True)),
    (["baseline", "--quick", "--out", "OUT"], "--scheduler-timeout-s", (0.0, 3600.0, True, False)),
    (["design", "--quick", "--out", "OUT"], "--scheduler-timeout-s", (0.0, 3600.0, True, False)),
    (
        ["flights", "--preset", "small", "--store", "OUT"],
        "--grid-step-s",
        (0.0, math.inf, True, True),
    ),
    (
        ["flights", "--preset", "small", "--store", "OUT"],
        "--grid-start-s",
        (0.0, math.inf, False, True),
    ),
]


@st.composite
def _int_probe(draw: st.DrawFn) -> list[str]:
    prefix, option, (lo, hi) = draw(st.sampled_from(INT_OPTIONS))
    return [*prefix, f"{option}={draw(_bad_ints(lo, hi))}"]


@st.composite
def _float_probe(draw: st.DrawFn) -> list[str]:
    prefix, option, (lo, hi, lo_open, hi_open) = draw(st.sampled_from(FLOAT_OPTIONS))
    return [*prefix, f"{option}={draw(_bad_floats(lo, hi, lo_open, hi_open))!r}"]


def _with_out(place: Path, argv: list[str]) -> list[str]:
    return [str(place / "out") if a == "OUT" else a for a in argv]


@settings(PROBE, max_examples=120)
@given(argv=_int_probe())
def test_every_bad_integer_option_exits_2_in_one_line(place: Path, argv: list[str]) -> None:
    option = argv[-1].split("=")[0]
    line = _refused(place, _with_out(place, argv))
    assert option in line or "workers" in line, line


@settings(PROBE, max_examples=100)
@given(argv=_float_probe())
def test_every_bad_float_option_exits_2_in_one_line(place: Path, argv: list[str]) -> None:
    option = argv[-1].split("=")[0]
    line = _refused(place, _with_out(place, argv))
    assert option in line or option.lstrip("-").replace("-", "_") in line, line


# ---------------------------------------------------------------------------- file inputs
#: (command prefix, the file option); each probe gives a bad file there
FILE_OPTIONS: list[tuple[list[str], str]] = [
    (["simulate", "--preset", "small"], "--config"),
    (["reliability", "--preset", "small"], "--config"),
    (["sensitivity", "--preset", "small"], "--config"),
    (["train", "--out", "OUT"], "--config"),
    (["baseline", "--out", "OUT"], "--config"),
    (["report", "--out", "OUT"], "--config"),
    (["design", "--out", "OUT"], "--config"),
    (["reliability", "--preset", "small", "--n", "1"], "--store"),
    (["flights", "--preset", "small", "--store", "OUT"], "--config"),
    (["flights", "--preset", "small", "--n", "1", "--grid-start-s", "0.2"], "--store"),
    (["flights", "--preset", "small", "--store", "OUT"], "--read-store"),
]

_MARGINS = [
    "close_delay_margin_s",
    "launch_velocity_margin_m_s",
    "corner_position_margin_m",
    "target_orientation_margin_rad",
]
_bad_number = st.one_of(
    st.sampled_from(["nan", "inf", "-inf", "1e300", "-1.0", '"text"', "[]", "true"]),
    st.floats(min_value=1e3, max_value=1e308).map(repr),
)


@st.composite
def _bad_toml(draw: st.DrawFn) -> bytes:
    kind = draw(st.sampled_from(["margin", "unknown", "garbage", "binary"]))
    if kind == "margin":
        key = draw(st.sampled_from(_MARGINS))
        value = draw(_bad_number)
        if key != "close_delay_margin_s" and value not in ('"text"', "[]", "true"):
            value = f"[{value}, 0.0, 0.0]"
        return f"[uncertainty]\n{key} = {value}\n".encode()
    if kind == "unknown":
        name = draw(st.from_regex(r"[a-z][a-z_]{2,12}", fullmatch=True))
        return f"[{name}x]\nvalue = 1\n".encode()
    if kind == "garbage":
        return b"= = [\n" + draw(st.binary(max_size=64))
    return b"\xff\xfe" + draw(st.binary(min_size=1, max_size=64))


@st.composite
def _file_probe(draw: st.DrawFn) -> tuple[list[str], str, Any]:
    prefix, option = draw(st.sampled_from(FILE_OPTIONS))
    special = ["fifo", "folder", "dangling.toml", "/dev/zero", "/dev/null"]
    if option in ("--store", "--read-store"):
        kind = draw(
            st.one_of(
                st.sampled_from([*special[:2], "/dev/zero", "missing/x.sqlite"]),
                st.binary(min_size=1, max_size=200).filter(lambda b: not b.startswith(b"SQLite")),
            )
        )
    else:
        kind = draw(st.one_of(st.sampled_from(special), _bad_toml()))
    return prefix, option, kind


@settings(PROBE, max_examples=100)
@given(probe=_file_probe())
def test_every_bad_file_input_exits_2_in_one_line(place: Path, probe: Any) -> None:
    prefix, option, kind = probe
    if isinstance(kind, bytes):
        path = place / ("input.sqlite" if option == "--store" else "input.toml")
        path.write_bytes(kind)
    else:
        path = Path(kind) if kind.startswith("/") else place / kind
    try:
        _refused(place, [*_with_out(place, prefix), option, str(path)])
    finally:
        if isinstance(kind, bytes):
            path.unlink()


# ---------------------------------------------------------------------------- --force
_FAILING_RUNNER = ["--backend", "dask", "--scheduler", "tcp://127.0.0.1:1"]
_FAILING_RUNNER += ["--scheduler-timeout-s", "0.5"]


@st.composite
def _force_probe(draw: st.DrawFn) -> list[str]:
    command = draw(st.sampled_from(["baseline", "report", "design", "train"]))
    folder = draw(st.sampled_from(["foreign", "marked", "sentinel", "sentinel/link_dir"]))
    why = draw(st.sampled_from(["runner", "workers", "config"]))
    argv = [command, "--out", f"PLACE/{folder}", "--force"]
    if command != "train":
        argv.append("--quick")
        if why == "runner":
            argv += _FAILING_RUNNER
        elif why == "workers":
            argv += ["--workers", str(draw(_bad_ints(1, 1024)))]
        else:
            argv += ["--config", "PLACE/fifo"]
    elif why == "config":
        argv += ["--config", "PLACE/folder"]
    else:
        argv += ["--envs", str(draw(_bad_ints(1, 256)))]
    return argv


@settings(PROBE, max_examples=40)
@given(argv=_force_probe())
def test_force_never_touches_links_or_what_is_not_tethernets(place: Path, argv: list[str]) -> None:
    argv = [a.replace("PLACE", str(place)) for a in argv]
    _refused(place, argv)


@settings(PROBE, max_examples=40)
@given(
    files=st.lists(
        st.one_of(
            st.sampled_from(
                [
                    "summary.json",
                    "figures/a.png",
                    "../sentinel/notes.txt",
                    "..",
                    ".",
                    "figures",
                    "../sentinel/sub/data.bin",
                    "/etc/passwd",
                    MARKER,
                    "sub/../../sentinel/notes.txt",
                ]
            ),
            st.from_regex(r"[a-z./]{1,20}", fullmatch=True),
        ),
        max_size=8,
    )
)
def test_force_removes_at_most_the_listed_regular_files_inside(
    place: Path, tmp_path_factory: pytest.TempPathFactory, files: list[str]
) -> None:
    """Whatever a manifest lists, --force removes only regular files inside the folder."""
    from capture.outputs import claim_output_dir

    out = place / "claimed"
    (out / "figures").mkdir(parents=True, exist_ok=True)
    for name in ("summary.json", "figures/a.png", "keep.txt"):
        (out / name).write_text(name)
    (out / MARKER).write_text(json.dumps({"command": "tethernet report", "files": files}))
    with _untouched(place):
        claim_output_dir(out, "tethernet baseline", force=True)
    inside = {str(Path(f)) for f in files}
    for name in ("summary.json", "figures/a.png", "keep.txt"):
        assert (out / name).exists() == (name not in inside), (name, files)
    for p in out.rglob("*"):
        if p.is_file() and p.name != MARKER:
            p.unlink()
