"""README's Python examples run as written (they are a user's first contact)."""

import pathlib
import re

import pytest

README = pathlib.Path(__file__).resolve().parents[1] / "README.md"
EXAMPLES = re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)


def test_readme_has_examples():
    assert len(EXAMPLES) >= 2


@pytest.mark.slow
@pytest.mark.parametrize("index", range(len(EXAMPLES)))
def test_example_runs(index, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    exec(compile(EXAMPLES[index], f"README example {index}", "exec"), {})
    assert capsys.readouterr().out.strip()


def test_command_line_block_lists_every_command():
    from drake_reach.cli import build_parser

    text = README.read_text()
    block = text.split("## Command line")[1].split("```")[1]
    (commands,) = [action for action in build_parser()._actions
                   if getattr(action, "choices", None) and "simulate" in action.choices]
    for command in commands.choices:
        assert re.search(rf"^drake-reach {command}( |$)", block, flags=re.M), command


@pytest.mark.slow
def test_mission_example_prints_the_block_names(tmp_path, monkeypatch, capsys):
    (example,) = [e for e in EXAMPLES if "build_mission_diagram(" in e]
    monkeypatch.chdir(tmp_path)
    exec(compile(example, "README mission example", "exec"), {})
    first = capsys.readouterr().out.splitlines()[0]
    assert first.startswith("blocks: quadrotor, wind, cascade, player, scheduler, sensor")
    assert (tmp_path / "mission.dot").read_text().startswith("digraph")
