"""docs/tutorial.ipynb is diagrams/tutorial.py as a notebook (outputs stripped),
and it runs headless in a Jupyter kernel (the ``notebook`` extra)."""

import importlib
import importlib.util
import json
import pathlib
import re

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
TUTORIAL = ROOT / "diagrams" / "tutorial.py"
NOTEBOOK = ROOT / "docs" / "tutorial.ipynb"
EXTRA = "needs the notebook extra (pip install -e '.[notebook]': nbclient, ipykernel)"


def _module(name):
    spec = importlib.util.spec_from_file_location(name, ROOT / "diagrams" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _require(name):
    if importlib.util.find_spec(name) is None:
        pytest.skip(f"{EXTRA}; {name} is not installed")
    return importlib.import_module(name)


def test_notebook_is_the_current_conversion_of_the_script():
    converter = _module("render_notebook")
    kept = json.loads(NOTEBOOK.read_text(encoding="utf-8"))
    assert kept == converter.notebook(TUTORIAL.read_text(encoding="utf-8")), (
        "docs/tutorial.ipynb is stale: run python diagrams/render_notebook.py")


def test_notebook_has_the_scripts_cells_and_no_outputs():
    renderer = _module("render_tutorial")
    script = renderer.cells(TUTORIAL.read_text(encoding="utf-8"))
    cells = json.loads(NOTEBOOK.read_text(encoding="utf-8"))["cells"]
    # The first cell gives the notebook the script's __file__; then one per # %%.
    assert "__file__ =" in "".join(cells[0]["source"])
    assert [(c["cell_type"], "".join(c["source"])) for c in cells[1:]] == [
        (kind, renderer.markdown_text(body) if kind == "markdown" else body)
        for kind, body in script]
    for cell in cells:
        if cell["cell_type"] == "code":
            assert cell["outputs"] == [] and cell["execution_count"] is None


def test_notebook_is_valid_nbformat():
    nbformat = _require("nbformat")
    nbformat.validate(nbformat.reads(NOTEBOOK.read_text(encoding="utf-8"), as_version=4))


@pytest.mark.slow
def test_notebook_runs_headless(tmp_path, monkeypatch):
    nbformat = _require("nbformat")
    nbclient = _require("nbclient")
    _require("ipykernel")
    monkeypatch.setenv("DRAKE_REACH_TUTORIAL_FIGURES", str(tmp_path))
    monkeypatch.setenv("MPLBACKEND", "Agg")
    notebook = nbformat.reads(NOTEBOOK.read_text(encoding="utf-8"), as_version=4)
    # Jupyter starts a notebook's kernel in the notebook's folder.
    client = nbclient.NotebookClient(notebook, timeout=900, kernel_name="python3",
                                     resources={"metadata": {"path": str(NOTEBOOK.parent)}})
    client.execute()
    printed = "".join(output.get("text", "") for cell in notebook.cells
                      if cell.cell_type == "code" for output in cell.outputs)
    errors = [output for cell in notebook.cells if cell.cell_type == "code"
              for output in cell.outputs if output.output_type == "error"]
    assert not errors
    assert re.search(r"self-triggered: \d+ checks", printed)
    shown = re.findall(r"!\[[^\]]*\]\(tutorial/([^)]+)\)",
                       (ROOT / "docs" / "tutorial.md").read_text(encoding="utf-8"))
    assert shown and sorted(p.name for p in tmp_path.iterdir()) == sorted(shown)
