"""drake_reach: reachability-based self-triggered scheduling and replanning of UAV
operations, as a Drake systems-framework Diagram.

The math (``Ellipsoid``, Minkowski-sum bounds, ``LinearModel``, ``reach_tube``,
``next_check``, planning) is plain numpy / MathematicalProgram code; the Drake
systems (plant, wind, sensor, cascade, player, scheduler) are thin LeafSystems over
it. Names are imported lazily, so ``import drake_reach`` stays cheap and a user of
the math alone never loads the systems framework.
"""

import importlib

__version__ = "0.1.0"

# Public name -> module that defines it.
_EXPORTS = {
    # Reachability core (issue: ellipsoidal reachability core).
    "Ellipsoid": "ellipsoid",
    "LinearModel": "linear_model",
    "ReachTube": "reach_tube",
    "reach_tube": "reach_tube",
    "CheckDecision": "scheduling",
    "next_check": "scheduling",
    "ObstacleForecast": "scheduling",
    # Plant, wind, sensor, cascade.
    "QuadrotorParameters": "quadrotor",
    "QuadrotorPlant": "quadrotor",
    "PidCascade": "cascade",
    "CascadeGains": "cascade",
    "WindSource": "wind",
    "BoundedNoiseSource": "wind",
    "EllipsoidalSensor": "sensor",
    # Moving obstacles (issue 14).
    "MovingObstacleSource": "obstacles",
    "ObstacleSensor": "obstacles",
    # Replanning.
    "plan_trajectory": "planning",
    "PlannedTrajectory": "planning",
    "remaining_goals": "planning",
    "OpenLoopPlan": "online_simulation",
    "simulate_tracking": "online_simulation",
    "replan": "online_simulation",
    # Mission.
    "Scenario": "scenario",
    "load_scenario": "scenario",
    "builtin_scenarios": "scenario",
    "InputSegment": "segments",
    "OpenLoopInputPlayer": "player",
    "SelfTriggeredScheduler": "scheduler",
    # The scheduling core: Algorithm 1 without Drake's systems framework.
    "SelfTriggeredPolicy": "policy",
    "Policy": "policy",
    "make_policy": "policy",
    "PolicyState": "policy_state",
    "Step": "policy_state",
    "OpenLoopPolicy": "baselines",
    "PeriodicPolicy": "baselines",
    "CheckRecord": "records",
    "ComputeClock": "timing",
    "ControllerGrid": "timing",
    # Settings, one owner each.
    "PolicySettings": "settings",
    "policy_settings": "settings",
    "replace_setting": "settings",
    # The post-flight audits, on any flight's arrays.
    "evaluate_flight": "evaluation",
    "MissionResult": "results",
    "MissionParts": "mission",
    "add_mission": "mission",
    "build_mission_diagram": "mission",
    "configure_simulator": "mission",
    "evaluate_mission": "mission",
    "mission_wind": "mission",
    "simulate": "mission",
    "MissionConfig": "scenario",
    "ScheduleConfig": "scenario",
    "UncertaintyConfig": "scenario",
    "VehicleConfig": "scenario",
    "ModelConfig": "scenario",
    "LagModel": "attitude_lag",
    # Many flights.
    "Job": "experiments",
    "fly": "experiments",
    "minkowski_outer": "minkowski",
    "render_diagram": "rendering",
    "add_meshcat": "meshcat_view",
    # A vehicle the project did not write, and identification from a flight log.
    "RotorPyVehicle": "rotorpy_vehicle",
    "identify": "identification",
}

__all__ = sorted(_EXPORTS)

# ``reach_tube`` names both a function and the module that defines it. Importing the
# module (as the scheduler does) would set the package attribute to the module and
# hide the function from ``from drake_reach import reach_tube``; binding the function
# here keeps the name the function's. The module imports only numpy.
from drake_reach.reach_tube import reach_tube  # noqa: E402


def __getattr__(name):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'drake_reach' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{module}"), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(__all__))
