"""What the vehicle measures, and how often: the scenario keys of two-rate sensing
(issue 22; docs/reachability.md, section 10).

- ``schedule.sensing``: ``"position"`` (the paper's: position, velocity and the
  obstacles measured together at the self-triggered checks) or ``"two-rate"``
  (the velocity measured at every controller tick as well, the velocity loop
  closed at the tick, the tubes ``velocity_loop.velocity_loop_tube``'s).
- ``uncertainty.velocity_sensor``: V, the per-tick velocity measurement's error
  shape (a scalar is the radius squared: 1e-4 is 0.01 m/s, or a 2x2 matrix).
  Given, it adds a velocity channel to the mission in either sensing mode, and the
  per-tick monitor (``tick_monitor``) watches every tick; required with
  ``"two-rate"``.
- ``schedule.velocity_gain``: K_v of the velocity loop, 1/s.

This module checks the values (it imports no systems framework and nothing heavy,
so loading a scenario stays cheap); what only a flight configuration can tell
(the gain's stability at the scenario's dt, the sensor against the gain) is
``preflight.check_sensing``.
"""

from __future__ import annotations

import numpy as np

from drake_reach.validation import as_in_range, as_shape_matrix, choice, largest_radius, \
    number, numeric, read_only

#: The sensing modes (``schedule.sensing``).
SENSING_MODES = ("position", "two-rate")

#: K_v, 1/s, when ``schedule.velocity_gain`` is left out: a quarter of the
#: cascade's omega_n = 20 rad/s (the loop's phase margin stays near 60 degrees with
#: the lag and the ZOH; analysis/results/two_rate_prototype_gains.md).
DEFAULT_VELOCITY_GAIN = 5.0

#: Largest ``schedule.velocity_gain``, 1/s: a velocity loop is slower than the
#: attitude loops it commands (``vehicle_config.ATTITUDE_FREQUENCY_RANGE`` ends at
#: 50 rad/s).
MAX_VELOCITY_GAIN = 50.0

#: Largest semi-axis of ``uncertainty.velocity_sensor``, m/s (the position
#: sensor's ``MAX_NOISE_RADIUS``).
MAX_VELOCITY_SENSOR_RADIUS = 10.0


def sensor_shape(value) -> np.ndarray | None:
    """``uncertainty.velocity_sensor`` as a read-only (2, 2) shape, or None."""
    if value is None:
        return None
    key = "uncertainty.velocity_sensor"
    shape = read_only(as_shape_matrix(key, numeric(key, value), 2))
    radius = largest_radius(shape)
    if radius > MAX_VELOCITY_SENSOR_RADIUS:
        raise ValueError(f"{key} must have semi-axes of at most "
                         f"{MAX_VELOCITY_SENSOR_RADIUS:g} m/s, got a largest semi-axis "
                         f"of {radius:.3g} m/s")
    return shape


def check_schedule(schedule) -> None:
    """``schedule.sensing`` and ``schedule.velocity_gain`` (in (0,
    ``MAX_VELOCITY_GAIN``] 1/s) of a ``ScheduleConfig`` being constructed."""
    choice("schedule.sensing", schedule.sensing, SENSING_MODES)
    object.__setattr__(schedule, "velocity_gain", as_in_range(
        "schedule.velocity_gain", number("schedule.velocity_gain", schedule.velocity_gain),
        0.0, MAX_VELOCITY_GAIN, unit=" /s", allow_low=False,
        why="a velocity loop is slower than the attitude loops"))


def check_scenario(schedule, uncertainty) -> None:
    """The keys that go together: two-rate sensing needs a velocity sensor."""
    if schedule.sensing == "two-rate" and uncertainty.velocity_sensor is None:
        raise ValueError('uncertainty.velocity_sensor is required with schedule.sensing = '
                         '"two-rate" (the per-tick velocity error shape, e.g. 1e-4 for '
                         '0.01 m/s)')


#: Largest ``K_v r_V`` in m/s^2, the feedback's share of the velocity sensor's
#: error: the loop's command then jumps by up to ``2 K_v r_V`` from tick to tick,
#: and the cascade's residual model (``LAG_MARGIN - 1`` of the linear lag) was
#: measured under such commands up to 0.25 (analysis/results/feedback_residual.md:
#: K_v = 5 /s with r_V = 0.05 m/s).
MAX_FEEDBACK_NOISE = 0.25


def check_flight(scenario, mode: str, lag) -> None:
    """What two-rate sensing needs before flight (``preflight.check_mission``):
    t_r = 0, the predicted lag of a critically damped cascade without delay, a
    velocity sensor the residual model can carry at the gain (``K_v r_V <=
    MAX_FEEDBACK_NOISE``), and a gain whose sampled loop is stable at dt with a
    residual that covers itself (``velocity_loop.velocity_loop_tube`` over one
    horizon). Raises ValueError naming the key."""
    schedule, u = scenario.schedule, scenario.uncertainty
    if schedule.sensing != "two-rate" or mode not in ("safety", "safety-liveness"):
        return
    prefix = 'with schedule.sensing = "two-rate"'
    if schedule.compute_time != 0.0:
        raise ValueError(f"schedule.compute_time must be 0 {prefix} (the closed loop's "
                         f"carried set over t_r is not implemented), got "
                         f"{schedule.compute_time!r}")
    if schedule.cascade_lag != "predicted":
        raise ValueError(f"schedule.cascade_lag must be 'predicted' {prefix}, got "
                         f"{schedule.cascade_lag!r}")
    if not lag.is_cascade:
        raise ValueError(f"model.lag_damping must be 1 and model.lag_delay 0 {prefix} (the "
                         f"closed loop's tube is for a critically damped lag), got "
                         f"{lag.damping:g} and {lag.delay:g} s")
    radius = largest_radius(u.velocity_sensor)
    noise = schedule.velocity_gain * radius
    if noise > MAX_FEEDBACK_NOISE:
        raise ValueError(
            f"uncertainty.velocity_sensor has a semi-axis of {radius:.3g} m/s: at schedule.velocity_gain = {schedule.velocity_gain:g} /s the feedback "
            f"carries {noise:.3g} m/s^2 of sensor error, more than the {MAX_FEEDBACK_NOISE:g} "
            "m/s^2 the cascade's residual model covers (analysis/results/"
            "feedback_residual.md); use a better sensor or a lower gain")
    _check_gain(scenario, lag)


def _check_gain(scenario, lag) -> None:
    from drake_reach.ellipsoid import Ellipsoid
    from drake_reach.settings import LAG_MARGIN, input_budget, planning_model
    from drake_reach.velocity_loop import VelocityLoop, velocity_loop_tube

    schedule, u = scenario.schedule, scenario.uncertainty
    loop = VelocityLoop(gain=schedule.velocity_gain, sensor_shape=u.velocity_sensor,
                        attitude_frequency=lag.frequency, residual_fraction=LAG_MARGIN - 1.0)
    start = Ellipsoid(np.r_[scenario.mission.start, 0.0, 0.0], u.sensor)
    wind = Ellipsoid(np.zeros(2), scenario.wind_bound_shape())
    try:
        velocity_loop_tube(planning_model(scenario), start,
                           np.zeros((schedule.reach_sets, 2)), scenario.dt,
                           max(input_budget(scenario)[1], 1e-3)**2 * np.eye(2), loop,
                           disturbance=wind)
    except ValueError as error:
        raise ValueError(f"schedule.velocity_gain = {schedule.velocity_gain:g} /s: "
                         + " ".join(str(error).split())) from None
