"""Fuzzed scenario files (issue 20, item 7): a built-in with one value set to 0,
-1, 1e-300, 1e300, NaN, 2**70 or a value of the wrong type either is rejected
(exit 2, exactly one stderr line starting with the file, no JSON) or flies (exit
0, or 3 with one line saying why, and a JSON either way); never a traceback, a
warning or a hang (``scenario_fuzz.CPU_BUDGET`` seconds of CPU per command)."""

import json
import random
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import scenario_fuzz as fuzz

#: The fixed seed of the samples (reproducible: the same cases every run).
SEED = 20


def write_case(directory: Path, case) -> Path:
    name, key, value, element = case
    document = fuzz.mutated(fuzz.builtin_document(name), key, value, element=element)
    path = directory / f"{name}.toml"
    path.write_text(fuzz.to_toml(document))
    return path


def check_outcome(case, path, status, stderr, json_path, warnings=()):
    lines = stderr.strip().splitlines()
    assert "Traceback" not in stderr, (fuzz.case_id(case), stderr)
    assert not warnings, (fuzz.case_id(case), warnings)
    assert status in (0, 2, 3), (fuzz.case_id(case), status, stderr)
    if status == 2:
        assert len(lines) == 1, (fuzz.case_id(case), lines)
        assert lines[0].startswith(f"drake-reach: error: {path}: "), lines[0]
        assert not json_path.exists()
        return "rejected"
    assert len(lines) == (0 if status == 0 else 1), (fuzz.case_id(case), lines)
    summary = json.loads(json_path.read_text())
    assert summary["outcome"] in ("goal", "aborted", "time_limit")
    return "flown"


def run_cases(tmp_path, cases, rng):
    outcomes = {}
    for index, case in enumerate(cases):
        directory = tmp_path / str(index)
        directory.mkdir()
        path = write_case(directory, case)
        json_path = directory / "out.json"
        mode = fuzz.mode_for(case, rng)
        result = fuzz.run_in_process(path, mode, json_path)
        outcomes[fuzz.case_id(case)] = check_outcome(
            case, path, result["status"], result["stderr"], json_path, result["warnings"])
    return outcomes


def test_the_fuzz_covers_every_key_and_value():
    cases = fuzz.all_mutations()
    assert len(cases) >= 1000
    keys = {(name, key) for name, key, _, _ in cases}
    for name in ("square", "line", "experiment", "crossing"):
        for key in ("schedule.reach_sets", "uncertainty.drag", "model.lag_delay",
                    "vehicle.mass", "mission.goals"):
            assert (name, key) in keys
    assert fuzz.sample(250, SEED) == fuzz.sample(250, SEED)


def test_a_fast_sample_of_fuzzed_files(tmp_path):
    # Experiment flights are cheap (20 reach sets); every outcome class is covered.
    cases = [case for case in fuzz.all_mutations() if case[0] == "experiment"]
    sample = random.Random(SEED).sample(cases, 12)
    outcomes = run_cases(tmp_path, sample, random.Random(SEED))
    assert set(outcomes.values()) <= {"rejected", "flown"}


@pytest.mark.slow
def test_fuzzed_scenario_files_in_process(tmp_path):
    sample = fuzz.sample(240, SEED)
    outcomes = run_cases(tmp_path, sample, random.Random(SEED))
    assert len(outcomes) == 240
    # Both kinds occur: the fuzz is not all rejections.
    assert 0 < list(outcomes.values()).count("flown") < 240


@pytest.mark.slow
def test_fuzzed_scenario_files_through_the_console_script(tmp_path):
    script = shutil.which("drake-reach") or str(Path(sys.executable).parent / "drake-reach")
    rng = random.Random(SEED + 1)
    for index, case in enumerate(fuzz.sample(6, SEED + 1)):
        directory = tmp_path / str(index)
        directory.mkdir()
        path = write_case(directory, case)
        json_path = directory / "out.json"
        completed = subprocess.run(
            [script, "simulate", str(path), "--mode", fuzz.mode_for(case, rng), "--json",
             str(json_path)], capture_output=True, text=True, timeout=300)
        check_outcome(case, path, completed.returncode, completed.stderr, json_path)
