"""A report as a list of blocks, written both as Markdown (report.md) and as one HTML page (report.html).

Blocks: ("h1" | "h2" | "p", text), ("img", path, caption), ("table", header, rows), ("code", text).
Text may hold `code` spans and [links](target); image and link paths are relative to the report's folder,
so the folder can be moved or served as it is.
"""

from __future__ import annotations

import html
import re
from pathlib import Path

from egotrav.files import write_text

#: The style sheet of every page, one line per group of rules.
_STYLE_LINES = (
    "body{font-family:system-ui,sans-serif;max-width:980px;margin:2em auto;padding:0 1em;line-height:1.5;color:#222}",
    "img{max-width:100%;border:1px solid #ddd;margin:.3em 0}figure{margin:1em 0}figcaption{color:#555;font-size:.9em}",
    "table{border-collapse:collapse;margin:1em 0}td,th{border:1px solid #ccc;padding:.25em .6em;text-align:left}",
    "th{background:#f4f4f4}code,pre{background:#f6f6f6;border-radius:3px}pre{padding:.8em;overflow-x:auto}",
)
STYLE = "\n".join(_STYLE_LINES)


def _inline_html(text: str) -> str:
    escaped = html.escape(str(text), quote=False)
    escaped = re.sub(r"`([^`]+)`", r"<code>\1</code>", escaped)
    return re.sub(r"\[([^\]]+)\]\(([^)]+)\)", lambda m: f'<a href="{html.escape(m[2])}">{m[1]}</a>', escaped)


def to_markdown(blocks: list[tuple]) -> str:
    lines = []
    for kind, *content in blocks:
        if kind in ("h1", "h2"):
            lines += [("# " if kind == "h1" else "## ") + content[0], ""]
        elif kind == "p":
            lines += [content[0], ""]
        elif kind == "img":
            path, caption = content
            lines += [f"![{caption}]({path})", "", f"*{caption}*", ""]
        elif kind == "table":
            header, rows = content
            lines += ["| " + " | ".join(header) + " |", "| " + " | ".join("---" for _ in header) + " |"]
            lines += ["| " + " | ".join(str(cell) for cell in row) + " |" for row in rows] + [""]
        elif kind == "code":
            lines += ["```sh", content[0], "```", ""]
    return "\n".join(lines)


def to_html(blocks: list[tuple], title: str) -> str:
    body = []
    for kind, *content in blocks:
        if kind in ("h1", "h2"):
            body.append(f"<{kind}>{_inline_html(content[0])}</{kind}>")
        elif kind == "p":
            body.append(f"<p>{_inline_html(content[0])}</p>")
        elif kind == "img":
            path, caption = content
            body.append(
                f'<figure><img src="{html.escape(str(path))}" alt="{html.escape(caption)}">'
                f"<figcaption>{_inline_html(caption)}</figcaption></figure>"
            )
        elif kind == "table":
            header, rows = content
            head = "".join(f"<th>{_inline_html(cell)}</th>" for cell in header)
            cells = "".join(
                "<tr>" + "".join(f"<td>{_inline_html(cell)}</td>" for cell in row) + "</tr>" for row in rows
            )
            body.append(f"<table><tr>{head}</tr>{cells}</table>")
        elif kind == "code":
            body.append(f"<pre><code>{html.escape(content[0])}</code></pre>")
    return (
        f'<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8"><title>{html.escape(title)}</title>'
        f"<style>{STYLE}</style></head><body>\n" + "\n".join(body) + "\n</body></html>\n"
    )


def write_report(blocks: list[tuple], folder: Path, title: str) -> tuple[Path, Path]:
    """report.md and report.html in `folder`; returns both paths."""
    markdown, page = Path(folder) / "report.md", Path(folder) / "report.html"
    write_text(markdown, to_markdown(blocks))
    write_text(page, to_html(blocks, title))
    return markdown, page
