"""A report Document as one self-contained HTML page: inline CSS, images and videos as base64 data URIs, no
network.

A few lines of inline script record on <body> whether every image decoded, every table has a visible box and
every video has its current frame (data-images-decoded, data-images-broken, data-tables-visible,
data-videos-ready, data-videos-total), so a headless browser can check the page
(tests/test_report_html.py); the page reads the same without scripts.
"""

from __future__ import annotations

import base64
from html import escape

from bidexhd.report.cells import NO_TASKS, NOT_RUN
from bidexhd.report.document import Document, Image, Table, Video

MIME = {".png": "image/png", ".gif": "image/gif", ".mp4": "video/mp4"}
STYLE = """
body { font-family: system-ui, sans-serif; margin: 2em auto; max-width: 1200px; color: #222; padding: 0 1em; }
table { border-collapse: collapse; margin: 0.6em 0 0.2em; font-size: 0.9em; }
th, td { border: 1px solid #ccc; padding: 0.25em 0.6em; text-align: right; }
th:first-child, td:first-child, td.text { text-align: left; }
th { background: #f0f3f7; }
td.not-run { color: #a33; font-style: italic; }
td.no-tasks { color: #888; }
p.caption { font-size: 0.85em; color: #555; margin: 0 0 1.4em; max-width: 60em; }
figure { display: inline-block; margin: 0.5em 1em 1em 0; vertical-align: top; }
figcaption { font-size: 0.85em; color: #555; max-width: 40em; }
"""
CHECK_SCRIPT = """
function reportChecks() {
  var images = Array.prototype.slice.call(document.images);
  var decoded = images.filter(function (i) { return i.complete && i.naturalWidth > 0; }).length;
  var tables = Array.prototype.slice.call(document.querySelectorAll("table"));
  var visible = tables.filter(function (t) { return t.offsetHeight > 0 && t.rows.length > 1; }).length;
  var videos = Array.prototype.slice.call(document.querySelectorAll("video"));
  var ready = videos.filter(function (v) { return v.readyState >= 2; }).length;  // HAVE_CURRENT_DATA
  document.body.setAttribute("data-images-decoded", String(decoded));
  document.body.setAttribute("data-images-broken", String(images.length - decoded));
  document.body.setAttribute("data-tables-visible", String(visible));
  document.body.setAttribute("data-videos-ready", String(ready));
  document.body.setAttribute("data-videos-total", String(videos.length));
}
window.addEventListener("load", function () {
  reportChecks();
  // a video's first frame is decoded after the load event: record again as each one gets there
  document.querySelectorAll("video").forEach(function (v) {
    v.addEventListener("loadeddata", reportChecks);
    v.addEventListener("error", reportChecks);
  });
});
"""


def table_html(table: Table) -> str:
    head = "".join(f"<th>{escape(h)}</th>" for h in table.headers)
    body = "".join("<tr>" + "".join(_cell(value, column) for column, value in enumerate(row)) + "</tr>"
                   for row in table.rows)
    return (f'<h3 id="{escape(table.key)}">{escape(table.title)}</h3>\n<table data-key="{escape(table.key)}">'
            f"<thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>\n"
            f'<p class="caption">{escape(table.caption)}</p>')


def _cell(value: str, column: int) -> str:
    kind = {NOT_RUN: "not-run", NO_TASKS: "no-tasks"}.get(value, "" if _numeric(value) and column else "text")
    return f'<td class="{kind}">{escape(value)}</td>' if kind else f"<td>{escape(value)}</td>"


def _numeric(value: str) -> bool:
    """A number, or a cell that starts with one ("62.50 ± 4.10 [55.0, 70.0]", "16 ep × 7 tasks")."""
    try:
        float(value.split(" ")[0].replace(",", ""))
    except ValueError:
        return False
    return True


def image_html(image: Image) -> str:
    if image.path.suffix.lower() not in (".png", ".gif"):
        raise ValueError(f"{image.path}: cannot embed a {image.path.suffix!r} file as an image (PNG or GIF)")
    return (f'<figure><img src="{_data_uri(image.path)}" alt="{escape(image.caption)}">'
            f"<figcaption>{escape(image.caption)}</figcaption></figure>")


def video_html(video: Video) -> str:
    """A looping muted <video> with the poster as its fallback <img>; a GIF (no H.264 encoder) as an image."""
    if video.path.suffix.lower() == ".gif":
        return image_html(Image(video.path, video.caption))
    poster = _data_uri(video.poster)
    return (f'<figure><video controls muted loop autoplay playsinline preload="auto" poster="{poster}">'
            f'<source src="{_data_uri(video.path)}" type="video/mp4">'
            f'<img src="{poster}" alt="{escape(video.caption)}"></video>'
            f"<figcaption>{escape(video.caption)}</figcaption></figure>")


def _data_uri(path) -> str:
    mime = MIME.get(path.suffix.lower())
    if mime is None:
        raise ValueError(f"{path}: cannot embed a {path.suffix!r} file (PNG, GIF or MP4)")
    return f"data:{mime};base64,{base64.b64encode(path.read_bytes()).decode('ascii')}"


def to_html(document: Document) -> str:
    parts = [f"<h1>{escape(document.title)}</h1>"]
    for section in document.sections:
        parts.append(f"<h2>{escape(section.title)}</h2>")
        parts += [f"<p>{escape(p)}</p>" for p in section.paragraphs]
        parts += [table_html(t) for t in section.tables]
        parts += [image_html(i) for i in section.images]
        parts += [video_html(v) for v in section.videos]
    body = "\n".join(parts)
    return (f'<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8"><title>{escape(document.title)}</title>'
            f"<style>{STYLE}</style><script>{CHECK_SCRIPT}</script></head>\n<body>\n{body}\n</body></html>\n")
