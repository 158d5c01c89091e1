"""Outputs replace only regular files or new paths, and never an input (issue 20,
item 6): --json at a FIFO, a device, a directory, a symbolic link or the scenario
being flown exits 2 with one line and replaces nothing."""

import os
import shutil
import stat
import subprocess
import sys
import types
from pathlib import Path

import pytest

from drake_reach import cli

from helpers import MINIMAL


class FakeResult:
    def __init__(self, scenario, mode, seed):
        self.scenario, self.mode, self.seed = scenario, mode, seed

    def summary(self):
        keys = dict.fromkeys(cli.SUMMARY_KEYS, 0)
        keys.update(scenario=self.scenario.name, mode=self.mode, seed=self.seed,
                    outcome="goal", outcome_reason="", collided=False, check_times_s=[])
        return keys

    def plot(self, path):
        Path(path).write_bytes(b"plot")


@pytest.fixture
def flights(monkeypatch):
    """A fake mission module; ``flights.during`` runs inside the simulation.

    ``os.replace`` is guarded for the test: should the CLI ever try to move a
    file over something that is not a regular file, the test fails instead of
    the machine losing its /dev/null (as root, os.replace would do it)."""
    calls = types.SimpleNamespace(count=0, during=None)
    replace = os.replace

    def guarded_replace(source, target):
        if os.path.lexists(target) and not stat.S_ISREG(os.lstat(target).st_mode):
            raise AssertionError(f"the CLI tried to replace {target}, not a regular file")
        replace(source, target)

    monkeypatch.setattr(os, "replace", guarded_replace)

    def simulate(scenario, mode, seed):
        calls.count += 1
        if calls.during is not None:
            calls.during()
        return FakeResult(scenario, mode, seed)

    monkeypatch.setattr(cli, "_load_mission", lambda: types.SimpleNamespace(simulate=simulate))
    return calls


def one_line_error(capsys, *fragments) -> str:
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("drake-reach: error: "), captured.err
    for fragment in fragments:
        assert fragment in lines[0], lines[0]
    return lines[0]


def test_a_fifo_stays_a_fifo(tmp_path, capsys, flights):
    fifo = tmp_path / "out.json"
    os.mkfifo(fifo)
    assert cli.main(["simulate", "square", "--mode", "safety", "--json", str(fifo)]) == 2
    one_line_error(capsys, "--json", "is a FIFO, not a regular file")
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode)
    assert flights.count == 0 and sorted(p.name for p in tmp_path.iterdir()) == ["out.json"]


@pytest.mark.parametrize("device", ["/dev/null", "/dev/full"])
def test_a_device_stays_a_device(capsys, flights, device):
    # As root, os.replace would swap a regular file in for the device node.
    before = os.lstat(device)
    assert cli.main(["simulate", "square", "--mode", "safety", "--json", device]) == 2
    one_line_error(capsys, device, "is a character device")
    after = os.lstat(device)
    assert stat.S_ISCHR(after.st_mode) and after.st_rdev == before.st_rdev
    assert after.st_ino == before.st_ino and flights.count == 0


@pytest.mark.parametrize("dangling", [False, True])
def test_a_symbolic_link_and_its_target_are_left_alone(tmp_path, capsys, flights, dangling):
    target = tmp_path / "real.json"
    if not dangling:
        target.write_text("keep me")
    link = tmp_path / "link.json"
    link.symlink_to(target)
    assert cli.main(["simulate", "square", "--mode", "safety", "--json", str(link)]) == 2
    one_line_error(capsys, "is a symbolic link", "name the target itself")
    assert link.is_symlink() and os.readlink(link) == str(target)
    if dangling:
        assert not target.exists()
    else:
        assert target.read_text() == "keep me"
    assert flights.count == 0


def test_a_directory_is_refused(tmp_path, capsys, flights):
    (tmp_path / "out.json").mkdir()
    assert cli.main(["simulate", "square", "--mode", "safety", "--json",
                     str(tmp_path / "out.json")]) == 2
    one_line_error(capsys, "is a directory")
    assert (tmp_path / "out.json").is_dir() and flights.count == 0


def test_a_link_in_the_directory_path_is_fine(tmp_path, flights):
    real = tmp_path / "real"
    real.mkdir()
    (tmp_path / "via").symlink_to(real)
    assert cli.main(["simulate", "square", "--mode", "safety", "--json",
                     str(tmp_path / "via" / "out.json")]) == 0
    assert (real / "out.json").is_file() and not (real / "out.json").is_symlink()


@pytest.mark.parametrize("spelling", ["same", "dotted", "hard link"])
def test_the_scenario_file_is_never_an_output(tmp_path, capsys, flights, monkeypatch, spelling):
    scenario = tmp_path / "my.toml"
    scenario.write_text(MINIMAL)
    monkeypatch.chdir(tmp_path)
    output = {"same": "my.toml", "dotted": "./sub/../my.toml", "hard link": "other.toml"}[spelling]
    (tmp_path / "sub").mkdir()
    if spelling == "hard link":
        os.link(scenario, tmp_path / "other.toml")
    assert cli.main(["simulate", "my.toml", "--mode", "safety", "--json", output]) == 2
    one_line_error(capsys, "is the scenario file the command reads")
    assert scenario.read_text() == MINIMAL and flights.count == 0


def test_a_regular_file_is_replaced_atomically(tmp_path, flights):
    out = tmp_path / "out.json"
    out.write_text("old")
    inode = out.stat().st_ino
    assert cli.main(["simulate", "square", "--mode", "safety", "--json", str(out)]) == 0
    assert out.read_text().startswith("{") and out.stat().st_ino != inode


def test_a_target_that_turns_special_during_the_flight_replaces_nothing(tmp_path, capsys,
                                                                        flights):
    json_path, plot = tmp_path / "out.json", tmp_path / "out.png"
    plot.write_bytes(b"old plot")
    flights.during = lambda: os.mkfifo(json_path)
    assert cli.main(["simulate", "square", "--mode", "safety", "--json", str(json_path),
                     "--plot", str(plot)]) == 2
    one_line_error(capsys, "is a FIFO")
    assert stat.S_ISFIFO(os.lstat(json_path).st_mode) and plot.read_bytes() == b"old plot"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.json", "out.png"]


def test_the_console_script_refuses_a_device(tmp_path):
    # A device node of our own (as root) or a FIFO: a regression replaces that,
    # never the machine's /dev/null.
    target = tmp_path / "null"
    if os.geteuid() == 0:
        os.mknod(target, 0o666 | stat.S_IFCHR, os.makedev(1, 3))
        kind, test = "is a character device", stat.S_ISCHR
    else:
        os.mkfifo(target)
        kind, test = "is a FIFO", stat.S_ISFIFO
    script = shutil.which("drake-reach") or str(Path(sys.executable).parent / "drake-reach")
    completed = subprocess.run([script, "simulate", "square", "--mode", "safety", "--json",
                                str(target)], capture_output=True, text=True, timeout=120)
    assert completed.returncode == 2 and completed.stdout == ""
    assert completed.stderr.count("\n") == 1 and kind in completed.stderr
    assert test(os.lstat(target).st_mode)


def test_a_scenario_path_that_is_not_a_regular_file_is_refused(tmp_path, capsys):
    fifo = tmp_path / "flight.toml"
    os.mkfifo(fifo)     # reading it would wait for a writer forever
    assert cli.main(["simulate", str(fifo), "--mode", "safety"]) == 2
    one_line_error(capsys, f"scenario file {fifo} is not a regular file")
    assert cli.main(["simulate", "/dev/zero", "--mode", "safety"]) == 2
    one_line_error(capsys, "scenario file /dev/zero is not a regular file")
