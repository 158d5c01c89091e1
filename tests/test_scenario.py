"""Scenario TOML files: the built-ins parse to the paper's numbers, and every bad
value is rejected with a ValueError that names its dotted key."""

import dataclasses
import tomllib

import numpy as np
import pytest

from drake_reach.scenario import (
    DEFAULT_CLEARANCE, Scenario, builtin_scenarios, load_scenario, parse_scenario)

from helpers import MINIMAL


def minimal() -> dict:
    return tomllib.loads(MINIMAL)


def test_builtins_are_listed():
    assert builtin_scenarios() == ["crossing", "experiment", "line", "square"]


def test_square_matches_paper_section_vi():
    scenario = load_scenario("square")
    assert scenario.name == "square"
    np.testing.assert_array_equal(scenario.mission.start, [0.0, 0.0])
    np.testing.assert_array_equal(scenario.mission.goals,
                                  [[2.0, 0.0], [2.0, 2.0], [0.0, 2.0], [0.0, 0.0]])
    np.testing.assert_array_equal(scenario.obstacles, [[0.50, 2.15, 0.0], [2.10, 1.00, 0.0]])
    assert scenario.vehicle.preset == "hummingbird"
    assert scenario.vehicle.radius == 0.05
    assert scenario.mission.altitude == 1.0
    assert scenario.mission.max_speed == 0.75
    assert scenario.mission.goal_tolerance == 0.05
    assert scenario.mission.clearance == 0.1
    np.testing.assert_array_equal(scenario.uncertainty.sensor, 1e-4 * np.eye(4))
    np.testing.assert_array_equal(scenario.uncertainty.input, 0.0225 * np.eye(2))
    np.testing.assert_array_equal(scenario.uncertainty.wind, [0.01, 0.01])
    np.testing.assert_array_equal(scenario.uncertainty.gust, np.zeros((2, 2)))
    np.testing.assert_array_equal(scenario.uncertainty.drag, [0.1, 0.1])
    assert scenario.schedule.horizon == 5.0
    assert scenario.schedule.reach_sets == 200
    assert scenario.schedule.deviation == 0.25
    assert scenario.schedule.compute_time == 0.0
    assert scenario.schedule.rate == 40.0
    assert scenario.dt == 0.025


def test_line_matches_paper_figure_3():
    scenario = load_scenario("line")
    np.testing.assert_array_equal(scenario.mission.start, [0.0, 0.0])
    np.testing.assert_array_equal(scenario.mission.goals, [[2.0, 0.0]])
    assert scenario.obstacles.shape == (0, 3)
    np.testing.assert_array_equal(scenario.uncertainty.sensor, 0.001 * np.eye(4))
    np.testing.assert_array_equal(scenario.uncertainty.input, 0.054 * np.eye(2))
    np.testing.assert_array_equal(scenario.uncertainty.wind, [0.1, 0.1])
    assert scenario.schedule.horizon == 2.0
    assert scenario.schedule.reach_sets == 200
    assert scenario.mission.max_speed == 1.0
    # A rest-to-rest flight of 2 m at <= 1 m/s lasts longer than the 2 s tube.
    distance = np.linalg.norm(scenario.mission.goals[0] - scenario.mission.start)
    assert distance / scenario.mission.max_speed >= scenario.schedule.horizon


def test_experiment_matches_paper_section_vii():
    scenario = load_scenario("experiment")
    np.testing.assert_array_equal(scenario.mission.start, [0.4, -1.75])
    np.testing.assert_array_equal(scenario.mission.goals, [[0.4, 1.75]])
    assert scenario.mission.altitude == 1.0
    assert scenario.mission.goal_tolerance == 0.5
    assert scenario.schedule.reach_sets == 20
    assert scenario.schedule.horizon == 2.0
    assert scenario.dt == pytest.approx(0.1)
    assert scenario.vehicle.preset == "hummingbird"
    assert scenario.mission.max_speed == 0.5
    assert scenario.schedule.deviation == 0.5
    # The one obstacle sits on the straight line between start and goal.
    np.testing.assert_array_equal(scenario.obstacles, [[0.4, 0.0, 0.2]])


def test_arrays_are_read_only_and_scenario_is_frozen():
    scenario = load_scenario("square")
    for array in (scenario.mission.start, scenario.mission.goals, scenario.obstacles,
                  scenario.uncertainty.sensor, scenario.uncertainty.wind):
        with pytest.raises(ValueError, match="read-only"):
            array[0] = 1.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        scenario.name = "other"


def test_wind_bound_shape_is_ball_around_mean_wind_and_gust():
    scenario = parse_scenario(minimal())
    # |d| = 0.01 sqrt(2), no gust.
    np.testing.assert_allclose(scenario.wind_bound_shape(), 2e-4 * np.eye(2), rtol=1e-12)
    data = minimal()
    data["uncertainty"]["wind"] = [0.3, 0.4]
    data["uncertainty"]["gust"] = [[0.04, 0.0], [0.0, 0.01]]
    # (|d| + sqrt(lambda_max))^2 = (0.5 + 0.2)^2.
    np.testing.assert_allclose(parse_scenario(data).wind_bound_shape(), 0.49 * np.eye(2),
                               rtol=1e-12)


def test_defaults_of_optional_keys():
    scenario = parse_scenario(minimal(), default_name="mine")
    assert scenario.name == "mine"
    assert scenario.description == ""
    assert scenario.vehicle.preset == "hummingbird"
    assert scenario.vehicle.radius == 0.0
    assert scenario.mission.clearance == DEFAULT_CLEARANCE == 0.1
    np.testing.assert_array_equal(scenario.uncertainty.gust, np.zeros((2, 2)))
    np.testing.assert_array_equal(scenario.uncertainty.drag, [0.0, 0.0])
    assert scenario.schedule.compute_time == 0.0
    assert scenario.schedule.rate == 40.0


def test_full_matrices_and_measured_compute_time():
    data = minimal()
    data["uncertainty"]["sensor"] = np.diag([1e-4, 2e-4, 3e-4, 4e-4]).tolist()
    data["uncertainty"]["input"] = [[0.002, 0.001], [0.001, 0.002]]
    data["schedule"]["compute_time"] = "measured"
    scenario = parse_scenario(data)
    np.testing.assert_array_equal(np.diag(scenario.uncertainty.sensor), [1e-4, 2e-4, 3e-4, 4e-4])
    assert scenario.uncertainty.input[0, 1] == 0.001
    assert scenario.schedule.compute_time == "measured"


def test_replace_changes_one_field_and_rechecks():
    square = load_scenario("square")
    fewer = square.replace(schedule={"reach_sets": 20}, name="square-20")
    assert fewer.schedule.reach_sets == 20
    assert fewer.dt == 0.25
    assert fewer.name == "square-20"
    assert square.schedule.reach_sets == 200
    with pytest.raises(ValueError, match="schedule.deviation"):
        square.replace(schedule={"deviation": -1.0})
    with pytest.raises(ValueError, match="mission.start"):
        square.replace(obstacles=[[0.0, 0.0]])


def test_path_loading_and_file_stem_name(tmp_path):
    path = tmp_path / "my_flight.toml"
    path.write_text(MINIMAL)
    assert load_scenario(path).name == "my_flight"
    assert load_scenario(str(path)).name == "my_flight"
    assert isinstance(load_scenario(str(path)), Scenario)


def _set(data, dotted, value):
    *parents, last = dotted.split(".")
    table = data
    for parent in parents:
        table = table[int(parent)] if parent.isdigit() else table.setdefault(parent, {})
    table[last] = value
    return data


@pytest.mark.parametrize("dotted, value, key, fragment", [
    ("bogus", 1, "bogus", "unknown key"),
    ("mission.speed", 1.0, "mission.speed", "unknown key"),
    ("uncertainty.noise", 1.0, "uncertainty.noise", "unknown key"),
    ("obstacles.0.height", 1.0, "obstacles[0].height", "unknown key"),
    ("vehicle.masss", 1.0, "vehicle.masss", "did you mean vehicle.mass?"),
    ("mission.max_speed", True, "mission.max_speed", "number"),
    ("mission.max_speed", "1.0", "mission.max_speed", "number"),
    ("vehicle.radius", False, "vehicle.radius", "number"),
    ("schedule.reach_sets", 20.0, "schedule.reach_sets", "integer"),
    ("schedule.reach_sets", True, "schedule.reach_sets", "integer"),
    ("schedule.reach_sets", 0, "schedule.reach_sets", "between 1"),
    ("mission.max_speed", float("nan"), "mission.max_speed", "finite"),
    ("uncertainty.wind", [0.01, float("inf")], "uncertainty.wind", "finite"),
    ("uncertainty.sensor", float("nan"), "uncertainty.sensor", "finite"),
    ("uncertainty.input", [[1.0, 0.0], [0.0, -1.0]], "uncertainty.input", "semidefinite"),
    ("uncertainty.input", [[1.0, 0.5], [0.0, 1.0]], "uncertainty.input", "symmetric"),
    ("uncertainty.sensor", [[1.0, 0.0], [0.0, 1.0]], "uncertainty.sensor", "4x4"),
    ("uncertainty.sensor", -1e-4, "uncertainty.sensor", ">= 0"),
    ("uncertainty.gust", [[1.0, 2.0], [2.0, 1.0]], "uncertainty.gust", "semidefinite"),
    ("uncertainty.wind", [0.01, 0.01, 0.0], "uncertainty.wind", "shape"),
    ("uncertainty.drag", [-0.1, 0.1], "uncertainty.drag", ">= 0"),
    ("mission.start", [0.0], "mission.start", "shape"),
    ("mission.goals", [], "mission.goals", "at least one goal"),
    ("mission.goals", [2.0, 0.0], "mission.goals", "shape"),
    ("mission.goals", [[1.0, 1.05]], "mission.goals[0]", "inside obstacles[0]"),
    ("obstacles.0.position", [0.0, 0.05], "mission.start", "inside obstacles[0]"),
    ("obstacles.0.radius", -0.1, "obstacles[0].radius", ">= 0"),
    ("obstacles.0.position", [1.0], "obstacles[0].position", "shape"),
    ("vehicle.radius", -0.05, "vehicle.radius", ">= 0"),
    ("vehicle.preset", "crazyflie", "vehicle.preset", "hummingbird"),
    ("mission.max_speed", 0.0, "mission.max_speed", "> 0"),
    ("mission.max_speed", -1.0, "mission.max_speed", "> 0"),
    ("mission.goal_tolerance", 0.0, "mission.goal_tolerance", "> 0"),
    ("mission.clearance", -0.1, "mission.clearance", ">= 0"),
    ("schedule.horizon", 0.0, "schedule.horizon", "> 0"),
    ("schedule.deviation", -0.25, "schedule.deviation", "> 0"),
    ("schedule.rate", 0, "schedule.rate", "> 0"),
    ("schedule.compute_time", "slow", "schedule.compute_time", "measured"),
    ("schedule.compute_time", -0.1, "schedule.compute_time", ">= 0"),
    ("schedule.compute_time", 2.0, "schedule.compute_time", "< schedule.horizon"),
    ("name", 3, "name", "string"),
    ("description", ["a"], "description", "string"),
    ("vehicle", 3, "vehicle", "table"),
    ("obstacles", {"position": [1.0, 1.0]}, "obstacles", "array of tables"),
])
def test_bad_values_name_their_key(dotted, value, key, fragment):
    data = _set(minimal(), dotted, value)
    with pytest.raises(ValueError) as error:
        parse_scenario(data)
    message = str(error.value)
    assert key in message, message
    assert fragment in message, message


def test_rejection_shows_the_value():
    with pytest.raises(ValueError, match=r"uncertainty\.input.*-1"):
        parse_scenario(_set(minimal(), "uncertainty.input", -1.0))
    with pytest.raises(ValueError, match=r"mission\.speed = 1\.5"):
        parse_scenario(_set(minimal(), "mission.speed", 1.5))


def test_missing_required_key_is_named():
    data = minimal()
    del data["schedule"]["deviation"]
    with pytest.raises(ValueError, match="missing required key schedule.deviation"):
        parse_scenario(data)
    data = minimal()
    del data["mission"]
    with pytest.raises(ValueError, match="missing required key mission"):
        parse_scenario(data)


def test_toml_nan_literal_is_rejected(tmp_path):
    path = tmp_path / "nan.toml"
    path.write_text(MINIMAL.replace("max_speed = 1.0", "max_speed = nan"))
    with pytest.raises(ValueError, match=r"nan\.toml: mission\.max_speed must be finite"):
        load_scenario(path)


def test_missing_file_invalid_toml_and_unknown_name(tmp_path):
    with pytest.raises(ValueError, match="does not exist"):
        load_scenario(tmp_path / "absent.toml")
    broken = tmp_path / "broken.toml"
    broken.write_text("[mission\nstart = 1")
    with pytest.raises(ValueError, match="broken.toml: not valid TOML"):
        load_scenario(broken)
    with pytest.raises(ValueError, match="unknown scenario 'squares'.*experiment, line, square"):
        load_scenario("squares")


def test_schema_example_in_docs_parses():
    import re
    from pathlib import Path

    text = (Path(__file__).parent.parent / "docs" / "scenarios.md").read_text()
    (block,) = re.findall(r"```toml\n(.*?)```", text, re.S)
    scenario = parse_scenario(tomllib.loads(block))
    assert scenario.name == "square"
    assert scenario.schedule.reach_sets == 200
    assert scenario.obstacles.shape == (1, 3)


# --- a Scenario built or changed in code is checked like a file (issue 10) ----------


@pytest.mark.parametrize("changes, fragment", [
    ({"schedule": {"deviaton": 0.1}}, "unknown key schedule.deviaton = 0.1 (did you mean "
                                      "schedule.deviation?"),
    ({"mission": {"max_sped": 1.0}}, "did you mean mission.max_speed?"),
    ({"uncertainty": {"gusts": 0.0}}, "did you mean uncertainty.gust?"),
    ({"vehicle": {"radious": 0.1}}, "did you mean vehicle.radius?"),
    ({"shedule": {"deviation": 0.1}}, "unknown key shedule"),
    ({"schedule": {"bogus": 1}}, "unknown key schedule.bogus = 1 (known: horizon"),
])
def test_replace_rejects_unknown_keys_like_a_file(changes, fragment):
    square = load_scenario("square")
    with pytest.raises(ValueError) as error:
        square.replace(**changes)
    assert fragment in str(error.value)
    if "shedule" in changes:
        assert "did you mean schedule?" in str(error.value)
    if "bogus" in str(changes):
        assert "did you mean" not in str(error.value)


def test_file_and_code_give_the_same_unknown_key_error(tmp_path):
    path = tmp_path / "typo.toml"
    path.write_text(MINIMAL.replace("deviation = 0.25", "deviaton = 0.25\ndeviation = 0.25"))
    with pytest.raises(ValueError) as from_file:
        load_scenario(path)
    with pytest.raises(ValueError) as from_code:
        parse_scenario(minimal()).replace(schedule={"deviaton": 0.25})
    assert str(from_file.value) == f"{path}: {from_code.value}"
    assert "did you mean schedule.deviation?" in str(from_code.value)


def test_config_objects_built_in_code_raise_value_errors():
    from drake_reach import MissionConfig, ScheduleConfig

    with pytest.raises(ValueError, match="unknown key schedule.deviaton .*did you mean"):
        ScheduleConfig(horizon=5.0, reach_sets=200, deviaton=0.25)
    with pytest.raises(ValueError, match="missing required key schedule.deviation"):
        ScheduleConfig(horizon=5.0, reach_sets=200)
    with pytest.raises(ValueError, match="missing required key mission.goals"):
        MissionConfig(start=[0.0, 0.0], altitude=1.0, max_speed=1.0, goal_tolerance=0.1)
    with pytest.raises(ValueError, match="mission.max_speed must be > 0"):
        MissionConfig([0.0, 0.0], [[1.0, 0.0]], 1.0, -1.0, 0.1)
    square = load_scenario("square")
    with pytest.raises(ValueError, match="unknown key schedule.rates"):
        dataclasses.replace(square.schedule, rates=10.0)
    # A scenario assembled from configs in code equals the file's.
    built = Scenario(name="square", description=square.description, vehicle=square.vehicle,
                     mission=MissionConfig(start=[0.0, 0.0], goals=square.mission.goals,
                                           altitude=1.0, max_speed=0.75, goal_tolerance=0.05),
                     obstacles=square.obstacles, uncertainty=square.uncertainty,
                     schedule=ScheduleConfig(horizon=5.0, reach_sets=200, deviation=0.25))
    for table in ("mission", "schedule"):
        for field in dataclasses.fields(getattr(square, table)):
            np.testing.assert_array_equal(getattr(getattr(built, table), field.name),
                                          getattr(getattr(square, table), field.name))
