"""The true vehicle ([vehicle]) and the scheduler's model ([model]) of a scenario,
and the plant they build (QuadrotorParameters.from_vehicle, velocity drag)."""

import dataclasses
import json
import tomllib
from pathlib import Path

import numpy as np
import pytest

from drake_reach.cascade import CascadeGains
from drake_reach.quadrotor import GRAVITY, QuadrotorParameters, QuadrotorPlant
from drake_reach.scenario import builtin_scenarios, load_scenario, parse_scenario
from drake_reach.vehicle_config import (DEFAULT_ATTITUDE_FREQUENCY, MIN_ATTITUDE_AUTHORITY,
                                        PHYSICAL_KEYS, ModelConfig, VehicleConfig,
                                        attitude_authority)

from helpers import MINIMAL

SNAPSHOT = Path(__file__).parent / "data" / "builtin_scenarios_parsed.json"


def with_tables(**tables) -> dict:
    data = tomllib.loads(MINIMAL)
    data.update(tables)
    return data


def _plain(value):
    if isinstance(value, np.ndarray):
        return {"array": value.tolist(), "shape": list(value.shape)}
    if dataclasses.is_dataclass(value):
        return {f.name: _plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
    return value


@pytest.mark.parametrize("name", builtin_scenarios())
def test_builtins_parse_to_the_values_they_had(name):
    # The snapshot was written from the parser before [vehicle] gained physical
    # keys and [model] existed; every old field keeps its exact value.
    old = json.loads(SNAPSHOT.read_text())[name]
    scenario = load_scenario(name)
    for table, fields in old.items():
        if isinstance(fields, dict) and "array" not in fields:
            for field, value in fields.items():
                assert _plain(getattr(getattr(scenario, table), field)) == value, (table, field)
        else:
            assert _plain(getattr(scenario, table)) == fields, table


@pytest.mark.parametrize("name", builtin_scenarios())
def test_builtins_fly_the_hummingbird_and_believe_it(name):
    scenario = load_scenario(name)
    assert QuadrotorParameters.from_vehicle(scenario.vehicle) == QuadrotorParameters.hummingbird()
    assert QuadrotorParameters.from_vehicle(scenario.model) == QuadrotorParameters.hummingbird()
    assert scenario.vehicle.attitude_frequency == CascadeGains().attitude_frequency
    assert DEFAULT_ATTITUDE_FREQUENCY == CascadeGains().attitude_frequency
    assert scenario.model.differs_from(scenario.vehicle) == ()
    assert scenario.model.inherited == frozenset(PHYSICAL_KEYS)
    assert (scenario.model.wind, scenario.model.lag_damping, scenario.model.lag_delay) == (
        "drift", 1.0, 0.0)
    assert CascadeGains().attitude_damping == scenario.model.lag_damping


def test_model_keys_left_out_take_the_vehicles_values():
    scenario = parse_scenario(with_tables(
        vehicle={"mass": 0.65, "attitude_frequency": 10.0, "velocity_drag": [0.3, 0.3]},
        model={"attitude_frequency": 20.0, "lag_delay": 0.01}))
    vehicle, model = scenario.vehicle, scenario.model
    assert (vehicle.mass, vehicle.attitude_frequency) == (0.65, 10.0)
    np.testing.assert_array_equal(vehicle.velocity_drag, [0.3, 0.3])
    assert model.mass == 0.65 and model.attitude_frequency == 20.0 and model.lag_delay == 0.01
    np.testing.assert_array_equal(model.velocity_drag, [0.3, 0.3])
    assert model.differs_from(vehicle) == ("attitude_frequency",)
    assert "attitude_frequency" not in model.inherited and "mass" in model.inherited


def test_replace_keeps_inherited_keys_following_the_vehicle():
    square = load_scenario("square")
    heavy = square.replace(vehicle={"mass": 0.65})
    assert heavy.model.mass == 0.65  # the model was never told otherwise
    believed = heavy.replace(model={"mass": 0.5})
    assert believed.model.differs_from(believed.vehicle) == ("mass",)
    slower = believed.replace(vehicle={"attitude_frequency": 10.0})
    assert slower.model.attitude_frequency == 10.0 and slower.model.mass == 0.5
    assert square.vehicle.mass == 0.5 and square.model.mass == 0.5


def test_mismatch_parameters_build_the_plant_they_describe():
    vehicle = VehicleConfig(mass=0.65, inertia_scale=2.0, thrust_coefficient_scale=0.8,
                            velocity_drag=[0.3, 0.2])
    parameters = QuadrotorParameters.from_vehicle(vehicle)
    base = QuadrotorParameters.hummingbird()
    assert parameters.mass == 0.65
    np.testing.assert_allclose(parameters.inertia, 2.0 * np.array(base.inertia), rtol=1e-15)
    assert parameters.thrust_coefficient == pytest.approx(0.8 * base.thrust_coefficient)
    assert parameters.moment_coefficient == pytest.approx(0.8 * base.moment_coefficient)
    assert parameters.velocity_drag == (0.3, 0.2)


def derivatives(plant, state, rotor_speeds_squared, wind):
    context = plant.CreateDefaultContext()
    plant.SetState(context, state)
    plant.GetInputPort("rotor_speeds_squared").FixValue(context, rotor_speeds_squared)
    plant.GetInputPort("wind").FixValue(context, wind)
    return plant.EvalTimeDerivatives(context).CopyToVector()


def test_velocity_drag_is_minus_c_v_in_the_world_xy_acceleration():
    drag = (0.3, 0.7)
    parameters = dataclasses.replace(QuadrotorParameters.hummingbird(), velocity_drag=drag)
    plant, plain = QuadrotorPlant(parameters, drag=(0.1, 0.2)), QuadrotorPlant(drag=(0.1, 0.2))
    state = plain.hover_state((0.0, 0.0, 1.0))
    state[6:9] = [0.8, -0.5, 0.1]                    # moving, level
    hover = parameters.hover_rotor_speed_squared()
    wind = np.array([0.02, -0.04])
    with_drag = derivatives(plant, state, [hover] * 4, wind)
    without = derivatives(plain, state, [hover] * 4, wind)
    # Level at hover thrust: a_xy = k o w - c o v (by hand), a_z = 0.
    np.testing.assert_allclose(with_drag[6:8], [0.1 * 0.02 - 0.3 * 0.8, -0.2 * 0.04 + 0.7 * 0.5],
                               rtol=1e-12)
    np.testing.assert_allclose(with_drag[6:8] - without[6:8], [-0.3 * 0.8, 0.7 * 0.5],
                               rtol=1e-12)
    np.testing.assert_array_equal(np.delete(with_drag, [6, 7]), np.delete(without, [6, 7]))
    assert with_drag[8] == pytest.approx(0.0, abs=1e-12) and GRAVITY > 0


def test_zero_velocity_drag_leaves_the_plant_expression_unchanged():
    default = QuadrotorPlant()
    explicit = QuadrotorPlant(QuadrotorParameters.from_vehicle(VehicleConfig()))
    rng = np.random.default_rng(3)
    for _ in range(5):
        state = rng.normal(size=12) * 0.3
        rotors = rng.uniform(1e5, 3e5, 4)
        wind = rng.normal(size=2) * 0.1
        np.testing.assert_array_equal(derivatives(default, state, rotors, wind),
                                      derivatives(explicit, state, rotors, wind))
    # And symbolically: the same expression, not only the same numbers.
    from pydrake import symbolic

    from drake_reach.quadrotor import quadrotor_dynamics

    state = symbolic.MakeVectorContinuousVariable(12, "q")
    rotors = symbolic.MakeVectorContinuousVariable(4, "w2")
    wind = symbolic.MakeVectorContinuousVariable(2, "wind")
    base = QuadrotorParameters.hummingbird()
    for built, printed in zip(
            quadrotor_dynamics(state, rotors, wind, explicit.parameters, (0.1, 0.1),
                               math=symbolic),
            quadrotor_dynamics(state, rotors, wind, base, (0.1, 0.1), math=symbolic)):
        assert built.EqualTo(printed)
    # v_x enters a_x only through a nonzero drag (the test can fail).
    dragged = dataclasses.replace(base, velocity_drag=(0.3, 0.0))
    assert quadrotor_dynamics(state, rotors, wind, dragged, math=symbolic)[6].GetVariables() \
        .include(state[6])
    assert not quadrotor_dynamics(state, rotors, wind, base, math=symbolic)[6].GetVariables() \
        .include(state[6])


@pytest.mark.parametrize("tables, fragment", [
    ({"vehicle": {"mass": 0.0}}, "vehicle.mass must be >= 0.25 kg"),
    ({"vehicle": {"mass": 1e300}}, "vehicle.mass must be at most 1 kg"),
    ({"vehicle": {"thrust_coefficient_scale": 0.1}}, "vehicle.thrust_coefficient_scale must "
                                                     "be >= 0.5"),
    ({"vehicle": {"inertia_scale": 10.0}}, "vehicle.inertia_scale must be at most 2"),
    ({"vehicle": {"attitude_frequency": 50.0, "inertia_scale": 2.0}},
     "vehicle.attitude_frequency = 50 rad/s is too fast for vehicle.inertia_scale = 2"),
    ({"vehicle": {"inertia_scale": float("nan")}}, "vehicle.inertia_scale must be finite"),
    ({"vehicle": {"attitude_frequency": 1e-300}}, "vehicle.attitude_frequency must be >= 5"),
    ({"vehicle": {"velocity_drag": [1e308, 0.0]}}, "vehicle.velocity_drag[0] must be at most 10"),
    ({"vehicle": {"velocity_drag": 0.3}}, "vehicle.velocity_drag must have shape (2,)"),
    ({"vehicle": {"mass": "heavy"}}, "vehicle.mass must be a number, got 'heavy'"),
    ({"vehicle": {"radius": 1e300}}, "vehicle.radius must be at most 2 m"),
    ({"model": {"wind": "gale"}}, "model.wind must be one of 'drift', 'force', got 'gale'"),
    ({"model": {"lag_damping": 0.0}}, "model.lag_damping must be >= 0.1"),
    ({"model": {"lag_delay": -1}}, "model.lag_delay must be >= 0 s"),
    ({"model": {"lag_delay": 2**70}}, "model.lag_delay must be at most 0.5 s"),
    ({"model": {"attitude_frequency": 50.0, "mass": 0.25}},
     "model.attitude_frequency = 50 rad/s is too fast"),
    ({"model": {"radius": 0.1}}, "unknown key model.radius"),
    ({"model": {"mas": 0.5}}, "did you mean model.mass?"),
    ({"model": 3}, "model must be a table"),
])
def test_bad_vehicle_and_model_values_name_their_key(tables, fragment):
    with pytest.raises(ValueError) as error:
        parse_scenario(with_tables(**tables))
    assert fragment in str(error.value)


def test_attitude_authority_is_the_tilt_error_where_the_rotors_saturate():
    # Hummingbird at hover: w_h = m g / (4 kappa_f); the moment 2 d kappa_f w_h =
    # d m g / 2 = 0.417 N m meets I_yy omega^2 theta = 3.68e-3 * 400 * theta at
    # theta = 0.283 rad.
    assert attitude_authority(VehicleConfig()) == pytest.approx(
        0.17 * 0.5 * 9.81 / 2 / (3.68e-3 * 20.0**2), rel=1e-12)
    # The corners of the box: fast, heavy-inertia and light is refused, heavier is not.
    VehicleConfig(attitude_frequency=50.0, inertia_scale=2.0, mass=1.0)
    with pytest.raises(ValueError, match="too fast"):
        VehicleConfig(attitude_frequency=50.0, inertia_scale=2.0, mass=0.5)
    assert attitude_authority(VehicleConfig(attitude_frequency=50.0, inertia_scale=2.0,
                                            mass=1.0)) > MIN_ATTITUDE_AUTHORITY


def test_model_built_in_code_is_resolved_by_the_scenario():
    square = load_scenario("square")
    custom = dataclasses.replace(square, model=ModelConfig(attitude_frequency=10.0))
    assert custom.model.attitude_frequency == 10.0 and custom.model.mass == 0.5
    assert custom.model.inherited == frozenset(PHYSICAL_KEYS) - {"attitude_frequency"}
    with pytest.raises(ValueError, match="model must be a ModelConfig"):
        dataclasses.replace(square, model={"mass": 1.0})


def test_a_resolved_model_survives_pickling_for_worker_processes():
    import pickle

    scenario = load_scenario("square").replace(model={"attitude_frequency": 10.0})
    copy = pickle.loads(pickle.dumps(scenario))
    assert copy.model.inherited == scenario.model.inherited
    assert copy.replace(vehicle={"mass": 0.7}).model.mass == 0.7
    assert copy.replace(vehicle={"mass": 0.7}).model.attitude_frequency == 10.0
