"""Markdown pages as self-contained HTML: ``report.html`` beside ``report.md``, one text.

Every page this package writes for a reader (the report of ``slfm reproduce``, its
galleries, the page of a run or of a Monte Carlo study) is built once as Markdown and
rendered here with markdown-it-py (CommonMark and GitHub's tables), so the two files
cannot drift. The HTML page adds only what a Markdown viewer cannot do:

- a video, written in the Markdown as its poster frame linking to the file
  (``[![caption](frame.png)](video.mp4)``: a viewer shows the frame and opens the video on
  a click), becomes a ``<video>`` player with that poster and caption;
- a relative link to a Markdown page (``gallery.md``) points to its HTML twin;
- one inline style sheet: wide tables scroll inside the page instead of widening it, so
  they stay readable on a laptop screen;
- the verdict marks :data:`PASS_MARK` and :data:`FAIL_MARK` become inline SVG (a tick, a
  cross): drawn the same on every machine, where a colour-emoji mark showed as an empty
  box in a browser without an emoji font.

Nothing is fetched from the network (no fonts, scripts or style sheets from elsewhere) and
raw HTML in the Markdown is escaped, not passed through, so a folder of pages can be zipped
and opened anywhere.
"""

from __future__ import annotations

import html
from pathlib import Path
from string import Template
from urllib.parse import urlsplit

from markdown_it import MarkdownIt
from markdown_it.common.utils import escapeHtml
from markdown_it.token import Token

from slfm_mujoco.sim.trace import atomic_path

VIDEO_SUFFIXES = (".mp4", ".webm")
"""Link targets played in a ``<video>`` player (a GIF is an image already)."""
PASS_MARK, FAIL_MARK = "✓", "✗"
"""A claim that holds and one that does not, in the Markdown (U+2713, U+2717)."""
_SVG = (
    '<svg class="mark {cls}" role="img" aria-label="{label}" width="1em" height="1em" '
    'viewBox="0 0 16 16" style="vertical-align: -0.125em"><path d="{path}" fill="none" '
    'stroke="{color}" stroke-width="2.4" stroke-linecap="round" stroke-linejoin="round"/></svg>'
)
MARK_SVG = {
    PASS_MARK: _SVG.format(
        cls="pass", label="holds", path="M2.5 8.5l3.5 3.5 7.5-8", color="#1a7f37"
    ),
    FAIL_MARK: _SVG.format(
        cls="fail", label="fails", path="M3.5 3.5l9 9m0-9l-9 9", color="#cf222e"
    ),
}
"""Each mark's inline SVG in the HTML page."""

PAGE = Template("""<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>$title</title>
<style>
body { font-family: system-ui, -apple-system, "Segoe UI", Roboto, sans-serif;
       max-width: 80rem; margin: 0 auto; padding: 0.5rem 1.5rem 3rem; line-height: 1.45;
       color: #1b1b1b; background: #fff; }
h1 { font-size: 1.6rem; margin: 0.6rem 0 0.4rem; }
h2 { font-size: 1.3rem; border-bottom: 1px solid #ccc; margin-top: 2rem; }
h3 { font-size: 1.1rem; }
p { margin: 0.5rem 0; }
code { font-size: 0.9em; background: #f3f3f3; padding: 0 0.2em; }
table { display: block; max-width: 100%; overflow-x: auto; border-collapse: collapse;
        font-size: 0.85rem; margin: 0.5rem 0 1rem; }
th, td { border: 1px solid #bbb; padding: 0.2rem 0.45rem; vertical-align: top; }
th { background: #eef1f5; text-align: left; }
tbody tr:nth-child(even) { background: #f8f8f8; }
img { max-width: 100%; height: auto; display: block; margin: 0.5rem 0; }
video { max-width: 100%; height: auto; display: block; margin: 0.5rem 0; background: #000; }
</style>
</head>
<body>
$body</body>
</html>
""")
"""The page around the rendered Markdown: one inline style sheet, nothing fetched."""


def _relative(url: str) -> bool:
    parts = urlsplit(url)
    return not (parts.scheme or parts.netloc or url.startswith("/"))


def _is_video(url: str) -> bool:
    return _relative(url) and urlsplit(url).path.lower().endswith(VIDEO_SUFFIXES)


def _videos_and_links(state) -> None:
    """Core rule: poster-linked videos become ``video`` tokens, ``.md`` links ``.html``."""
    for block in state.tokens:
        if block.type != "inline" or not block.children:
            continue
        children: list[Token] = []
        tokens = block.children
        i = 0
        while i < len(tokens):
            t = tokens[i]
            if (
                t.type == "link_open"
                and _is_video(str(t.attrGet("href")))
                and i + 2 < len(tokens)
                and tokens[i + 1].type == "image"
                and tokens[i + 2].type == "link_close"
            ):
                image = tokens[i + 1]
                video = Token("video", "video", 0)
                video.attrs = {"src": str(t.attrGet("href")), "poster": str(image.attrGet("src"))}
                video.content = image.content
                children.append(video)
                i += 3
                continue
            href = t.attrGet("href") if t.type == "link_open" else None
            if href and _relative(str(href)):
                path = urlsplit(str(href)).path
                if path.endswith(".md"):
                    t.attrSet("href", str(href).replace(path, path[:-3] + ".html", 1))
            children.append(t)
            i += 1
        block.children = children


def _render_video(self, tokens, idx, options, env) -> str:
    t = tokens[idx]
    src, poster = (html.escape(str(t.attrGet(k)), quote=True) for k in ("src", "poster"))
    caption = html.escape(t.content, quote=True)
    return (
        f'<video controls preload="metadata" src="{src}" poster="{poster}" '
        f'title="{caption}"><a href="{src}">{caption}</a></video>'
    )


def _render_text(self, tokens, idx, options, env) -> str:
    text = escapeHtml(tokens[idx].content)
    for mark, svg in MARK_SVG.items():
        text = text.replace(mark, svg)
    return text


def _parser() -> MarkdownIt:
    md = MarkdownIt("commonmark", {"html": False, "typographer": False}).enable("table")
    md.core.ruler.push("slfm_videos_and_links", _videos_and_links)
    md.add_render_rule("video", _render_video)
    md.add_render_rule("text", _render_text)
    return md


def _title(md: MarkdownIt, text: str) -> str:
    """The text of the first level-1 heading (the page's title), or "slfm-mujoco"."""
    tokens = md.parse(text)
    for k, t in enumerate(tokens[:-1]):
        if t.type == "heading_open" and t.tag == "h1":
            return tokens[k + 1].content
    return "slfm-mujoco"


def markdown_to_html(text: str) -> str:
    """The whole HTML page of the Markdown ``text`` (title: its first ``# heading``)."""
    md = _parser()
    return PAGE.substitute(title=html.escape(_title(md, text)), body=md.render(text))


def write_page(path: str | Path, lines: list[str]) -> tuple[Path, Path]:
    """Write ``path`` (``.md``) and its HTML twin (``.html``) from the same Markdown lines.

    Both are written atomically (a reader never sees half a page).

    Returns:
        (the Markdown file, the HTML file).
    """
    path = Path(path)
    text = "\n".join(lines)
    page = path.with_suffix(".html")
    for target, content in ((path, text), (page, markdown_to_html(text))):
        with atomic_path(target) as tmp:
            Path(tmp).write_text(content, encoding="utf-8")
    return path, page


__all__ = ["FAIL_MARK", "PASS_MARK", "VIDEO_SUFFIXES", "markdown_to_html", "write_page"]
