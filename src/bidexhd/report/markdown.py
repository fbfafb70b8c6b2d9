"""A report Document as Markdown: pipe tables and image links relative to the report folder."""

from __future__ import annotations

from bidexhd.report.document import Document, Table


def table_markdown(table: Table) -> str:
    escape = lambda text: str(text).replace("|", "\\|")  # noqa: E731
    lines = [f"**{escape(table.title)}**", "", f"| {' | '.join(map(escape, table.headers))} |",
             f"|{'|'.join('---' for _ in table.headers)}|"]
    lines += [f"| {' | '.join(map(escape, row))} |" for row in table.rows]
    return "\n".join([*lines, "", f"*{escape(table.caption)}*"])


def to_markdown(document: Document) -> str:
    relative = lambda path: path.relative_to(document.root).as_posix()  # noqa: E731
    parts = [f"# {document.title}"]
    for section in document.sections:
        parts.append(f"## {section.title}")
        parts += section.paragraphs
        parts += [table_markdown(t) for t in section.tables]
        parts += [f"![{image.caption}]({image.path.relative_to(document.root).as_posix()})\n\n*{image.caption}*"
                  for image in section.images]
        parts += [f"[![{video.caption}]({relative(video.poster)})]({relative(video.path)})\n\n*{video.caption}*"
                  for video in section.videos]
    return "\n\n".join(parts) + "\n"
