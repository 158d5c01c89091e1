"""The shared tail of the benchmark scripts: write the Markdown report and echo it."""

from __future__ import annotations

import pathlib


def write_report(path: pathlib.Path, lines: list[str]) -> None:
    """Writes ``lines`` joined by newlines to ``path`` (creating its folder) and
    prints the same text.

    Args:
        path: the Markdown file under analysis/results/.
        lines: the report's lines, without their newlines.
    """
    text = "\n".join(lines)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    print(text)
