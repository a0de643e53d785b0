"""The report as blocks (:class:`Block`) and its two renderings: self-contained HTML and
Markdown with figure files."""

from __future__ import annotations

import base64
import html
from dataclasses import dataclass
from pathlib import Path

__all__ = ["REPORT_TITLE", "Block", "html_page", "markdown_page"]


@dataclass(frozen=True)
class Block:
    """One piece of the report: ``kind`` in banner | h2 | h3 | p | table | figure | pre.

    :ivar text: heading / paragraph / banner / preformatted text, or a figure caption.
    :ivar header: table header cells.
    :ivar rows: table rows.
    :ivar figure: figure file name in ``figures/``.
    """

    kind: str
    text: str = ""
    header: tuple[str, ...] = ()
    rows: tuple[tuple[str, ...], ...] = ()
    figure: str = ""


_CSS = """
body{font-family:system-ui,sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;color:#222}
h1{font-size:1.6em}h2{border-bottom:1px solid #ccc;padding-bottom:.2em;margin-top:1.6em}
table{border-collapse:collapse;margin:.6em 0;font-size:.9em}
th,td{border:1px solid #bbb;padding:.25em .5em;text-align:left;vertical-align:top}
th{background:#f0f0f0}
figure{margin:1em 0}figure img{max-width:100%}figcaption{font-size:.9em;color:#444}
pre{background:#f6f6f6;padding:.6em;overflow-x:auto;font-size:.8em}
.banner{background:#b00020;color:#fff;font-weight:bold;padding:.8em 1em;font-size:1.1em}
#image-check{font-size:.75em;color:#666}
"""

_IMAGE_CHECK = """<script>
window.addEventListener('load', function () {
  var imgs = document.images, ok = 0, bad = 0;
  for (var i = 0; i < imgs.length; i++) {
    if (imgs[i].complete && imgs[i].naturalWidth > 0) { ok++; } else { bad++; }
  }
  var el = document.getElementById('image-check');
  el.setAttribute('data-total', String(imgs.length));
  el.setAttribute('data-loaded', String(ok));
  el.setAttribute('data-broken', String(bad));
  el.textContent = ok + ' of ' + imgs.length + ' figures loaded, ' + bad + ' broken';
});
</script>"""


#: The comparison report's title (``tethernet report``).
REPORT_TITLE = "tethernet report: learned closing policy vs fixed and scenario-aware close times"


def _title(reduced: bool, title: str) -> str:
    return ("REDUCED — " if reduced else "") + title


def html_page(blocks: list[Block], fig_dir: Path, reduced: bool, title: str = REPORT_TITLE) -> str:
    e = html.escape
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        f"<title>{e(_title(reduced, title))}</title>",
        f"<style>{_CSS}</style></head><body>",
        f"<h1>{e(_title(reduced, title))}</h1>",
    ]
    for blk in blocks:
        if blk.kind == "banner":
            parts.append(f'<div class="banner">{e(blk.text)}</div>')
        elif blk.kind in ("h2", "h3", "p"):
            parts.append(f"<{blk.kind}>{e(blk.text)}</{blk.kind}>")
        elif blk.kind == "pre":
            parts.append(f"<pre>{e(blk.text)}</pre>")
        elif blk.kind == "table":
            head = "".join(f"<th>{e(h)}</th>" for h in blk.header)
            body = "".join(
                "<tr>" + "".join(f"<td>{e(c)}</td>" for c in row) + "</tr>" for row in blk.rows
            )
            parts.append(f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>")
        elif blk.kind == "figure":
            data = base64.b64encode((fig_dir / blk.figure).read_bytes()).decode("ascii")
            parts.append(
                f'<figure><img alt="{e(blk.figure)}" src="data:image/png;base64,{data}">'
                f"<figcaption>{e(blk.text)}</figcaption></figure>"
            )
    if reduced:
        parts.append(f'<div class="banner">{e(blocks[0].text)}</div>')
    parts.append('<p id="image-check" data-loaded="" data-broken="">figures not checked</p>')
    parts.append(_IMAGE_CHECK)
    parts.append("</body></html>")
    return "\n".join(parts) + "\n"


def _md_cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def markdown_page(blocks: list[Block], reduced: bool, title: str = REPORT_TITLE) -> str:
    lines = [f"# {_title(reduced, title)}", ""]
    for blk in blocks:
        if blk.kind == "banner":
            lines += [f"> **{blk.text}**", ""]
        elif blk.kind == "h2":
            lines += [f"## {blk.text}", ""]
        elif blk.kind == "h3":
            lines += [f"### {blk.text}", ""]
        elif blk.kind == "p":
            lines += [blk.text, ""]
        elif blk.kind == "pre":
            lines += ["```", blk.text, "```", ""]
        elif blk.kind == "table":
            lines.append("| " + " | ".join(_md_cell(h) for h in blk.header) + " |")
            lines.append("|" + "---|" * len(blk.header))
            for row in blk.rows:
                lines.append("| " + " | ".join(_md_cell(c) for c in row) + " |")
            lines.append("")
        elif blk.kind == "figure":
            lines += [f"![{blk.figure}](figures/{blk.figure})", "", f"*{blk.text}*", ""]
    return "\n".join(lines) + "\n"
