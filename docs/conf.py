"""Sphinx configuration of tethernet's API reference (generated from the docstrings).

Build it (CI does, with warnings as errors)::

    .venv/bin/sphinx-build -W -b html docs build/docs/html

At the start of a build one page per public module of the five packages is written into
``docs/_api/`` (ignored by git), each an ``automodule`` of its members, so a new module is in
the reference without editing anything here.  Only ``.rst`` files are sources: the Markdown
pages beside this file are not part of the build.
"""

from __future__ import annotations

import pkgutil
import sys
from pathlib import Path
from typing import Any

from sphinx.ext.napoleon import Config as NapoleonConfig
from sphinx.ext.napoleon.docstring import GoogleDocstring

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))  # the checkout's packages, also without an install

#: The packages documented, in the order data flows through them.
PACKAGES = ("capture", "reliability", "surrogates", "policy", "studies")

project = "tethernet"
author = "tethernet developers"
extensions = ["sphinx.ext.autodoc"]  # and the Google-style sections below
source_suffix = {".rst": "restructuredtext"}
root_doc = "index"
exclude_patterns = ["_build", "results", "fidelity_data"]

# Each object is documented once, on its module's page (not again where a package re-exports
# it through __all__).
autodoc_default_options = {"members": True, "show-inheritance": True, "ignore-module-all": True}
autodoc_member_order = "bysource"
autodoc_typehints = "signature"
autodoc_typehints_format = "short"

html_theme = "alabaster"
html_title = "tethernet API"


def module_names() -> list[str]:
    """Every public module of :data:`PACKAGES` (no ``_private`` part, no ``__main__``)."""
    names: list[str] = []
    for package in PACKAGES:
        names.append(package)
        for info in pkgutil.walk_packages([str(ROOT / package)], prefix=f"{package}."):
            if not any(part.startswith("_") for part in info.name.split(".")):
                names.append(info.name)
    return names


def write_module_pages(app: Any) -> None:
    """``_api/<module>.rst`` for each module (rewritten only when it changes; the page of a
    module that is gone is removed, so a deleted module fails no build)."""
    out = Path(app.srcdir) / "_api"
    out.mkdir(exist_ok=True)
    names = module_names()
    for stale in set(out.glob("*.rst")) - {out / f"{name}.rst" for name in names}:
        stale.unlink()
    for name in names:
        page = out / f"{name}.rst"
        text = f"{name}\n{'=' * len(name)}\n\n.. automodule:: {name}\n"
        if not page.is_file() or page.read_text(encoding="utf-8") != text:
            page.write_text(text, encoding="utf-8")


#: napoleon's reading of Google-style sections, used standalone (see :func:`google_sections`).
GOOGLE_STYLE = NapoleonConfig(napoleon_numpy_docstring=False)


def google_sections(
    app: Any, what: str, name: str, obj: Any, options: Any, lines: list[str]
) -> None:
    """Google-style sections (``Attributes:``, ``Args:``, ``Returns:``) of a docstring as reST.

    Not for data and attributes: napoleon (as the ``sphinx.ext.napoleon`` extension would) reads
    their first line as ``type: text``, so a ``#:`` comment with a colon would lose its start to
    a made-up type."""
    if what not in ("data", "attribute"):
        lines[:] = GoogleDocstring(lines, GOOGLE_STYLE, app, what, name, obj, options).lines()


def setup(app: Any) -> None:
    app.connect("builder-inited", write_module_pages)
    app.connect("autodoc-process-docstring", google_sections)
