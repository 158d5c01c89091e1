"""Moving obstacles (beyond the paper, Sec. VIII's future work): the obstacles'
true motion and its measurement, as Drake systems.

An obstacle of a scenario with ``[[obstacles]] velocity = [v_x, v_y]`` and
``velocity_bound = b`` moves at its nominal velocity v plus a deviation that stays
in the disc of radius b at all times. ``MovingObstacleSource`` outputs the true
positions; ``ObstacleSensor`` measures them as ``EllipsoidalSensor`` measures the
vehicle (position noise in the sensor's E(0, N_x) position block). The scheduler
turns a measurement into the obstacles' reach sets (``scheduling.ObstacleForecast``)
and t_c of eq. 4 is the first step on which the vehicle's set can meet them.
"""

from __future__ import annotations

import numpy as np

from pydrake.systems.framework import BasicVector, LeafSystem

from drake_reach.validation import as_finite_array, as_positive, as_shape_matrix
from drake_reach.wind import _SAMPLE_RADIUS_FACTOR, _as_seed, ellipsoid_factor, \
    uniform_in_ellipsoid

#: The deviation from the nominal velocity switches at a random instant inside
#: every tick with this probability (Lemma 1 must hold for switching within a step).
SWITCH_PROBABILITY = 0.5

# Salt that keeps the obstacle sensor's stream apart from the vehicle sensor's.
_OBSTACLE_SENSOR_STREAM = 14


def _time_key(time: float) -> int:
    return int(np.array(time, dtype=np.float64).view(np.uint64))


class MovingObstacleSource(LeafSystem):
    """The true positions of moving obstacles, velocity within a bound of nominal.

    .. pydrake_system::

        name: MovingObstacleSource
        input_ports:
        - state (only when adversarial)
        output_ports:
        - positions

    ``positions`` (2n) is [x_0, y_0, x_1, y_1, ...]. On each tick [t_k, t_k +
    period] obstacle j moves with velocity ``v_j + w_a`` until a switch instant
    ``t_k + s period`` and ``v_j + w_b`` after it, with ``|w_a|, |w_b| <= b_j``:
    the output is piecewise linear in t and continuous, and ``|p'(t) - v_j| <=
    b_j`` at every instant. Random (default): w_a, w_b uniform in the disc of
    radius b_j, drawn from (seed, k), a switch inside the tick with probability
    ``SWITCH_PROBABILITY`` (s uniform in (0, 1)), else s = 1. Adversarial: both
    are ``b_j`` times the unit vector from the obstacle to the vehicle at t_k
    (read from ``state``), so each obstacle steers toward the vehicle as hard as
    its bound allows. The output depends on the time and discrete state only (the
    vehicle is read at the ticks), so there is no algebraic loop through the plant.

    Args:
        positions: (n, 2) positions at t = 0.
        velocities: (n, 2) nominal velocities, m/s.
        velocity_bounds: (n,) the bounds b_j, m/s.
        period: the tick in s (the controller step, so events coincide).
        seed: integer >= 0.
        adversarial: steer toward the vehicle instead of deviating at random.
    """

    def __init__(self, *, positions, velocities, velocity_bounds, period: float,
                 seed: int, adversarial: bool = False):
        super().__init__()
        self._initial = as_finite_array("positions", positions, shape=(-1, 2))
        count = len(self._initial)
        self._velocities = as_finite_array("velocities", velocities, shape=(count, 2))
        self._bounds = as_finite_array("velocity_bounds", velocity_bounds, shape=(count,))
        if (self._bounds < 0).any():
            raise ValueError(f"velocity_bounds must be >= 0, got {self._bounds}")
        self._period = as_positive("period", period)
        self._seed = _as_seed(seed)
        self._adversarial = bool(adversarial)
        self._count = count
        self._state_input = (self.DeclareVectorInputPort("state", 12)
                             if self._adversarial else None)
        # [positions at t_k (2n), w_a (2n), w_b (2n), s, t_k].
        initial = np.r_[self._initial.reshape(-1), np.zeros(4 * count), 1.0, 0.0]
        self._index = self.DeclareDiscreteState(BasicVector(initial))
        self.DeclareInitializationDiscreteUpdateEvent(self._update)
        # Offset 0, like every periodic event of the mission: ticks at k * period.
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=self._period, offset_sec=0.0, update=self._update)
        self.DeclareVectorOutputPort(
            "positions", 2 * count, self._output,
            prerequisites_of_calc={self.time_ticket(),
                                   self.discrete_state_ticket(self._index)})
        # The motion over the current tick (evaluated in C++): a log of it gives
        # the positions at any instant, the switch inside a tick included.
        self.DeclareStateOutputPort("motion", self._index)

    @property
    def velocity_bounds(self) -> np.ndarray:
        return self._bounds.copy()

    def track(self, motion_times, motion, times) -> tuple[np.ndarray, np.ndarray]:
        """The true positions from a log of the ``motion`` port.

        Args:
            motion_times: (K,) the log's times.
            motion: (K, 6n + 2) its values (each row the motion of the tick it
                names, whatever instant of that tick it was logged at).
            times: (T,) when to evaluate the positions.

        Returns:
            ``(positions, switches)``: (T, n, 2) the positions at ``times`` (each
            from the motion of the latest tick at or before it; before the first
            logged tick, the start positions) and the switch instants inside the
            logged ticks (where the path has a corner).
        """
        motion = np.asarray(motion, dtype=float).reshape(len(motion_times), -1)
        times = np.asarray(times, dtype=float)
        ticks = motion[:, -1]
        order = np.argsort(ticks, kind="stable")
        # One row per tick (the rows of one tick are equal).
        ticks, rows = np.unique(ticks[order], return_index=True)
        rows = motion[order][rows]
        positions = np.broadcast_to(self._initial, (len(times), self._count, 2)).copy()
        if len(rows) == 0:
            return positions, np.zeros(0)
        which = np.searchsorted(ticks, times, side="right") - 1
        known = which >= 0
        # _positions_at for every time at once (the same arithmetic, elementwise).
        n, shape = 2 * self._count, (-1, self._count, 2)
        chosen = rows[which[known]]
        start, first, second = (chosen[:, i * n:(i + 1) * n].reshape(shape)
                                for i in range(3))
        elapsed = np.maximum(times[known] - chosen[:, 3 * n + 1], 0.0)[:, None, None]
        before = np.minimum(elapsed, chosen[:, 3 * n, None, None] * self._period)
        positions[known] = (start + self._velocities * elapsed + first * before
                            + second * (elapsed - before))
        switch = rows[:, 3 * n]
        switches = (ticks + switch * self._period)[switch < 1.0]
        return positions, switches

    def _unpack(self, value):
        n = 2 * self._count
        return (value[:n].reshape(-1, 2), value[n:2 * n].reshape(-1, 2),
                value[2 * n:3 * n].reshape(-1, 2), value[3 * n], value[3 * n + 1])

    def _positions_at(self, value, time: float) -> np.ndarray:
        start, first, second, switch, tick = self._unpack(value)
        elapsed = max(time - tick, 0.0)
        before = min(elapsed, switch * self._period)
        return (start + self._velocities * elapsed + first * before
                + second * (elapsed - before))

    def _output(self, context, output):
        value = context.get_discrete_state(self._index).value()
        output.SetFromVector(self._positions_at(value, context.get_time()).reshape(-1))

    def _update(self, context, discrete_state):
        time = context.get_time()
        value = context.get_discrete_state(self._index).value()
        # Where the last tick's motion has brought the obstacles (t = 0: the start).
        positions = self._positions_at(value, time)
        index = int(round(time / self._period))
        rng = np.random.default_rng([self._seed, index])
        if self._adversarial:
            offsets = self._state_input.Eval(context)[:2] - positions
            lengths = np.linalg.norm(offsets, axis=1)
            units = offsets / np.where(lengths > 0, lengths, 1.0)[:, None]
            first = second = self._bounds[:, None] * units
            switch = 1.0
        else:
            first, second = (self._random_deviation(rng) for _ in range(2))
            switch = rng.uniform() if rng.uniform() < SWITCH_PROBABILITY else 1.0
        discrete_state.set_value(self._index, np.r_[
            positions.reshape(-1), np.ravel(first), np.ravel(second), switch, time])

    def _random_deviation(self, rng) -> np.ndarray:
        angle = rng.uniform(0.0, 2.0 * np.pi, self._count)
        radius = self._bounds * np.sqrt(rng.uniform(size=self._count))
        return radius[:, None] * np.stack([np.cos(angle), np.sin(angle)], axis=1)


class ObstacleSensor(LeafSystem):
    """Measures the obstacles' positions with noise in the sensor's position bound.

    .. pydrake_system::

        name: ObstacleSensor
        input_ports:
        - positions
        output_ports:
        - measurement

    ``measurement`` (2n) is ``positions`` plus, per obstacle, noise uniform in
    E(0, N_p) (N_p the (2, 2) position block of the sensor's N_x), computed on
    demand at the context's time with noise drawn from ``[seed, 14, bits(t)]``
    like ``EllipsoidalSensor``'s (evaluating twice at one time gives one value).

    Args:
        count: n, the number of obstacles.
        shape: N_p (2, 2), or a scalar s for s I.
        seed: integer >= 0.
    """

    def __init__(self, *, count: int, shape, seed: int = 0):
        super().__init__()
        if isinstance(count, bool) or not isinstance(count, (int, np.integer)) or count < 1:
            raise ValueError(f"count must be an integer >= 1, got {count!r}")
        self._count = int(count)
        self._shape = as_shape_matrix("shape", shape, 2)
        self._seed = _as_seed(seed)
        self._factor = ellipsoid_factor(self._shape) * _SAMPLE_RADIUS_FACTOR
        self._input = self.DeclareVectorInputPort("positions", 2 * self._count)
        self.DeclareVectorOutputPort(
            "measurement", 2 * self._count, self._calc,
            prerequisites_of_calc={self.time_ticket(), self._input.ticket()})

    def position_error(self) -> float:
        """The radius of the smallest ball around 0 holding every noise sample."""
        return float(np.sqrt(max(np.linalg.eigvalsh(self._shape)[-1], 0.0)))

    def noise(self, time: float) -> np.ndarray:
        """(n, 2) the noise ``measurement`` adds at ``time``."""
        rng = np.random.default_rng([self._seed, _OBSTACLE_SENSOR_STREAM, _time_key(time)])
        return uniform_in_ellipsoid(self._factor, rng, self._count).reshape(self._count, 2)

    def _calc(self, context, output):
        true = self._input.Eval(context).reshape(-1, 2)
        output.SetFromVector((true + self.noise(context.get_time())).reshape(-1))
