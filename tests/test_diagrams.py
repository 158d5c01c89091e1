"""The diagram scripts build, simulate and draw their diagrams (they cannot rot)."""

import importlib.util
import pathlib

import pytest

DIAGRAMS = pathlib.Path(__file__).resolve().parents[1] / "diagrams"


def _load(name):
    spec = importlib.util.spec_from_file_location(name, DIAGRAMS / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("name, outputs", [
    ("mission", ("mission.svg", "mission.png")),
    ("cascade_step", ("cascade_step.svg", "cascade_step.png")),
])
def test_script_writes_graph_and_plot(tmp_path, monkeypatch, name, outputs):
    module = _load(name)
    monkeypatch.setattr(module, "OUTPUT", tmp_path)
    module.main()
    svg, png = (tmp_path / output for output in outputs)
    text = svg.read_text()
    assert text.lstrip().startswith("<") and "svg" in text
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    if name == "mission":
        for block in ("quadrotor", "wind", "cascade", "player", "scheduler"):
            assert block in text
