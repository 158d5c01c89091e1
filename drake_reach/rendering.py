"""Diagram pictures: Drake's ``GetGraphvizString`` DOT text, written as is or
rendered to SVG/PNG by a ``dot`` program.

The project depends on the PyPI package ``graphviz-pure`` (an executable with
dot's command line) because a machine may have no Graphviz; a system ``dot`` is
used when ``graphviz-pure`` is absent. Writing ``.dot`` needs neither.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

#: Output suffixes and the ``dot -T`` format each is rendered with (None: DOT text).
FORMATS = {".dot": None, ".gv": None, ".svg": "svg", ".png": "png"}


def find_renderer() -> str:
    """Returns the path of a dot-compatible executable.

    Looks for ``graphviz-pure`` on PATH, then beside the running Python (a virtual
    environment's scripts directory need not be on PATH), then for ``dot``.

    Raises:
        OSError: if there is none.
    """
    beside_python = Path(sys.executable).parent / "graphviz-pure"
    for candidate in (shutil.which("graphviz-pure"),
                      str(beside_python) if os.access(beside_python, os.X_OK) else None,
                      shutil.which("dot")):
        if candidate:
            return candidate
    raise OSError("no dot renderer found: install graphviz-pure (pip install graphviz-pure) "
                  "or Graphviz, or write a .dot file")


def render_dot(dot: str, output_format: str) -> bytes:
    """Renders DOT text to ``output_format`` ("svg" or "png") and returns the bytes.

    Raises:
        ValueError: for another format.
        OSError: if no renderer is installed.
        RuntimeError: if the renderer fails (Drake's DOT is expected to render).
    """
    if output_format not in ("svg", "png"):
        raise ValueError(f"output_format must be 'svg' or 'png', got {output_format!r}")
    completed = subprocess.run([find_renderer(), f"-T{output_format}"], input=dot.encode(),
                               capture_output=True, check=False)
    if completed.returncode != 0 or not completed.stdout:
        raise RuntimeError(f"dot renderer failed (exit {completed.returncode}): "
                           f"{completed.stderr.decode(errors='replace').strip()}")
    return completed.stdout


def render_diagram(diagram, path: str | os.PathLike, *, max_depth: int | None = None) -> Path:
    """Writes a picture of ``diagram`` to ``path``, in the format of its suffix:
    ``.dot``/``.gv`` (DOT text, always available), ``.svg`` or ``.png``.

    Args:
        diagram: any Drake System (``GetGraphvizString`` is all that is used).
        path: the output file.
        max_depth: how many levels of nested Diagrams to expand (None: all).

    Returns:
        The path written.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in FORMATS:
        raise ValueError(f"path must end in {', '.join(FORMATS)}, got {str(path)!r}")
    dot = diagram.GetGraphvizString(max_depth=max_depth)
    output_format = FORMATS[suffix]
    if output_format is None:
        path.write_text(dot, encoding="utf-8")
    else:
        path.write_bytes(render_dot(dot, output_format))
    return path
