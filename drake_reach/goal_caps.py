"""Checks moved earlier near a goal, and the stall rule.

Eq. 6 says when the next check must come at the latest; Lemma 1 allows any
earlier one. These rules move it earlier where an earlier check is worth more
than it costs (docs/planning.md):

- ``cap_at_goal_arrival``: with only the final goal left, the check is at the
  plan's arrival there, where the loop condition of Algorithm 1 (line 6) can
  succeed; before an intermediate goal, a check falling in the last
  ``goal_lead_time`` before the plan passes it comes ``goal_lead_time`` before.
- ``cap_for_confirmation``: on a third approach to the final goal, the check
  comes while the position set is still narrow enough to confirm the goal.

Both take and return the next check as a number of controller steps after the
plan's start. ``progress`` is the stall rule: no progress for ``stall_time``
aborts the mission.
"""

from __future__ import annotations

import math

import numpy as np


def cap_at_goal_arrival(steps: int, plan, goal_count: int, plan_start: float, dt: float,
                        goal_lead_time: float, spacing: int = 1) -> int:
    """``steps`` moved earlier (never later) near a goal.

    With one goal left (``goal_count == 1``) the check is at the plan's arrival
    there. Before an intermediate goal, a check that would fall in the last
    ``goal_lead_time`` before the plan passes it is made ``goal_lead_time``
    before: a replan that close to a goal it must pass cannot take up the drift
    within the jerk limit, and turns slowly or overshoots. It does not move a
    check to less than ``goal_lead_time / 2`` after the plan's start: the plan
    made at the moved check would again arrive within the lead, and moving checks
    again and again can hold a vehicle short of a corner. Nor does it move a check
    to less than ``spacing`` steps after the plan's start: near the final goal a
    plan's arrival can be a tick away, and a check at every tick that cannot yet
    confirm the goal is a storm of checks (eq. 6 alone may still ask for one).
    """
    arrival = plan.trajectory.goal_times[0]
    next_time = plan_start + steps * dt
    if goal_count == 1:
        target = arrival
    elif (arrival - goal_lead_time < next_time < arrival
          and arrival - goal_lead_time >= plan_start + 0.5 * goal_lead_time):
        target = arrival - goal_lead_time
    else:
        return steps
    capped = max(spacing, math.floor((target - plan_start) / dt + 1e-9) if goal_count > 1
                 else math.ceil((target - plan_start) / dt - 1e-9))
    return min(steps, capped)


def cap_for_confirmation(steps: int, tube, sensor_shape, goal_tolerance: float,
                         spacing: int = 1) -> int:
    """``steps`` capped at the last sample whose position set still has a radius
    below lambda_g less the sensor's: a measurement there is within lambda_g of
    the goal if the plan is (only moves checks earlier; not to less than
    ``spacing`` steps after the plan's start)."""
    sensor = math.sqrt(max(float(np.linalg.eigvalsh(sensor_shape[:2, :2])[-1]), 0.0))
    radii = np.sqrt(np.maximum(np.linalg.eigvalsh(tube.shapes[:, :2, :2])[:, -1], 0.0))
    too_wide = np.flatnonzero(radii >= goal_tolerance - sensor)
    if len(too_wide) == 0:
        return steps
    return min(steps, max(spacing, int(too_wide[0]) - 1))


def progress(mark, time: float, goals, position, stall_time: float,
             progress_distance: float) -> tuple:
    """``(mark, stalled)``: the progress mark (time, goals left, distance to the
    next goal) of the last time the vehicle got closer by ``progress_distance``
    or passed a goal, and whether that was more than ``stall_time`` ago."""
    distance = float(np.linalg.norm(np.asarray(position)[:2] - goals[0]))
    if mark is None or len(goals) < mark[1] or distance < mark[2] - progress_distance:
        return (time, len(goals), distance), False
    return mark, time - mark[0] > stall_time
