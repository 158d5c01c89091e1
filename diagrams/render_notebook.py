"""Writes docs/tutorial.ipynb, a Jupyter notebook of diagrams/tutorial.py (the
percent-cell script): one notebook cell per ``# %%`` cell, Markdown cells as text,
no outputs (run it to see them).

The notebook is plain nbformat 4 JSON, written here without any Jupyter package;
running it needs the ``notebook`` extra (a kernel). A notebook has no
``__file__``: when the script uses it, a first code cell sets it to the script's
path as seen from docs/ (Jupyter starts a notebook's kernel in its folder), so
the notebook finds what the script finds.
Run: ``python diagrams/render_notebook.py [--out docs/tutorial.ipynb]``.
"""

import argparse
import importlib.util
import json
import pathlib

ROOT = pathlib.Path(__file__).resolve().parents[1]
TUTORIAL = ROOT / "diagrams" / "tutorial.py"
NOTEBOOK = ROOT / "docs" / "tutorial.ipynb"

#: The first code cell when the script reads ``__file__`` (path from docs/).
FILE_CELL = ("# A notebook has no __file__: the tutorial script's path, from docs/.\n"
             "import pathlib\n"
             "\n"
             "__file__ = str(pathlib.Path.cwd().parent / \"diagrams\" / \"tutorial.py\")")


def _renderer():
    spec = importlib.util.spec_from_file_location("render_tutorial",
                                                  ROOT / "diagrams" / "render_tutorial.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _lines(text: str) -> list[str]:
    # nbformat's multi-line string: the lines, each but the last ending in "\n".
    lines = text.splitlines(keepends=True)
    return lines[:-1] + [lines[-1].rstrip("\n")] if lines else []


def notebook(source: str) -> dict:
    """The nbformat 4 notebook (a dict) of percent-cell ``source``, outputs empty."""
    renderer = _renderer()
    cells = []
    if "__file__" in source:
        cells.append(("code", FILE_CELL))
    cells += [(kind, renderer.markdown_text(body) if kind == "markdown" else body)
              for kind, body in renderer.cells(source)]
    made = []
    for number, (kind, text) in enumerate(cells):
        cell = {"cell_type": kind, "id": f"cell-{number:02d}", "metadata": {},
                "source": _lines(text)}
        if kind == "code":
            cell.update(execution_count=None, outputs=[])
        made.append(cell)
    return {
        "cells": made,
        "metadata": {
            "kernelspec": {"display_name": "Python 3", "language": "python",
                           "name": "python3"},
            "language_info": {"name": "python"},
        },
        "nbformat": 4,
        "nbformat_minor": 5,
    }


def write(tutorial: pathlib.Path, out: pathlib.Path) -> int:
    """Writes the notebook of ``tutorial`` to ``out``; returns its cell count."""
    made = notebook(tutorial.read_text(encoding="utf-8"))
    # nbformat's own layout (sorted keys, indent 1), so a save from Jupyter diffs little.
    out.write_text(json.dumps(made, indent=1, sort_keys=True, ensure_ascii=False) + "\n",
                   encoding="utf-8")
    return len(made["cells"])


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(NOTEBOOK),
                        help="the notebook to write (default: docs/tutorial.ipynb)")
    arguments = parser.parse_args(argv)
    count = write(TUTORIAL, pathlib.Path(arguments.out))
    print(f"wrote {arguments.out} with {count} cells")


if __name__ == "__main__":
    main()
