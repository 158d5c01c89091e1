"""Diagram pictures: Drake's ``GetGraphvizString`` DOT text, with readable node
labels, written as is or rendered to SVG/PNG by a ``dot`` program.

Writing ``.dot`` needs nothing beyond Drake. SVG/PNG need a renderer: the
``render`` extra (``pip install 'drake_reach[render]'``, the PyPI package
``graphviz-pure``, an executable with dot's command line, for machines without
Graphviz) or a system ``dot``.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

#: Output suffixes and the ``dot -T`` format each is rendered with (None: DOT text).
FORMATS = {".dot": None, ".gv": None, ".svg": "svg", ".png": "png"}

#: The one-line error when SVG/PNG is asked for and no renderer is installed.
NO_RENDERER = ("no dot renderer for SVG/PNG: install the render extra "
               "(pip install 'drake_reach[render]') or Graphviz's dot, or write a .dot file")

# Drake heads each node with "<B>full.class.Name</B><BR/>name=block": the class
# in bold, the block's name below it.
_HEADER = re.compile(r"<B>([^<]*)</B>(?:<BR/>\s*name=([^<\n]*))?")


def readable_graphviz(dot: str) -> str:
    """Drake DOT text with each node headed by its block name in bold and its
    short class name below (``quadrotor`` / ``QuadrotorPlant`` instead of
    ``drake_reach.quadrotor.QuadrotorPlant`` / ``name=quadrotor``)."""
    def header(match):
        short = match.group(1).rsplit(".", 1)[-1]
        name = match.group(2)
        return f"<B>{name}</B><BR/>\n{short}" if name else f"<B>{short}</B>"

    return _HEADER.sub(header, dot)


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
    raise OSError(NO_RENDERER)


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


def with_rankdir(dot: str, rankdir: str) -> str:
    """Drake DOT text laid out in direction ``rankdir`` ("LR": left to right, as
    Drake writes it; "TB": top to bottom)."""
    if rankdir not in ("LR", "TB", "RL", "BT"):
        raise ValueError(f"rankdir must be LR, TB, RL or BT, got {rankdir!r}")
    return re.sub(r"^rankdir=\w+$", f"rankdir={rankdir}", dot, count=1, flags=re.M)


def render_diagram(diagram, path: str | os.PathLike, *, max_depth: int | None = None,
                   readable: bool = True, rankdir: str | None = None) -> Path:
    """Writes a picture of ``diagram`` to ``path``, in the format of its suffix:
    ``.dot``/``.gv`` (DOT text, always available), ``.svg`` or ``.png`` (with the
    ``render`` extra or a system ``dot``).

    Args:
        diagram: any Drake System (``GetGraphvizString`` is all that is used).
        path: the output file.
        max_depth: Drake's ``max_depth``: 1 draws ``diagram``'s blocks, each
            nested Diagram as one box; 2 also opens those; None opens all
            (0 would draw ``diagram`` itself as one box).
        readable: head nodes with block name and short class name
            (``readable_graphviz``); False keeps Drake's labels.
        rankdir: the layout direction ("LR", "TB", ...); None for left to right
            at ``max_depth=1`` and top to bottom when nested Diagrams are opened:
            their blocks stacked in columns, the whole mission is about 770 px
            wide instead of 3,840 px left to right.

    Returns:
        The path written.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in FORMATS:
        raise ValueError(f"path must end in {', '.join(FORMATS)}, got {str(path)!r}")
    dot = diagram.GetGraphvizString(max_depth=max_depth)
    if readable:
        dot = readable_graphviz(dot)
    dot = with_rankdir(dot, rankdir or ("LR" if max_depth == 1 else "TB"))
    output_format = FORMATS[suffix]
    if output_format is None:
        path.write_text(dot, encoding="utf-8")
    else:
        path.write_bytes(render_dot(dot, output_format))
    return path
