"""The vehicle that is flown and the model the scheduler believes: the scenario
tables ``[vehicle]`` and ``[model]`` (docs/scenarios.md).

``VehicleConfig`` describes the true quadrotor of the simulation (its preset, size,
mass, inertia, rotor thrust, the bandwidth of its attitude cascade and an
aerodynamic velocity drag the tubes do not model). ``ModelConfig`` holds the same
physical keys as the scheduler believes them, plus how its model treats the wind
and the cascade's lag; every physical key left out of ``[model]`` takes the
vehicle's value, so by default the model is exact. Both are frozen and complete
after ``Scenario`` resolves them: ``scenario.vehicle`` builds the plant and the
cascade, ``scenario.model`` the scheduler's model
(``QuadrotorParameters.from_vehicle`` takes either).

This module does not import the systems framework, so loading a scenario stays
cheap.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from drake_reach.validation import (as_finite_array, as_in_range, choice, keyword_checked,
                                    number, numeric, read_only)

#: The parameter sets a scenario may name in ``vehicle.preset``: the figures of
#: ``QuadrotorParameters`` (quadrotor.py cites their source).
PRESET_PARAMETERS = {
    "hummingbird": dict(mass=0.5, inertia=(3.65e-3, 3.68e-3, 7.03e-3), arm_length=0.17,
                        thrust_coefficient=5.57e-6, moment_coefficient=1.36e-7,
                        max_rotor_speed=1500.0),
}
VEHICLE_PRESETS = tuple(PRESET_PARAMETERS)

#: omega_n of the roll and pitch loops of the cascade that ``add_mission`` flies
#: when ``vehicle.attitude_frequency`` is left out (``CascadeGains()``), rad/s.
DEFAULT_ATTITUDE_FREQUENCY = 20.0

#: Range of ``mass`` (as a multiple of the preset's) and of the two scales: the
#: preset's cascade, designed on the hover linearization of the vehicle it flies,
#: flew the planner's commands (2 m/s^2) with no rotor saturated at every corner
#: of this box and of ``ATTITUDE_FREQUENCY_RANGE`` that ``MIN_ATTITUDE_AUTHORITY``
#: admits; at 10 times the inertia or a tenth of the mass it saturated its rotors
#: and diverged.
SCALE_RANGE = (0.5, 2.0)
#: Range of ``attitude_frequency`` in rad/s (RotorPy's Hummingbird is near 23).
ATTITUDE_FREQUENCY_RANGE = (5.0, 50.0)
#: The roll/pitch moment the rotors give at hover without changing the thrust,
#: 2 d kappa_f min(w_h, w_max^2 - w_h), must match the attitude loop's
#: proportional moment I omega_n^2 theta at a tilt error theta of at least this
#: (rad): below it the loop saturates the rotors (measured: 0.011-0.015 rad
#: diverged, 0.023 rad saturated 3 of 400 steps, the Hummingbird at 20 rad/s has
#: 0.29 rad).
MIN_ATTITUDE_AUTHORITY = 0.025
#: Largest ``velocity_drag`` coefficient in 1/s: a velocity time constant of 0.1 s
#: (rotor drag of small quadrotors is 0.3-0.5 /s).
MAX_VELOCITY_DRAG = 10.0
#: How the scheduler's model lets the wind act (``model.wind``): ``"drift"`` is
#: eq. 3's G = [I; diag(k)] (the wind carries the position); ``"force"`` lets it act
#: through the drag on the velocity relative to the air.
WIND_MODELS = ("drift", "force")
#: Range of ``model.lag_damping`` (zeta of the lag model omega_n^2 / (s^2 + 2 zeta
#: omega_n s + omega_n^2)).
LAG_DAMPING_RANGE = (0.1, 10.0)
#: Largest ``model.lag_delay`` in s: a cascade that answers half a second late
#: is not a multirotor's.
MAX_LAG_DELAY = 0.5
#: Largest ``model.input_residual`` in m/s^2: a model that misses more than this
#: (a tenth of g) is not a model of the vehicle.
MAX_INPUT_RESIDUAL = 1.0

#: The physical keys [vehicle] and [model] share (a [model] key left out takes the
#: vehicle's value).
PHYSICAL_KEYS = ("preset", "mass", "inertia_scale", "thrust_coefficient_scale",
                 "attitude_frequency", "velocity_drag")


def preset_mass(preset: str) -> float:
    """The preset's mass in kg."""
    return float(PRESET_PARAMETERS[preset]["mass"])


def _check_value(prefix: str, name: str, value, preset: str):
    """One physical key's value, range-checked on its own."""
    key = f"{prefix}{name}"
    if name == "preset":
        return choice(key, value, VEHICLE_PRESETS)
    if name == "velocity_drag":
        drag = as_finite_array(key, numeric(key, value), shape=(2,))
        for index, coefficient in enumerate(drag):
            as_in_range(f"{key}[{index}]", coefficient, 0.0, MAX_VELOCITY_DRAG, unit=" /s",
                        why="a velocity time constant of 0.1 s")
        return read_only(drag)
    if name == "attitude_frequency":
        return as_in_range(key, number(key, value), *ATTITUDE_FREQUENCY_RANGE,
                           unit=" rad/s", why="the range the preset's cascade flies")
    if name == "mass":
        low, high = (scale * preset_mass(preset) for scale in SCALE_RANGE)
        return as_in_range(key, number(key, value), low, high, unit=" kg",
                           why=f"0.5 to 2 times the {preset}'s {preset_mass(preset):g} kg")
    return as_in_range(key, number(key, value), *SCALE_RANGE,
                       why=f"a variant of the {preset} preset")


def attitude_authority(config) -> float:
    """The tilt error in rad at which the attitude loop's proportional moment
    I omega_n^2 theta reaches what the rotors give at hover without changing the
    thrust, 2 d kappa_f min(w_h, w_max^2 - w_h) (see ``MIN_ATTITUDE_AUTHORITY``)."""
    figures = PRESET_PARAMETERS[config.preset]
    thrust_coefficient = figures["thrust_coefficient"] * config.thrust_coefficient_scale
    hover = config.mass * 9.81 / (4.0 * thrust_coefficient)
    moment = 2.0 * figures["arm_length"] * thrust_coefficient * min(
        hover, figures["max_rotor_speed"] ** 2 - hover)
    inertia = config.inertia_scale * max(figures["inertia"][:2])
    return moment / (inertia * config.attitude_frequency ** 2)


def _check_vehicle(prefix: str, config):
    """The check that takes several keys: the attitude authority."""
    authority = attitude_authority(config)
    if authority < MIN_ATTITUDE_AUTHORITY:
        raise ValueError(
            f"{prefix}attitude_frequency = {config.attitude_frequency:g} rad/s is too fast "
            f"for {prefix}inertia_scale = {config.inertia_scale:g} and {prefix}mass = "
            f"{config.mass:g} kg: the rotors' moment at hover meets the attitude loop's at a "
            f"tilt error of {authority:.3g} rad, below {MIN_ATTITUDE_AUTHORITY:g} rad (the "
            "loop would saturate them); lower it")


@keyword_checked("vehicle.")
@dataclass(frozen=True, eq=False)
class VehicleConfig:
    """The vehicle that is flown (TOML table ``[vehicle]``).

    Args:
        preset: the quadrotor parameter set, one of ``VEHICLE_PRESETS``.
        radius: the vehicle's radius in metres; an obstacle disc is hit when the
            position is within ``obstacle radius + radius`` of its centre.
        mass: in kg; None (left out) for the preset's.
        inertia_scale: the body inertia as a multiple of the preset's.
        thrust_coefficient_scale: the rotors' thrust (and drag moment)
            coefficient kappa_f as a multiple of the preset's.
        attitude_frequency: omega_n of the cascade's roll and pitch loops in
            rad/s; None for ``DEFAULT_ATTITUDE_FREQUENCY``.
        velocity_drag: (c_x, c_y) in 1/s: the plant's world x-y acceleration
            gets ``- c v`` (an aerodynamic drag the tubes do not model unless
            ``[model]`` says so).
    """

    preset: str = "hummingbird"
    radius: float = 0.0
    mass: float | None = None
    inertia_scale: float = 1.0
    thrust_coefficient_scale: float = 1.0
    attitude_frequency: float | None = None
    velocity_drag: np.ndarray = (0.0, 0.0)

    def __post_init__(self):
        preset = _check_value("vehicle.", "preset", self.preset, "hummingbird")
        radius = as_in_range("vehicle.radius", number("vehicle.radius", self.radius), 0.0,
                             MAX_VEHICLE_RADIUS, unit=" m",
                             why="the largest multirotors span about 4 m")
        object.__setattr__(self, "radius", radius)
        defaults = {"mass": preset_mass(preset),
                    "attitude_frequency": DEFAULT_ATTITUDE_FREQUENCY}
        for name in PHYSICAL_KEYS[1:]:
            value = getattr(self, name)
            value = defaults[name] if value is None and name in defaults else value
            object.__setattr__(self, name, _check_value("vehicle.", name, value, preset))
        _check_vehicle("vehicle.", self)


#: Largest ``vehicle.radius`` in m.
MAX_VEHICLE_RADIUS = 2.0


@keyword_checked("model.")
@dataclass(frozen=True, eq=False)
class ModelConfig:
    """The vehicle as the scheduler believes it (TOML table ``[model]``).

    The physical keys are those of ``VehicleConfig`` (without ``radius``: the
    planner and the collision check both use the vehicle's size); each one left
    out (None) takes the vehicle's value when the ``Scenario`` resolves the
    model. A resolved model has no None, and ``inherited`` names the keys it
    took from the vehicle (they follow the vehicle in ``Scenario.replace``).

    Args:
        preset, mass, inertia_scale, thrust_coefficient_scale,
        attitude_frequency, velocity_drag: as in ``VehicleConfig``.
        wind: ``"drift"`` (eq. 3's G = [I; diag(k)], today's model) or
            ``"force"``: how the model lets the wind act (``WIND_MODELS``).
        lag_damping: zeta of the predicted cascade lag omega_n^2 / (s^2 +
            2 zeta omega_n s + omega_n^2); 1 (critically damped) by default.
        lag_delay: a pure delay in s before the cascade answers, >= 0.
        input_residual: m/s^2, >= 0: the acceleration these terms are known to
            miss (an identification's largest residual times its margin,
            ``identification.IdentifiedModel``); added to eta_u's radius in every
            tube, on top of ``uncertainty.input``'s lag allowance and noise.
    """

    preset: str | None = None
    mass: float | None = None
    inertia_scale: float | None = None
    thrust_coefficient_scale: float | None = None
    attitude_frequency: float | None = None
    velocity_drag: np.ndarray | None = None
    wind: str = "drift"
    lag_damping: float = 1.0
    lag_delay: float = 0.0
    input_residual: float = 0.0

    def __post_init__(self):
        preset = self.preset
        if preset is not None:
            preset = _check_value("model.", "preset", preset, "hummingbird")
        for name in PHYSICAL_KEYS[1:]:
            value = getattr(self, name)
            if value is not None:
                object.__setattr__(self, name, _check_value(
                    "model.", name, value, preset or "hummingbird"))
        choice("model.wind", self.wind, WIND_MODELS)
        object.__setattr__(self, "lag_damping", as_in_range(
            "model.lag_damping", number("model.lag_damping", self.lag_damping),
            *LAG_DAMPING_RANGE, why="zeta of the lag model; 1 is critically damped"))
        object.__setattr__(self, "lag_delay", as_in_range(
            "model.lag_delay", number("model.lag_delay", self.lag_delay), 0.0,
            MAX_LAG_DELAY, unit=" s", why="a cascade's delay is milliseconds"))
        object.__setattr__(self, "input_residual", as_in_range(
            "model.input_residual", number("model.input_residual", self.input_residual), 0.0,
            MAX_INPUT_RESIDUAL, unit=" m/s^2", why="a tenth of g: beyond it the model is not "
            "the vehicle's"))
        if not hasattr(self, "_inherited"):
            object.__setattr__(self, "_inherited", frozenset())

    @property
    def inherited(self) -> frozenset:
        """The physical keys this model took from the vehicle."""
        return self._inherited

    def given(self) -> dict:
        """The keys set explicitly (not taken from the vehicle), as keywords."""
        values = {name: getattr(self, name) for name in PHYSICAL_KEYS
                  if name not in self._inherited and getattr(self, name) is not None}
        values.update(wind=self.wind, lag_damping=self.lag_damping, lag_delay=self.lag_delay,
                      input_residual=self.input_residual)
        return values

    def resolved(self, vehicle: VehicleConfig) -> "ModelConfig":
        """The complete model: every key left out (or inherited before) takes
        ``vehicle``'s value. Raises ValueError (naming the ``model.`` keys)
        for a believed vehicle whose attitude loop would saturate its rotors."""
        inherited = frozenset(name for name in PHYSICAL_KEYS
                              if name in self._inherited or getattr(self, name) is None)
        values = {name: getattr(vehicle if name in inherited else self, name)
                  for name in PHYSICAL_KEYS}
        model = ModelConfig(**values, wind=self.wind, lag_damping=self.lag_damping,
                            lag_delay=self.lag_delay, input_residual=self.input_residual)
        _check_vehicle("model.", model)
        object.__setattr__(model, "_inherited", inherited)
        return model

    def differs_from(self, vehicle: VehicleConfig) -> tuple[str, ...]:
        """The physical keys whose value here is not the vehicle's (a model
        mismatch the scenario declares)."""
        return tuple(name for name in PHYSICAL_KEYS if not np.array_equal(
            np.asarray(getattr(self, name)), np.asarray(getattr(vehicle, name))))

