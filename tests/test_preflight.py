"""Bad input is rejected before flight (exit 2, one line starting with the file,
naming the key and the value, with advice that is right) and prints no warning:
the examples of issue 20, items 7-9."""

import math
import warnings

import numpy as np
import pytest

from drake_reach.preflight import (DT_RANGE, MAX_LEG_TIME, check_mission, largest_stable_step,
                                   tracking_spectral_radius)
from drake_reach.scenario import load_scenario, parse_scenario

import scenario_fuzz as fuzz


def rejected(tmp_path, name, changes, mode="safety-liveness"):
    """Flies the built-in ``name`` with ``changes`` (dotted key -> value) through
    ``cli.main`` and returns its one stderr line; fails unless it exits 2 with one
    line, no JSON and no warning."""
    document = fuzz.builtin_document(name)
    for key, value in changes.items():
        document = fuzz.mutated(document, key, value)
    path = tmp_path / f"{name}_bad.toml"
    path.write_text(fuzz.to_toml(document))
    out = tmp_path / "out.json"
    result = fuzz.run_in_process(path, mode, out)
    lines = result["stderr"].strip().splitlines()
    assert result["status"] == 2, result
    assert len(lines) == 1, lines
    assert not out.exists()
    assert result["warnings"] == [], result["warnings"]
    prefix = f"drake-reach: error: {path}: "
    assert lines[0].startswith(prefix), lines[0]
    return lines[0][len(prefix):]


@pytest.mark.parametrize("name, changes, mode, fragments", [
    ("square", {"uncertainty.drag": [1e308, 0.1]}, "safety",
     ["uncertainty.drag[0] must be at most 10 /s", "got 1e+308"]),
    ("line", {"mission.goals": [[1e200, 0.0]]}, "safety",
     ["mission.goals must lie within 10000 m", "1.e+200"]),
    ("square", {"schedule.reach_sets": 10**9}, "safety",
     ["schedule.reach_sets must be between 1 and 20000", "got 1000000000"]),
    ("square", {"schedule.reach_sets": 2**70}, "safety",
     ["schedule.reach_sets must be between 1 and 20000", "got 1180591620717411303424"]),
    ("square", {"schedule.horizon": 1e-300}, "safety",
     ["schedule.horizon = 1e-300 s is shorter than 0.1 s", "use a longer horizon"]),
    ("square", {"schedule.horizon": 1e-6}, "safety",
     ["schedule.horizon = 1e-06 s is shorter than 0.1 s"]),
    ("square", {"schedule.horizon": 0.1}, "safety",
     ["dt = 0.0005 s", "use at most 100 reach sets or a horizon of at least 0.2 s"]),
    ("square", {"schedule.horizon": 1e300}, "safety",
     ["schedule.horizon = 1e+300 s", "unstable", "use a horizon of at most 1e+04 s"]),
    ("square", {"schedule.reach_sets": 3}, "safety",
     ["schedule.reach_sets = 3 gives a controller step dt = 1.67 s",
      "use at least 11 reach sets or a shorter horizon"]),
    ("square", {"schedule.reach_sets": 2, "schedule.horizon": 0.2}, "safety",
     ["schedule.reach_sets = 2: a horizon must span at least 4 controller steps"]),
    ("square", {"mission.jerk_limit": 1e-9}, "safety",
     ["mission.jerk_limit = 1e-09 m/s^3 cannot be honoured", "raise it"]),
    ("square", {"mission.goal_tolerance": 1e9}, "safety",
     ["mission.goal_tolerance must be at most 10000 m", "got 1e+09"]),
    ("square", {"mission.goal_tolerance": 3.0}, "safety",
     ["mission.goal_tolerance = 3 m must be below the length of every leg",
      "the leg to mission.goals[0] is 2 m"]),
    ("square", {"mission.goal_tolerance": 1e-300}, "safety",
     ["mission.goal_tolerance = 1e-300 m is below the sensor's position noise"]),
    ("square", {"mission.altitude": 1e300}, "safety",
     ["mission.altitude must be at most 1000 m", "got 1e+300"]),
    ("square", {"schedule.rate": 1e-300}, "periodic",
     ["schedule.rate = 1e-300 Hz checks less than once per horizon", "at least 0.2 Hz"]),
    ("square", {"faults.wind_scale": 1e6}, "safety",
     ["faults.wind_scale must be at most 100", "got 1e+06"]),
    ("square", {"uncertainty.wind": [1e6, 0.0]}, "safety",
     ["uncertainty.wind must be at most 50 m/s long"]),
    ("square", {"mission.start": [1e300, 0.0]}, "safety", ["mission.start must lie within"]),
    ("crossing", {"obstacles.0.velocity_bound": 1e300}, "safety",
     ["obstacles[0].velocity_bound must be at most 50 m/s"]),
    ("square", {"mission.max_speed": 1e300}, "safety",
     ["mission.max_speed must be at most 50 m/s"]),
    ("line", {"mission.goals": [[1000.0, 0.0]]}, "safety",
     ["the leg mission.start -> mission.goals[0] = [1000, 0] is 1000 m, 1000 s",
      f"legs of at most {MAX_LEG_TIME:g} s; add intermediate goals"]),
    ("square", {"uncertainty.sensor": 1e300}, "safety",
     ["uncertainty.sensor must have semi-axes of at most 10"]),
    ("square", {"vehicle.attitude_frequency": 1e300}, "safety",
     ["vehicle.attitude_frequency must be at most 50 rad/s"]),
])
def test_issue_examples_are_rejected_before_flight(tmp_path, name, changes, mode, fragments):
    message = rejected(tmp_path, name, changes, mode)
    for fragment in fragments:
        assert fragment in message, message
    # The advice is never "more reach sets" where more cannot help.
    if "reach_sets" in changes and changes["reach_sets"] > 20000 or "horizon" in str(changes):
        assert "more reach sets" not in message


def test_the_stable_step_is_where_the_tracking_law_turns_unstable():
    stable = largest_stable_step()
    assert DT_RANGE[0] < stable <= DT_RANGE[1]
    assert tracking_spectral_radius(stable) < 1.0 < tracking_spectral_radius(stable + 1e-5)


def test_a_scenario_built_in_code_has_no_source_prefix():
    square = load_scenario("square")
    bad = square.replace(mission={"jerk_limit": 1e-9})
    with pytest.raises(ValueError, match=r"^square \(built-in\): mission\.jerk_limit"):
        check_mission(bad, "safety")
    built = parse_scenario(fuzz.mutated(fuzz.builtin_document("square"),
                                        "mission.jerk_limit", 1e-9))
    with pytest.raises(ValueError, match=r"^mission\.jerk_limit = 1e-09"):
        check_mission(built, "safety")


def test_a_honourable_jerk_limit_flies_and_the_derived_one_is_checked():
    square = load_scenario("square")
    check_mission(square.replace(mission={"jerk_limit": 1e-3}), "safety")
    check_mission(square, "safety-liveness")
    with pytest.raises(ValueError, match="derived from uncertainty.input and "
                                         "model.attitude_frequency"):
        check_mission(square, "safety", jerk_limit=1e-9)


def test_legs_up_to_the_limit_are_planned():
    line = load_scenario("line")
    # 450 s of flight at 1 m/s: within MAX_LEG_TIME, and the planner times it.
    check_mission(line.replace(mission={"goals": [[450.0, 0.0]]}), "safety")
    with pytest.raises(ValueError, match="legs of at most 500 s"):
        check_mission(line.replace(mission={"goals": [[501.0, 0.0]]}), "safety")


def test_preflight_prints_no_warning_on_extreme_but_valid_values():
    square = load_scenario("square")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for changes in ({"uncertainty": {"drag": [10.0, 10.0]}},
                        {"mission": {"start": [9999.0, -9999.0], "goals": [[9990.0, -9990.0]]}},
                        {"uncertainty": {"wind": [0.0, 0.0], "sensor": 1e-300}},
                        {"schedule": {"horizon": 0.1, "reach_sets": 4}}):
            scenario = square.replace(**changes)
            try:
                check_mission(scenario, "safety-liveness")
            except ValueError:
                pass
    assert math.isfinite(np.float64(largest_stable_step()))
