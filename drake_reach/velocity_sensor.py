"""The on-board velocity estimate of two-rate sensing (issue 22): ``v_meas_k = [v_x,
v_y](t_k) + eta_v,k`` at every controller tick, with ``eta_v,k`` uniform in
``E(0, V)`` (``uncertainty.velocity_sensor``).

The velocity is the one of the planning model (eq. 3's ``v``, the quadrotor's
``q[6:8]``). The paper's wind drifts the position directly (``p' = v + d``); a
ground-velocity sensor would read ``v + d(t_k)``, which says nothing about the
wind over the rest of the step, so under the tube's wind model (any signal in its
ball) measuring ``v`` loses nothing (docs/reachability.md, section 10).

The noise is a pure function of ``(seed, k)`` (``numpy.random.default_rng([seed,
stream, k])``), so a flight is reproducible from its seed and independent of the
integrator's steps, like ``sensor.EllipsoidalSensor``'s periodic variant (a
stream of its own, so the two sensors never share draws).
"""

from __future__ import annotations

import numpy as np

from pydrake.systems.framework import BasicVector, LeafSystem

from drake_reach.validation import as_positive, as_shape_matrix
from drake_reach.wind import ellipsoid_factor, uniform_in_ellipsoid

#: Indices of [v_x, v_y] in the eq. 2 state q.
VELOCITY_INDICES = (6, 7)

#: Samples are drawn in E(0, V) shrunk by this factor in radius, so that rounding
#: cannot carry one outside E(0, V).
SAMPLE_RADIUS_FACTOR = 1.0 - 1e-9

# Keeps this sensor's draws apart from sensor.EllipsoidalSensor's streams 0 and 1.
_STREAM = 2


class VelocitySensor(LeafSystem):
    """Measures ``[v_x, v_y] + eta_v`` every tick, eta_v uniform in E(0, V).

    .. pydrake_system::

        name: VelocitySensor
        input_ports:
        - state
        output_ports:
        - velocity_measurement

    ``state`` (12) is the quadrotor's q of eq. 2. At ``t = k period`` (k = 0, 1,
    ...) the sensor samples ``q[6:8]`` and adds ``noise(k)``;
    ``velocity_measurement`` (2) holds that until the next tick. The output is
    state, so the port has no direct feedthrough (no algebraic loop). A consumer
    that updates at the same tick reads the previous tick's value (Drake evaluates
    simultaneous discrete updates on the pre-update context); one that computes an
    output from it sees the current one.

    Args:
        shape: V (2x2, or a scalar s for s I: 1e-4 is 0.01 m/s).
        period: the tick, s (> 0).
        seed: integer >= 0.
    """

    def __init__(self, *, shape, period: float, seed: int = 0):
        super().__init__()
        self._shape = as_shape_matrix("shape", shape, 2)
        self._period = as_positive("period", period)
        if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)) or (
                seed < 0):
            raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
        self._seed = int(seed)
        self._factor = ellipsoid_factor(self._shape) * SAMPLE_RADIUS_FACTOR
        self._state_input = self.DeclareVectorInputPort("state", 12)
        self._held = self.DeclareDiscreteState(BasicVector(np.zeros(2)))
        self.DeclareInitializationDiscreteUpdateEvent(self._sample)
        # Offset 0, as the player's and the scheduler's ticks: their events then
        # fall at the same instants k * period bit for bit (an offset of one
        # period gives period + (k - 1) period, which can be an ulp earlier and
        # so be handled before a simultaneous consumer's update).
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=self._period, offset_sec=0.0, update=self._sample)
        self.DeclareStateOutputPort("velocity_measurement", self._held)

    @property
    def period(self) -> float:
        return self._period

    @property
    def seed(self) -> int:
        return self._seed

    def noise_bound(self):
        """``Ellipsoid(0, V)``, the set that contains every eta_v."""
        from drake_reach.ellipsoid import Ellipsoid
        return Ellipsoid(np.zeros(2), self._shape)

    def noise(self, index: int) -> np.ndarray:
        """eta_v at tick ``index`` (t = index period)."""
        return uniform_in_ellipsoid(
            self._factor, np.random.default_rng([self._seed, _STREAM, int(index)]))

    def _sample(self, context, discrete_state):
        index = int(round(context.get_time() / self._period))
        velocity = self._state_input.Eval(context)[list(VELOCITY_INDICES)]
        discrete_state.set_value(self._held, velocity + self.noise(index))
