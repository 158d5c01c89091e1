"""A mission drawn in Drake's Meshcat: the one scene that the live view
(``meshcat_view.add_meshcat``, while the Simulator runs) and the replay
(``replay``, a recording saved as one HTML page) both draw.

The scene, under one path (``/drake_reach``):

- the quadrotor, built from primitive shapes (a body, two arms, four rotor discs;
  no model package is downloaded), posed from q (position and ZYX Euler angles of
  eq. 2). It is drawn to scale only while the reach set is larger than it: while
  the set is smaller (after each check the set is eps(y, N_x), 1 cm in radius,
  a twentieth of the vehicle's) it shrinks to fit inside the set, down to a dot;
- the position reach set R_p of the tube in force (``flight_frames``) as a
  translucent disc with an outline at flight altitude, just under the vehicle,
  in a colour no other object in the scene uses (``SET_COLOUR``; Meshcat's axes
  triad, which has orange in it, is hidden): it grows along the tube and is reset
  at each check. The vehicle fits inside it, so neither hides the other;
- the obstacles as cylinders of their collision radius (radius + vehicle radius);
  the moving ones where they are at each frame;
- the plan in force p_tau (red, one line per check's plan, shown while in force),
  the flown path (blue), a marker at each check (from the time it was made) and
  each goal's circle of radius lambda_g (green).

``MissionScene.draw(frame, time_in_recording=t)`` poses everything for one
``FlightFrame``; while the Meshcat is recording, the same calls are the
recording's frame at t. Only what changed since the last frame is sent.
"""

from __future__ import annotations

import math

import numpy as np

#: The reach set's colour (r, g, b, alpha): orange, used by nothing else here.
SET_COLOUR = (1.0, 0.55, 0.0, 0.6)
#: Its outline (drawn one pixel wide at any scale, so even a 1 cm set shows).
SET_OUTLINE = (1.0, 0.45, 0.0, 1.0)
PLAN_COLOUR = (0.85, 0.1, 0.1, 1.0)
FLOWN_COLOUR = (0.1, 0.35, 0.9, 1.0)
OBSTACLE_COLOUR = (0.8, 0.15, 0.15, 0.45)
CHECK_COLOUR = (0.05, 0.05, 0.05, 1.0)
GOAL_COLOUR = (0.1, 0.7, 0.1, 1.0)
BODY_COLOUR = (0.2, 0.2, 0.25, 1.0)
ROTOR_COLOUR = (0.1, 0.6, 0.3, 0.8)
FRONT_ROTOR_COLOUR = (0.05, 0.3, 0.15, 0.9)

#: The set's disc is this far below the flight altitude: under the vehicle's
#: body (1.5 cm at full scale) and its tilted arms.
SET_DROP = 0.02
_SET_HALF_THICKNESS = 0.002
#: The vehicle is drawn to fill at most this fraction of the set's minor semi-axis.
VEHICLE_FILL = 0.8
#: The smallest the vehicle is drawn (its scale while the set is 1 cm).
MIN_VEHICLE_SCALE = 0.035
_ROTOR_RADIUS = 0.045
_PREFIX = "/drake_reach"


def _rgba(values):
    from pydrake.geometry import Rgba

    return Rgba(*values)


def _linear(srgb: float) -> float:
    """An sRGB colour channel in linear light (what three.js materials hold)."""
    return srgb / 12.92 if srgb <= 0.04045 else ((srgb + 0.055) / 1.055) ** 2.4


def _unit_circle(segments: int) -> np.ndarray:
    angles = np.linspace(0.0, 2.0 * np.pi, segments + 1)
    return np.column_stack([np.cos(angles), np.sin(angles)])


def set_pose(ellipsoid):
    """(center xy, yaw, semi-axes major-first) of a planar ellipse E(c, Q)."""
    eigenvalues, eigenvectors = np.linalg.eigh(ellipsoid.shape)
    semi_axes = np.sqrt(np.maximum(eigenvalues, 1e-12))
    major = eigenvectors[:, 1]
    yaw = math.atan2(major[1], major[0])
    return np.asarray(ellipsoid.center, dtype=float), yaw, semi_axes[::-1]


def vehicle_scale(position_set, footprint: float) -> float:
    """How large the vehicle is drawn: 1 (to scale) when there is no set or it is
    large, else the scale at which the vehicle's footprint radius is
    ``VEHICLE_FILL`` of the set's minor semi-axis, at least ``MIN_VEHICLE_SCALE``."""
    if position_set is None:
        return 1.0
    minor = float(np.sqrt(max(np.linalg.eigvalsh(position_set.shape)[0], 0.0)))
    return float(min(1.0, max(MIN_VEHICLE_SCALE, VEHICLE_FILL * minor / footprint)))


class MissionScene:
    """The mission's objects in ``meshcat`` (see the module docstring).

    Args:
        meshcat: a ``pydrake.geometry.Meshcat``.
        scenario: the ``Scenario`` flown (obstacles, goals, altitude).
        prefix: the scene path everything is drawn under (deleted first).
    """

    def __init__(self, meshcat, scenario, *, prefix: str = _PREFIX):
        from pydrake.geometry import Cylinder
        from pydrake.math import RigidTransform

        from drake_reach.quadrotor import QuadrotorParameters

        self.meshcat = meshcat
        self.scenario = scenario
        self.prefix = prefix
        self.altitude = float(scenario.mission.altitude)
        meshcat.Delete(prefix)
        # The triad at the origin has an orange axis: the set's colour is kept unique.
        meshcat.SetProperty("/Axes", "visible", False)
        for i, (x, y, radius) in enumerate(scenario.obstacles):
            path = f"{prefix}/obstacles/{i}"
            meshcat.SetObject(path, Cylinder(radius + scenario.vehicle.radius,
                                             2.0 * self.altitude), _rgba(OBSTACLE_COLOUR))
            meshcat.SetTransform(path, RigidTransform([x, y, self.altitude]))
        # Each goal as its circle of radius lambda_g (a line: it hides nothing).
        tolerance = float(scenario.mission.goal_tolerance)
        for j, goal in enumerate(scenario.mission.goals):
            meshcat.SetLine(f"{prefix}/goals/{j}", self._at_altitude(
                goal + tolerance * _unit_circle(48)), 2.0, _rgba(GOAL_COLOUR))
        arm = float(QuadrotorParameters.hummingbird().arm_length)
        self.footprint = arm + _ROTOR_RADIUS
        self._add_quadrotor(f"{prefix}/quadrotor/model", arm)
        self._add_set(f"{prefix}/reach_set/shape")
        self._plans: set[int] = set()
        self._checks: set[int] = set()
        # What the last frame showed (only changes are sent).
        self._shown = {"record": None, "checks": None, "set": None}

    def _add_quadrotor(self, path: str, arm_length: float) -> None:
        """A quadrotor of primitive shapes under ``path`` (body frame = ``path``)."""
        from pydrake.geometry import Box, Cylinder
        from pydrake.math import RigidTransform

        meshcat = self.meshcat
        meshcat.SetObject(f"{path}/body", Box(0.08, 0.08, 0.03), _rgba(BODY_COLOUR))
        meshcat.SetObject(f"{path}/arm_x", Box(2 * arm_length, 0.015, 0.01), _rgba(BODY_COLOUR))
        meshcat.SetObject(f"{path}/arm_y", Box(0.015, 2 * arm_length, 0.01), _rgba(BODY_COLOUR))
        # The rotors sit at the arm tips on the body x and y axes (the "+" layout of
        # eq. 2's mixer); the +x rotor is darker so the heading can be read.
        for name, offset in (("front", (1, 0)), ("left", (0, 1)), ("back", (-1, 0)),
                             ("right", (0, -1))):
            rotor = f"{path}/rotor_{name}"
            colour = FRONT_ROTOR_COLOUR if name == "front" else ROTOR_COLOUR
            meshcat.SetObject(rotor, Cylinder(_ROTOR_RADIUS, 0.006), _rgba(colour))
            meshcat.SetTransform(rotor, RigidTransform(
                [arm_length * offset[0], arm_length * offset[1], 0.012]))

    def _add_set(self, path: str) -> None:
        """A unit disc and its outline under ``path``, scaled per frame to R_p.

        The disc is unlit: black, with ``SET_COLOUR`` as its emitted colour and no
        specular highlight. Lit, the scene's spot light washes a flat disc out to
        pale yellow near the middle of the mission; unlit, it is the same orange
        everywhere, which is what makes its colour its own."""
        from pydrake.geometry import Cylinder

        disc = f"{path}/disc"
        self.meshcat.SetObject(disc, Cylinder(1.0, 2.0 * _SET_HALF_THICKNESS),
                               _rgba((0.0, 0.0, 0.0, SET_COLOUR[3])))
        for channel, value in zip("rgb", SET_COLOUR[:3]):
            # three.js material colours are linear; SET_COLOUR is as displayed (sRGB).
            self.meshcat.SetProperty(f"{disc}/<object>", f"material.emissive.{channel}",
                                     _linear(value))
            self.meshcat.SetProperty(f"{disc}/<object>", f"material.specular.{channel}", 0.0)
        circle = _unit_circle(64)
        self.meshcat.SetLine(f"{path}/outline", np.vstack([
            circle.T, np.full(len(circle), _SET_HALF_THICKNESS + 1e-4)]), 2.0,
            _rgba(SET_OUTLINE))

    def look_at(self, points_xy) -> None:
        """Points the camera at the box around ``points_xy`` from the south-west,
        above it, close enough that the box fills most of a 4:3 view."""
        points = np.asarray(points_xy, dtype=float).reshape(-1, 2)
        low, high = points.min(axis=0), points.max(axis=0)
        middle = 0.5 * (low + high)
        span = max(float(np.max(high - low)), 1.0)
        self.meshcat.SetCameraPose(
            [middle[0] - 0.35 * span, middle[1] - 0.75 * span, self.altitude + 0.8 * span],
            [middle[0], middle[1], self.altitude])

    def add_plan(self, index: int, positions_xy, *, time_in_recording: float = 0.0) -> None:
        """The line of check ``index``'s plan p_tau, shown while it is in force (a
        plan made at a check starts t_r later: until then the old one is shown)."""
        points = np.asarray(positions_xy, dtype=float).reshape(-1, 2)
        points = points[~np.isnan(points).any(axis=1)]
        if len(points) < 2:
            return
        path = f"{self.prefix}/plans/{index}"
        self.meshcat.SetLine(path, self._at_altitude(points), 3.0, _rgba(PLAN_COLOUR))
        self._plans.add(int(index))
        if self._shown["record"] is not None:
            self.meshcat.SetProperty(path, "visible", index == self._shown["record"],
                                     time_in_recording=float(time_in_recording))

    def add_check(self, index: int, position_xy) -> None:
        """The marker of check ``index`` at ``position_xy`` (shown once it is made)."""
        from pydrake.geometry import Sphere
        from pydrake.math import RigidTransform

        path = f"{self.prefix}/checks/{index}"
        # Under the set: the set is reset here, 1 cm in radius, and is drawn over it.
        self.meshcat.SetObject(path, Sphere(0.015), _rgba(CHECK_COLOUR))
        self.meshcat.SetTransform(path, RigidTransform(
            [float(position_xy[0]), float(position_xy[1]), self.altitude - 3 * SET_DROP]))
        self._checks.add(int(index))

    def set_flown_path(self, positions) -> None:
        """The flown path: (N, 2) or (N, 3) positions (at flight altitude if 2-D)."""
        points = np.asarray(positions, dtype=float)
        if len(points) < 2:
            return
        xyz = points.T if points.shape[1] == 3 else self._at_altitude(points)
        self.meshcat.SetLine(f"{self.prefix}/flown", xyz, 3.0, _rgba(FLOWN_COLOUR))

    def _at_altitude(self, points_xy) -> np.ndarray:
        return np.vstack([points_xy.T, np.full(len(points_xy), self.altitude)])

    def draw(self, frame, *, obstacle_positions=None, time_in_recording: float = 0.0) -> None:
        """Poses the scene for one ``FlightFrame``.

        Args:
            frame: the ``FlightFrame`` to show.
            obstacle_positions: {index in ``scenario.obstacles``: (x, y)} of the
                moving obstacles at ``frame.time``.
            time_in_recording: the frame's time in a Meshcat recording (ignored
                when the Meshcat is not recording): ``frame.time``.
        """
        from pydrake.math import RigidTransform, RollPitchYaw

        meshcat, prefix, t = self.meshcat, self.prefix, float(time_in_recording)
        q = frame.state
        meshcat.SetTransform(f"{prefix}/quadrotor",
                             RigidTransform(RollPitchYaw(q[3], q[4], q[5]), q[:3]),
                             time_in_recording=t)
        scale = vehicle_scale(frame.position_set, self.footprint)
        meshcat.SetProperty(f"{prefix}/quadrotor/model", "scale", [scale] * 3,
                            time_in_recording=t)
        for i, position in (obstacle_positions or {}).items():
            meshcat.SetTransform(f"{prefix}/obstacles/{i}",
                                 RigidTransform([position[0], position[1], self.altitude]),
                                 time_in_recording=t)
        self._draw_set(frame.position_set, t)
        if frame.record_index != self._shown["record"]:
            for index in self._plans:
                if self._shown["record"] is None or index in (self._shown["record"],
                                                              frame.record_index):
                    meshcat.SetProperty(f"{prefix}/plans/{index}", "visible",
                                        index == frame.record_index, time_in_recording=t)
            self._shown["record"] = frame.record_index
        if frame.checks_so_far != self._shown["checks"]:
            before = self._shown["checks"]
            # Only the markers that appear or vanish (all of them at the first frame).
            changed = (self._checks if before is None else
                       range(min(before, frame.checks_so_far), max(before, frame.checks_so_far)))
            for index in changed:
                if index in self._checks:
                    meshcat.SetProperty(f"{prefix}/checks/{index}", "visible",
                                        index < frame.checks_so_far, time_in_recording=t)
            self._shown["checks"] = frame.checks_so_far

    def _draw_set(self, position_set, t: float) -> None:
        from pydrake.math import RigidTransform, RotationMatrix

        path = f"{self.prefix}/reach_set"
        visible = position_set is not None
        if visible != self._shown["set"]:
            self.meshcat.SetProperty(path, "visible", visible, time_in_recording=t)
            self._shown["set"] = visible
        if not visible:
            return
        center, yaw, semi_axes = set_pose(position_set)
        self.meshcat.SetTransform(path, RigidTransform(
            RotationMatrix.MakeZRotation(yaw), [center[0], center[1], self.altitude - SET_DROP]),
            time_in_recording=t)
        self.meshcat.SetProperty(f"{path}/shape", "scale",
                                 [float(semi_axes[0]), float(semi_axes[1]), 1.0],
                                 time_in_recording=t)
