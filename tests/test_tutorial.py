import pytest
"""diagrams/tutorial.py runs as a plain script and writes every figure that
docs/tutorial.md shows; docs/tutorial.md is its current rendering."""

import importlib.util
import os
import pathlib
import re
import subprocess
import sys

ROOT = pathlib.Path(__file__).resolve().parents[1]
TUTORIAL = ROOT / "diagrams" / "tutorial.py"
MARKDOWN = ROOT / "docs" / "tutorial.md"


def _renderer():
    spec = importlib.util.spec_from_file_location("render_tutorial",
                                                  ROOT / "diagrams" / "render_tutorial.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _figures_named(markdown: str) -> list[str]:
    return re.findall(r"!\[[^\]]*\]\(tutorial/([^)]+)\)", markdown)


@pytest.mark.slow
def test_tutorial_runs_and_writes_every_figure_the_markdown_shows(tmp_path):
    environment = dict(os.environ, MPLBACKEND="Agg",
                       DRAKE_REACH_TUTORIAL_FIGURES=str(tmp_path),
                       PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    completed = subprocess.run([sys.executable, str(TUTORIAL)], cwd=tmp_path, env=environment,
                               capture_output=True, text=True, timeout=600, check=False)
    assert completed.returncode == 0, completed.stderr[-2000:]
    assert "periodic: 627 checks" in completed.stdout
    # The prose quotes what the script prints: the checks flown and how long a
    # check lasts (step 5), with the lag predicted and with it bounded.
    prose = " ".join(TUTORIAL.read_text(encoding="utf-8").replace("\n# ", " ").split())
    flown = re.search(r"self-triggered: (\d+) checks in ([\d.]+) s", completed.stdout)
    assert f"need only about {flown[1]} state checks" in prose
    assert f"about {flown[1]}, as flown" in prose
    assert f"A {flown[2]} s mission" in prose
    lasts = re.search(r"one check buys about ([\d.]+) s", completed.stdout)[1]
    assert f"reaches lambda_d = 25 cm after about {lasts} s" in prose
    bounded = re.search(r"lag bounded: about ([\d.]+) s per check.*flown: (\d+) checks",
                        completed.stdout)
    assert f"t_d comes after about {bounded[1]} s" in prose
    assert f"the bounded flight made {bounded[2]}" in prose
    assert f"did it need about {bounded[2]} while" in prose
    readme = " ".join((ROOT / "README.md").read_text(encoding="utf-8").split())
    assert f"the square needs about {flown[1]} checks" in readme
    assert f"reaches lambda_d = 25 cm about {lasts} s after each check" in readme
    assert f"t_d about {bounded[1]} s, {bounded[2]} checks" in readme
    named = _figures_named(MARKDOWN.read_text(encoding="utf-8"))
    assert len(named) >= 9
    for name in named:
        written = tmp_path / name
        assert written.is_file() and written.stat().st_size > 1000, name
        head = written.read_bytes()[:8]
        assert head == b"\x89PNG\r\n\x1a\n" if name.endswith(".png") else b"<" in head, name
        assert (ROOT / "docs" / "tutorial" / name).is_file(), f"docs/tutorial/{name} not kept"
    assert sorted(path.name for path in tmp_path.iterdir()) == sorted(named)


def test_markdown_is_the_current_rendering_of_the_script():
    renderer = _renderer()
    cells = renderer.cells(TUTORIAL.read_text(encoding="utf-8"))
    markdown = MARKDOWN.read_text(encoding="utf-8")
    code = [body for kind, body in cells if kind == "code"]
    assert re.findall(r"```python\n(.*?)\n```", markdown, flags=re.S) == code
    for kind, body in cells:
        if kind == "markdown":
            assert renderer.markdown_text(body) in markdown


def test_steps_come_in_the_issues_order_and_cite_the_paper():
    markdown = MARKDOWN.read_text(encoding="utf-8")
    headings = re.findall(r"^## (\d)\. ", markdown, flags=re.M)
    assert headings == [str(n) for n in range(1, 10)]
    text = " ".join(markdown.split())
    assert "E. Yel, T. X. Lin and N. Bezzo" in text
    assert "NASA/ESA Conference on Adaptive Hardware and Systems" in text
    for word in ("Periodic", "Event-triggered", "Self-triggered", "t_c", "t_d", "lambda_d",
                 "Exercises", "Hint"):
        assert word in markdown
    source = TUTORIAL.read_text(encoding="utf-8")
    assert source.startswith("# %% [markdown]\n")
