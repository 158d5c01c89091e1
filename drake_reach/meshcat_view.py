"""A live 3-D view of the mission while the Simulator runs, in Drake's Meshcat.

``add_meshcat(builder, parts, meshcat)`` adds a ``MissionMeshcatView`` to the
builder of ``add_mission`` and wires it to the plant's state, the scheduler's
check records and (with moving obstacles) their true positions. As the Simulator
runs it draws the scene of ``meshcat_scene.MissionScene`` (the one the replay
records): the vehicle, the obstacles, the plan in force, the flown path, the
checks and the reach set of the tube in force. ``Simulator.set_target_realtime_rate``
paces the flight as usual; the view only draws.

It cannot change the flight. It publishes on the controller grid (period dt,
offset 0: the instants the player already latches its input, so the integrator
gets no new step boundary), reads only input ports, and has no state. (The
flown path it draws is kept in the view, outside the Context, as Meshcat's scene
is.) With ``meshcat.StartRecording()`` before the simulation, its frames are
also the recording's, at their flight times.

Offline: Meshcat serves the page on localhost (``Meshcat(MeshcatParams(host=
"localhost"))`` or pydrake's ``StartMeshcat()``); open ``meshcat.web_url()``.
"""

from __future__ import annotations

import numpy as np

from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem

from drake_reach.flight_frames import frame_at
from drake_reach.meshcat_scene import MissionScene

#: The flown path is redrawn every this many publishes (Meshcat resends the
#: whole line each time): 10 Hz at dt = 1/40 s.
TRAIL_EVERY = 4


class MissionMeshcatView(LeafSystem):
    """Draws a flying mission in Meshcat (``meshcat_scene.MissionScene``).

    .. pydrake_system::

        name: MissionMeshcatView
        input_ports:
        - state
        - records
        - obstacle_positions (only with moving obstacles)

    ``state`` is the plant's q (12, eq. 2), ``records`` the scheduler's check
    records (its ``records`` port), ``obstacle_positions`` the moving obstacles' true
    positions [x_0, y_0, x_1, y_1, ...] in the order of ``scenario.moving``.
    At every publish (periodic at ``period`` from t = 0, and forced) it draws the
    frame at the context's time (``flight_frames.frame_at``); a publish at a time
    earlier than the last one starts a new flight (the scene is redrawn).

    Args:
        meshcat: a ``pydrake.geometry.Meshcat``.
        scenario: the ``Scenario`` flown.
        period: the publish period: the controller step dt.
        prefix: the Meshcat path the scene is drawn under.
    """

    def __init__(self, *, meshcat, scenario, period: float, prefix: str = "/drake_reach"):
        super().__init__()
        self._meshcat = meshcat
        self._scenario = scenario
        self._prefix = prefix
        self._state = self.DeclareVectorInputPort("state", 12)
        self._records = self.DeclareAbstractInputPort("records", AbstractValue.Make(()))
        self._moving = np.flatnonzero(scenario.moving) if scenario.has_moving_obstacles else []
        self._obstacles = None
        if len(self._moving):
            self._obstacles = self.DeclareVectorInputPort("obstacle_positions",
                                                          2 * len(self._moving))
        self.DeclarePeriodicPublishEvent(period, 0.0, self._publish)
        self.DeclareForcedPublishEvent(self._publish)
        self._scene = None
        self._last_time = None
        self._trail: list = []
        self._drawn_records = 0

    def _start(self):
        self._scene = MissionScene(self._meshcat, self._scenario, prefix=self._prefix)
        mission = self._scenario.mission
        self._scene.look_at(np.vstack([mission.start, mission.goals]))
        self._trail = []
        self._drawn_records = 0

    def _publish(self, context):
        time = context.get_time()
        if self._scene is None or self._last_time is None or time < self._last_time:
            self._start()
        self._last_time = time
        state = self._state.Eval(context)
        records = self._records.Eval(context)
        # A recording's frame k holds [k, k+1) / fps: a hair past the tick keeps a
        # tick time that is a ulp short of k / fps in frame k.
        when = time + 1e-9
        for index in range(self._drawn_records, len(records)):
            record = records[index]
            if record.plan is not None:
                self._scene.add_plan(index, record.plan.planned_positions,
                                     time_in_recording=when)
            self._scene.add_check(index, record.measurement[:2])
        self._drawn_records = len(records)
        self._trail.append(np.array(state[:3]))
        if len(self._trail) % TRAIL_EVERY == 1 or len(self._trail) == 2:
            self._scene.set_flown_path(np.array(self._trail))
        obstacles = {}
        if self._obstacles is not None:
            positions = self._obstacles.Eval(context).reshape(-1, 2)
            obstacles = {int(i): positions[j] for j, i in enumerate(self._moving)}
        if records:
            self._scene.draw(frame_at(records, time, state), obstacle_positions=obstacles,
                             time_in_recording=when)


def add_meshcat(builder, parts, meshcat, *, prefix: str = "/drake_reach") -> MissionMeshcatView:
    """Adds a live Meshcat view of the mission ``parts`` (from ``add_mission``) to
    ``builder`` before ``builder.Build()`` (Drake's ``AddToBuilder`` convention).

    Args:
        builder: the ``DiagramBuilder`` the mission was added to.
        parts: its ``MissionParts``.
        meshcat: a ``pydrake.geometry.Meshcat`` (``StartMeshcat()``, or
            ``Meshcat(MeshcatParams(host="localhost"))``).
        prefix: the Meshcat path to draw under.

    Returns:
        The ``MissionMeshcatView`` (named ``meshcat_view``).
    """
    view = builder.AddNamedSystem("meshcat_view", MissionMeshcatView(
        meshcat=meshcat, scenario=parts.scenario, period=parts.player.dt, prefix=prefix))
    builder.Connect(parts.quadrotor.GetOutputPort("state"), view.GetInputPort("state"))
    builder.Connect(parts.scheduler.GetOutputPort("records"), view.GetInputPort("records"))
    if view.HasInputPort("obstacle_positions"):
        builder.Connect(parts.obstacle_source.GetOutputPort("positions"),
                        view.GetInputPort("obstacle_positions"))
    return view


def simulate_with_meshcat(scenario, mode: str, seed: int, meshcat, *,
                          realtime_rate: float = 1.0, vehicle: str = "quadrotor"):
    """``drake_reach.mission.simulate`` with ``add_meshcat``: flies the mission at
    ``realtime_rate`` (``Simulator.set_target_realtime_rate``; 0 for as fast as
    possible) while ``meshcat`` shows it, and returns the ``MissionResult``
    (``vehicle``: as for ``add_mission``)."""
    import time as wall_clock

    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder

    from drake_reach import mission
    from drake_reach.validation import as_finite_array

    rate = float(as_finite_array("realtime_rate", realtime_rate, shape=()))
    if rate < 0:
        raise ValueError(f"realtime_rate must be >= 0, got {realtime_rate!r}")
    builder = DiagramBuilder()
    parts = mission.add_mission(builder, scenario, mode, seed=seed, vehicle=vehicle)
    add_meshcat(builder, parts, meshcat)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    mission.configure_simulator(simulator, parts)
    simulator.set_target_realtime_rate(rate)
    started = wall_clock.perf_counter()
    simulator.Initialize()
    simulator.AdvanceTo(parts.time_limit(simulator.get_context()))
    wall_time = wall_clock.perf_counter() - started
    return mission.evaluate_mission(parts, simulator.get_context(), wall_time=wall_time)
