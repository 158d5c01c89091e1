# %% [markdown]
# # Self-triggered control of a quadrotor, step by step
#
# This tutorial runs top to bottom as a plain script (`python diagrams/tutorial.py`,
# about half a minute) and as a notebook (`docs/tutorial.ipynb`, the same cells; README,
# "Learn it", says how to open it). Each step is a few lines of code and one
# picture. The pictures go to `diagrams/output/tutorial/`, or to the folder
# `$DRAKE_REACH_TUTORIAL_FIGURES` names; only `--refresh-docs` writes them to
# `docs/tutorial/`, as `python diagrams/render_tutorial.py` does when it writes
# [docs/tutorial.md](../docs/tutorial.md), this file rendered.
#
# It follows the paper this project implements:
# E. Yel, T. X. Lin and N. Bezzo, *Reachability-based Self-triggered Scheduling and
# Replanning of UAV Operations*, 2017 NASA/ESA Conference on Adaptive Hardware and
# Systems (AHS), Pasadena, CA, pp. 221-228
# ([IEEE Xplore 8046382](https://ieeexplore.ieee.org/document/8046382)).
# Equation and figure numbers below are the paper's.
#
# You need linear algebra (matrices, eigenvalues, ellipsoids x^T Q^-1 x <= 1) and
# basic control (a double integrator, a PD loop). The question to be able to answer
# at the end: **why does the paper's square need only about 10 state checks, when
# checking at 40 Hz makes 627?**

# %%
import os
import pathlib
import sys

import numpy as np

os.environ.setdefault("MPLBACKEND", "Agg")
import matplotlib.pyplot as plt  # noqa: E402

from drake_reach import (Ellipsoid, SelfTriggeredPolicy, build_mission_diagram,  # noqa: E402
                         evaluate_flight, load_scenario, next_check, reach_tube,
                         render_diagram, simulate)
from drake_reach import plotting  # noqa: E402
from drake_reach.attitude_lag import lagged_discretization  # noqa: E402
from drake_reach.cascade_flight import fly_commands  # noqa: E402
from drake_reach.settings import (actuator_noise_shape, input_budget, lag_model,  # noqa: E402
                                  planning_model)

# Where the pictures go: diagrams/output/tutorial/, or $DRAKE_REACH_TUTORIAL_FIGURES,
# or docs/tutorial/ with --refresh-docs (render_tutorial.py refreshes docs/ so).
ROOT = pathlib.Path(__file__).resolve().parents[1]
FIGURES = pathlib.Path(os.environ.get("DRAKE_REACH_TUTORIAL_FIGURES") or (
    ROOT / "docs" / "tutorial" if "--refresh-docs" in sys.argv
    else ROOT / "diagrams" / "output" / "tutorial"))
FIGURES.mkdir(parents=True, exist_ok=True)
SAVED = []  # the figures written, in order (the renderer shows them under their cell)


def save(figure, name):
    figure.tight_layout()
    figure.savefig(FIGURES / name, dpi=100)
    plt.close(figure)
    SAVED.append(name)


square = load_scenario("square")
dt = square.dt                                   # 1/40 s: the controller step
print(square.description)

# %% [markdown]
# ## 1. The problem: when should a robot look?
#
# A quadrotor flies a plan p_tau(t) past obstacles. Wind, sensor noise and
# actuator error push it off the plan, so it must measure its state now and then
# and replan. Three ways to decide *when*:
#
# - **Periodic** (time-triggered): measure every 1/40 s, whatever happens. Simple,
#   and what a textbook closed loop does, but most of those measurements change
#   nothing.
# - **Event-triggered**: monitor a signal *continuously* (here the tracking error
#   |y - p_tau|, y the measured position) and act when it crosses a threshold.
#   Acting is rare, but the sensor and the monitor never rest.
# - **Self-triggered**: at each check, *predict* the first time anything could go
#   wrong and sleep until then; nothing is sensed in between. The prediction here
#   is a reach tube: a sequence of ellipsoids guaranteed to contain the state.
#
# The paper's scheduler is self-triggered. First the square flown by the mission
# Diagram (step 6) with periodic checks (the closed-loop baseline) and
# self-triggered:

# %%
periodic = simulate(square, "periodic", seed=0)
flight = simulate(square, "safety-liveness", seed=0)
print(f"periodic: {periodic.checks} checks in {periodic.mission_time:.1f} s; "
      f"self-triggered: {flight.checks} checks in {flight.mission_time:.1f} s")

# %% [markdown]
# The mission Diagram has no event-triggered mode, so the event-triggered flight
# below is flown by a loop of our own: a plain-numpy model of the same vehicle
# (eq. 3's double integrator behind the attitude loop's lag of step 2, in the
# scenario's wind, with its actuator and sensor noise), whose replans are made by
# the same scheduling core the Diagram runs, `SelfTriggeredPolicy`. Its
# `policy.check(t, y)` takes a measurement y = [x, y, v_x, v_y], replans from it
# and returns a `step`: what to fly (`step.command(t)`) and when the policy would
# like the next measurement (`step.measure_at`). `fly_plain` calls it whenever a
# rule says so; step 8 takes this loop apart. The event-triggered rule: replan
# when the measured position is more than 4 cm off the plan, or when the plan
# runs out. Between events the vehicle flies the plan's own inputs (`planned`),
# not what the policy asks for (`asked`, `step.command(t)`), which after the
# check the policy scheduled need not be the plan.

# %%
model = planning_model(square)                                 # eq. 3 (step 3)
Ad, Bd = lagged_discretization(model, dt, lag_model(square))   # state [p, v, a, a']
Gd = model.discretize(dt)[2]                                   # how the wind enters
actuator = Ellipsoid(np.zeros(2), actuator_noise_shape(square))
sensor = Ellipsoid(np.zeros(4), square.uncertainty.sensor)


def asked(step, t):
    """What the policy asks the vehicle to fly at ``t`` (README's loop)."""
    return step.command(t)


def planned(step, t):
    """The plan's own input held at ``t``, zero once it has run out (with no plan,
    an aborted mission coming to its end, what the policy asks)."""
    if step.plan is None:
        return step.command(t)
    k = int(np.floor((t - step.plan.start_time) / dt + 1e-9))
    return step.plan.inputs[k] if k < len(step.plan.inputs) else np.zeros(2)


def fly_plain(policy, check_now, command=asked, seed=0, until=60.0):
    """Flies ``command(step, t)`` on the plain vehicle, with a check whenever
    ``check_now(step, t, y)``; returns (times, states [x, y, v_x, v_y], measured
    states, check times, last step)."""
    rng = np.random.default_rng(seed)
    z = np.zeros(8)
    z[:2] = square.mission.start                       # hovering at the start
    y = z[:4] + sensor.sample(1, rng)[0]
    step = policy.start(y)
    times, states, measured, checks = [0.0], [z[:4].copy()], [y], [0.0]
    for k in range(1, int(until / dt)):
        z = Ad @ z + Bd @ (command(step, (k - 1) * dt) + actuator.sample(1, rng)[0])
        z[:4] += Gd @ square.uncertainty.wind
        y = z[:4] + sensor.sample(1, rng)[0]           # what a sensor would read now
        times.append(k * dt), states.append(z[:4].copy()), measured.append(y)
        if check_now(step, k * dt, y):
            step = policy.check(k * dt, y)
            checks.append(k * dt)
            if step.done:
                break
    return np.array(times), np.array(states), np.array(measured), np.array(checks), step


def off_plan(step, t, y):
    """|y_p - p_tau(t)| for the plan in force, inf once it has run out (with no
    plan, once the policy asks for its last check)."""
    if step.plan is None:
        return np.inf if t >= step.measure_at - dt / 2 else 0.0
    k = int(round((t - step.plan.start_time) / dt))
    return np.linalg.norm(y[:2] - step.plan.planned_positions[k]) if k <= len(
        step.plan.inputs) else np.inf


THRESHOLD = 0.04                                         # m
error_trace = []
event = fly_plain(SelfTriggeredPolicy(square, "safety-liveness"),
                  lambda step, t, y: error_trace.append(off_plan(step, t, y))
                  or error_trace[-1] > THRESHOLD, command=planned)
event_times, _, _, event_checks, event_step = event
print(f"event-triggered: {len(event_checks)} plans in {event_times[-1]:.1f} s "
      f"({event_step.outcome}), {len(event_times)} sensor readings")


def drift(result):
    """|p - p_tau| of a Drake flight at its logged instants, cm."""
    return 100 * np.linalg.norm(result.states[:, :2] - result.planned_positions, axis=1)


figure, rows = plt.subplots(3, 1, figsize=(10, 6.4), sharex=True)
rows[0].vlines(periodic.check_times, 0, 6, color="0.75", linewidth=0.4)
rows[0].plot(periodic.times, drift(periodic), color="tab:blue")
rows[0].set_title(f"periodic at 40 Hz: {periodic.checks} checks (grey), each one acts")
rows[1].plot(event_times[1:], 100 * np.minimum(error_trace, 1.0), color="tab:blue")
rows[1].axhline(100 * THRESHOLD, color="black", linestyle=":", label="threshold")
rows[1].vlines(event_checks, 0, 6, color="tab:red", linewidth=1.5,
               label=f"plans made ({len(event_checks)})")
rows[1].set_title(f"event-triggered (plain model, step 8): |y - p_tau| sensed at all "
                  f"{len(event_times)} ticks, a replan when it crosses {100 * THRESHOLD:g} cm")
rows[1].legend(fontsize=8, loc="upper right")
rows[2].plot(flight.times, drift(flight), color="tab:blue")
rows[2].vlines(flight.check_times, 0, 6, color="tab:purple", linewidth=1.5)
rows[2].set_title(f"self-triggered (the paper): {flight.checks} checks (purple), "
                  "nothing sensed between them")
rows[2].set_xlabel("time (s)")
for row in rows:
    row.set_ylabel("cm")
    row.set_ylim(0, 6)
save(figure, "01_three_schedules.png")

# %% [markdown]
# The blue lines are the distance from the plan (the Diagram's flights: true
# position; the event-triggered loop: the measured one, with its 1 cm noise). The
# periodic loop acts on every one of its 627 measurements and stays within 3.0 cm.
# The event-triggered loop makes only 13 plans, but it needed all of its 955
# sensor readings to know when. The self-triggered flight checks 10 times and
# reads its sensor only then: each check's reach tube told it when the next one
# must come. It drifts further (5.6 cm) because what it promises is lambda_d =
# 25 cm, by prediction, not 4 cm by watching. The rest of this tutorial is about
# that prediction.
#
# ## 2. The vehicle: eq. 2 behind a PID cascade (Fig. 2), as one Drake Diagram
#
# The plant is the 12-state rigid-body quadrotor of eq. 2 (position, ZYX Euler
# angles, velocity, body rates; four rotor thrusts as input). The cascade of Fig. 2
# turns a commanded horizontal acceleration u into a tilt, the tilt into rotor
# speeds; altitude and yaw are held. `drake_reach.cascade_flight.fly_commands`
# wires plant, cascade and a zero-order hold of the commands into one `Diagram`
# and simulates it. The step response: 0.3 m/s^2 east for one second, then -0.3
# for one second (so it ends at rest), then nothing.
#
# The vehicle cannot deliver a step: it has to tilt first, so the delivered
# acceleration a lags the command u. The roll and pitch loops are critically
# damped at omega_n = 20 rad/s (`settings.lag_model` below), so to the linear
# order the vehicle delivers the command filtered by omega_n^2 / (s + omega_n)^2.
# That filter is a known function of the commands: below, the lag e = u - a
# measured on the nonlinear vehicle (middle panel) is overlaid with the lag
# e_hat that the filter predicts from the same commands, computed exactly (ZOH)
# by `attitude_lag.lagged_discretization` on a grid of dt / 10: the same model
# that step 1's plain vehicle flies.

# %%
lag = lag_model(square)
print("the attitude loop's lag:", lag)
commands = np.zeros((160, 2))
commands[40:80, 0], commands[80:120, 0] = 0.3, -0.3
fine = 10                                        # log (and predict) every dt / 10
step_response = fly_commands(commands, dt, log_period=dt / fine)
measured_lag = -step_response.acceleration_errors()[:, 0]      # e = u - a
# The prediction: the lag filter in front of a double integrator, state [p, v, a, a'].
A_fine, B_fine = lagged_discretization(planning_model(square.replace(
    uncertainty={"drag": [0.0, 0.0]})), dt / fine, lag)
z, delivered = np.zeros(8), [0.0]
for command in np.repeat(commands, fine, axis=0):
    z = A_fine @ z + B_fine @ command
    delivered.append(z[4])
samples = np.rint(step_response.times / (dt / fine)).astype(int)  # log times on that grid
predicted_lag = step_response.commands[:, 0] - np.asarray(delivered)[samples]

figure, (left, middle, right) = plt.subplots(1, 3, figsize=(13, 3.4))
left.plot(step_response.times, step_response.commands[:, 0], label="commanded u_x")
left.plot(step_response.times, step_response.accelerations()[:, 0],
          label="delivered a_x (eq. 2 + cascade)")
left.set_xlabel("time (s)"); left.set_ylabel("m/s^2"); left.legend(fontsize=8)
middle.plot(step_response.times, measured_lag, label="lag e = u_x - a_x, measured")
middle.plot(step_response.times, predicted_lag, "k--", linewidth=0.8,
            label="e_hat, predicted")
middle.set_xlabel("time (s)"); middle.set_ylabel("m/s^2"); middle.legend(fontsize=8)
right.plot(step_response.times, step_response.states[:, 0], label="x (m)")
right.plot(step_response.times, np.degrees(step_response.states[:, 4]),
           label="pitch theta (deg)")
right.set_xlabel("time (s)"); right.legend(fontsize=8)
save(figure, "02_step_response.png")
print(f"after each of the 3 command steps the lag is more than 0.03 m/s^2 for about "
      f"{np.sum(np.abs(measured_lag) > 0.03) * dt / fine / 3:.2f} s; its peak is "
      f"{np.abs(measured_lag).max():.2f} m/s^2")
print(f"the prediction e_hat misses the measured lag by at most "
      f"{np.abs(measured_lag - predicted_lag).max():.1e} m/s^2")

# %% [markdown]
# The delivered acceleration follows the command within about 0.2 s, and how it
# lags is no mystery: the dashed prediction lies on the measured lag, to within
# the tiny error printed above. So, for planning, the vehicle is a **double
# integrator behind a known filter**: p'' = u - e_hat(u), with e_hat computed
# from the commands. The planner uses it twice: its commands
# compensate the lag, and the reach tube's centers follow the lagging vehicle
# (step 4). What is left, the actuator noise and what the linear prediction may
# miss, is one bounded input error eta_u. (The project first treated the whole
# lag as part of eta_u; the appendix shows what that cost.)
#
# ## 3. The planning model (eq. 3) and its uncertainty
#
# x = [x, y, v_x, v_y], x' = A x + B (u - e_hat + eta_u) + G d, y = C x + eta_x,
# with three uncertainties, each bounded by an ellipsoid E(0, Q) = {z : z^T Q^-1 z <= 1}:
#
# - sensor noise eta_x in E(0, N_x): the measured state is off by up to 1 cm and
#   1 cm/s;
# - input noise eta_u in E(0, U): the scenario declares U as a ball of radius 0.15
#   m/s^2, of which the simulation injects 0.03 as actuator noise
#   (`settings.input_budget`); 0.12 is kept for the lag should it be bounded
#   instead of predicted (the appendix). Each plan's tube uses its own, smaller
#   U: the injected noise plus a margin for the lag prediction (step 4);
# - wind d in a ball around zero that contains the mean wind (0.01, 0.01) m/s: the
#   vehicle does not know the wind, only its bound. G = [I; k I] says how it acts:
#   the air moves the vehicle along (drift), and drag k = 0.1/s pulls on it.
#
# (The paper prints B = [I; I]; a double integrator has B = [0; I], used here. See
# docs/design.md.)

# %%
print("A =\n", model.A, "\nB =\n", model.B, "\nG =\n", model.G)
u = square.uncertainty
lag_allowance, noise_radius = input_budget(square)
print(f"N_x: {100 * np.sqrt(u.sensor[0, 0]):.0f} cm, {100 * np.sqrt(u.sensor[2, 2]):.0f} "
      f"cm/s; U's radius {np.sqrt(u.input[0, 0]):.2f} m/s^2 = {noise_radius:.2f} "
      f"injected actuator noise + {lag_allowance:.2f} kept for a bounded lag")
shapes = {"sensor eta_x (position part of N_x), m": u.sensor[:2, :2],
          "input eta_u (the scenario's U), m/s^2": u.input,
          "wind d (the tube's bound), m/s": square.wind_bound_shape()}
rng = np.random.default_rng(0)
figure, axes = plt.subplots(1, 3, figsize=(11, 3.6))
for axis, (name, shape) in zip(axes, shapes.items()):
    ellipse = Ellipsoid(np.zeros(2), shape)
    points = plotting.ellipse_points(ellipse.center, ellipse.shape)
    inside = ellipse.sample(300, rng)
    axis.fill(points[:, 0], points[:, 1], alpha=0.3)
    axis.plot(inside[:, 0], inside[:, 1], ".", markersize=2)
    axis.set_title(f"{name}\nradius {ellipse.semi_axes()[0]:.3g}", fontsize=9)
    axis.set_aspect("equal")
noise_points = plotting.ellipse_points(np.zeros(2), actuator_noise_shape(square))
axes[1].plot(noise_points[:, 0], noise_points[:, 1], "k--", linewidth=0.8,
             label=f"injected noise ({noise_radius:.2f})")
axes[1].legend(fontsize=8)
axes[2].plot(*u.wind, "rx", label="the actual mean wind")
axes[2].legend(fontsize=8)
save(figure, "03_uncertainty.png")

# %% [markdown]
# ## 4. One reach tube (Fig. 3)
#
# At a check the vehicle measures y, plans a trajectory p_tau to its goals, and
# computes the open-loop accelerations u_0, ..., u_{N-1} that fly it (an "online
# simulation" of a PD tracker on the lagged model, Sec. IV-B). The vehicle will
# play them blind. Where can it be at t_k? Starting from the measured set
# E(y, N_x) and pushing it through the model with every possible eta_u and d
# gives the reach sets
#
#     X_{k+1}  (outer bound of)  A_d X_k A_d^T  (+)  [noise accumulated over one step]
#
# ((+) is the Minkowski sum; `reach_tube` bounds it with an ellipsoid, in closed
# form). The centers follow the nominal state plus the predicted lag; the shapes
# grow with N_x, U and the wind bound only. Each set is an ellipsoid in 4-D; we
# draw its projections on position (R_p) and on velocity (R_v).
#
# This is the mission's first check, made by the scheduling core itself
# (`policy.start(y0)`; the Drake scheduler calls the same). Its record holds the
# plan, the U its tube used, the predicted lag and the tube; building the tube
# again with `reach_tube` from those gives the same sets.

# %%
policy = SelfTriggeredPolicy(square, "safety-liveness")
y0 = np.array([*square.mission.start, 0.0, 0.0])      # hovering at the start
first = policy.start(y0)
record, plan, tube = first.record, first.plan, first.tube
radius = float(np.sqrt(np.linalg.eigvalsh(record.input_shape)[-1]))
print(f"this plan's U: a ball of radius {radius:.3f} m/s^2 ({noise_radius:.2f} noise + "
      f"a margin for the lag prediction); the prediction moves the centers by up to "
      f"{100 * np.abs(record.predicted_lag.offsets[:, :2]).max():.1f} cm")
wind_bound = policy.settings.tube.wind_bound
rebuilt = reach_tube(policy.settings.tube.model, record.initial_set, plan.inputs, dt,
                     record.input_shape, disturbance=wind_bound, lag=record.predicted_lag)
print(f"{tube}; rebuilt with reach_tube: centers within "
      f"{np.abs(rebuilt.centers - tube.centers).max():.0e} m, shapes within "
      f"{np.abs(rebuilt.shapes - tube.shapes).max():.0e}")
print("radius of R_p at 1, 2, 3 s:",
      [round(float(tube.position(k).semi_axes()[0]), 3) for k in (40, 80, 120)], "m")

figure, (positions, velocities) = plt.subplots(1, 2, figsize=(12, 5))
colors = plt.cm.viridis(np.linspace(0, 1, len(tube)))   # by time since the check
for k in range(0, len(tube), 10):
    for axis, part in ((positions, tube.position(k)), (velocities, tube.velocity(k))):
        points = plotting.ellipse_points(part.center, part.shape)
        axis.plot(points[:, 0], points[:, 1], color=colors[k], linewidth=0.9)
positions.plot(*plan.planned_positions.T, "r-", label="plan p_tau")
plotting.draw_obstacles(positions, square)
positions.set(aspect="equal", xlabel="x (m)", ylabel="y (m)",
              title="position sets R_p every 0.25 s")
positions.legend(fontsize=9, loc="lower right")
velocities.plot(*plan.planned_velocities.T, "r-", label="planned velocity")
velocities.set(aspect="equal", xlabel="v_x (m/s)", ylabel="v_y (m/s)",
               title="velocity sets R_v every 0.25 s")
velocities.legend(fontsize=9, loc="lower right")
bar = figure.colorbar(plt.cm.ScalarMappable(cmap="viridis", norm=plt.Normalize(
    0, tube.times[-1])), ax=velocities)
bar.set_label("time since the check (s)")
save(figure, "04_reach_tube.png")

# %% [markdown]
# The sets start at 1 cm and grow fast: the input error alone gives about
# (1/2) eta_u t^2 metres, so with eta_u = 0.055 m/s^2 the vehicle could be
# 0.328 m from where it thinks it is after 3 s. Flying blind for the whole horizon
# T = 5 s is not safe; the question is how long it is.
#
# ## 5. One decision: t_c, t_d and eq. 6
#
# The scheduler walks along the tube and finds
#
# - **t_c** (eq. 4): the first sample whose position set may touch an obstacle
#   (obstacle radius + vehicle radius);
# - **t_d** (eq. 5): the first sample whose position set may reach farther than
#   lambda_d = 25 cm from the plan (the "liveness" corridor);
#
# and schedules the next check at t_{s+1} = min(t_c, t_d), or at the horizon T if
# neither happens (eq. 6). Lemma 1: until t_{s+1} the vehicle is provably inside
# the corridor and clear of the obstacles (this project also covers the instants
# between samples). `next_check` is that walk; the first check's own decision is
# in `first.decision`. (Decision times are absolute; this check is at t = 0, so
# they are also the times since the check.)

# %%
decision = next_check(tube, plan.planned_positions, square.obstacles,
                      deviation_bound=square.schedule.deviation,
                      vehicle_radius=square.vehicle.radius,
                      plan_acceleration_bound=plan.plan_acceleration_bound)
print(f"t_c = {decision.collision_time:.3f} s, t_d = {decision.deviation_time:.3f} s, "
      f"t_(s+1) = {decision.next_time:.3f} s ({decision.reason}); the policy's own: "
      f"t_d = {first.decision.deviation_time:.3f} s")
farthest = np.array([tube.position(k).max_distance(plan.planned_positions[k])
                     for k in range(len(tube))])
clearance = np.array([min(tube.position(k).distance(o[:2]) - o[2] - square.vehicle.radius
                          for o in square.obstacles) for k in range(len(tube))])
# A back-of-the-envelope bound: r(t) = r_0 + (v_0 + |d|) t + (eta_u + k |d|) t^2 / 2.
r0, v0 = np.sqrt(u.sensor[0, 0]), np.sqrt(u.sensor[2, 2])
wind_radius = wind_bound.semi_axes()[0]
estimate = (r0 + (v0 + wind_radius) * tube.times
            + 0.5 * (radius + u.drag[0] * wind_radius) * tube.times**2)
blind = float(tube.times[np.argmax(estimate > square.schedule.deviation)])
print(f"by hand: r(t) = lambda_d at t = {blind:.2f} s")
print(f"one check buys about {decision.deviation_time:.1f} s: {flight.mission_time:.1f} s "
      f"of mission / {decision.deviation_time:.1f} s = "
      f"{flight.mission_time / decision.deviation_time:.1f}, plus the first check and "
      f"the goal checks; step 1 flew {flight.checks}")
wider = next_check(tube, plan.planned_positions, square.obstacles, deviation_bound=0.5,
                   vehicle_radius=square.vehicle.radius,
                   plan_acceleration_bound=plan.plan_acceleration_bound)
print(f"with lambda_d = 0.5 m: t_d = {wider.deviation_time:.3f} s, "
      f"{wider.deviation_time / decision.deviation_time:.2f} times as long "
      f"(sqrt(2) = 1.41); t_c stays {wider.collision_time:.3f} s")

figure, (left, right) = plt.subplots(1, 2, figsize=(12, 4.6))
k_d = int(round(decision.deviation_time / dt))
k_c = int(round(decision.collision_time / dt))
left.add_patch(plotting.band_patch([plan.planned_positions[: k_d + 1]],
                                   square.schedule.deviation, label="lambda_d corridor"))
plotting.draw_tube_positions(left, tube, every=8, until=decision.next_time, alpha=0.25,
                             label="R_p up to t_(s+1)")
for k, color in ((k_d, "tab:purple"), (k_c, "tab:red")):
    points = plotting.ellipse_points(tube.position(k).center, tube.position(k).shape)
    left.plot(points[:, 0], points[:, 1], color=color, label=f"R_p at {tube.times[k]:.2f} s")
left.plot(*plan.planned_positions.T, "r-", linewidth=0.8, label="plan")
plotting.draw_obstacles(left, square)
left.set(aspect="equal", xlabel="x (m)", ylabel="y (m)", title="the sets at t_d and t_c")
left.legend(fontsize=8, loc="upper left")
right.plot(tube.times, farthest, color="tab:purple", label="farthest point of R_p from plan")
right.plot(tube.times, estimate, ":", color="tab:purple", label="r(t) by hand")
right.axhline(square.schedule.deviation, color="tab:purple", linestyle="--",
              label="lambda_d")
right.plot(tube.times, clearance, color="tab:red", label="clearance of R_p to obstacles")
right.axhline(0.0, color="tab:red", linestyle="--")
for time, color, text in ((decision.deviation_time, "tab:purple", " t_d = t_(s+1)"),
                          (decision.collision_time, "tab:red", " t_c")):
    right.axvline(time, color=color, linewidth=0.8)
    right.text(time, -0.25, text, color=color, fontsize=9)
right.set_ylim(-0.3, 1.4)
right.set(xlabel="time since the check (s)", ylabel="m")
right.legend(fontsize=8, loc="upper left")
save(figure, "05_decision.png")

# %% [markdown]
# **This is the answer to the question.** The deviation from the plan that cannot
# be ruled out grows like r(t) = r_0 + (v_0 + |d|) t + (eta_u + k|d|) t^2 / 2: the
# noise bounds, integrated twice. With eta_u = 0.055 m/s^2 for this plan, r(t)
# reaches lambda_d = 25 cm after about 2.5 s (the tube agrees), so one check buys
# about 2.5 s of blind flight. A 18.8 s mission then needs about 18.8 / 2.5 = 7.4
# checks, plus the first one and a couple the scheduler adds before the goals:
# about 10, as flown. The periodic loop checks 40 times a second whether or not
# it needs to: 15.7 s x 40 Hz = 627. Near an obstacle t_c can come first (here it
# comes later). Halve the noise and r(t) reaches lambda_d later. Double lambda_d
# and this check's t_d grows 1.49 times, not 2: the t^2 term dominates, so it is
# closer to sqrt(2) (step 9 shows what that does to a whole flight).
#
# ## 6. Algorithm 1 as the mission Diagram
#
# The whole loop is one Drake `Diagram`:
#
# - `wind` (a bounded gust source) drives the `quadrotor` (eq. 2);
# - the `cascade` flies the acceleration command (player output + `actuator_noise`);
# - the `player` holds the open-loop inputs u(t_s : t_s + T) of the plan in force;
# - the `scheduler` is Algorithm 1: at a check it reads the `sensor` (true state +
#   eta_x), hands the measurement to the scheduling core (the `SelfTriggeredPolicy`
#   of steps 4 and 5: replan, tube, t_{s+1}) and the new plan to the player.
#
# When do the checks fire? The scheduler has one periodic event on the controller
# grid (every dt); on the tick of the next check it reads the sensor and calls the
# core, on every other tick it does nothing. So every check time is a whole number
# of steps, exactly, whatever the integrator does and whatever else is in the
# Diagram (a logger or a live view cannot move a check). `drake_reach.add_mission`
# adds the same blocks to a `DiagramBuilder` of your own (README, "Build your own
# diagram"; `diagrams/gains.py` sets the cascade's and the tracker's gains so).

# %%
mission_diagram, blocks = build_mission_diagram(square, "safety-liveness", seed=0,
                                                loggers=False)
render_diagram(mission_diagram, FIGURES / "06_mission_diagram.svg", max_depth=1)
SAVED.append("06_mission_diagram.svg")
print("the scheduler's event grids (period, offset):", blocks.scheduler.policy.event_grids())
print("checks fired at (s):", np.round(flight.check_times, 3))
ticks = flight.check_times / dt
print(f"in controller steps: {np.round(ticks).astype(int)} (off the grid by at most "
      f"{np.abs(ticks - np.round(ticks)).max():.0e} steps)")

# %% [markdown]
# ## 7. A whole flight in each mode
#
# `open-loop` checks once and plays the whole plan blind; `safety` schedules
# t_{s+1} = t_c (or T); `safety-liveness` uses eq. 6; `periodic` is the closed loop
# at 40 Hz (Table I's four rows). Each check is marked with why it was made (the
# reason the check before it gave): collision (t_c), deviation (t_d), horizon (T),
# goal (moved earlier to a goal arrival), forced (not even one step could be
# certified). The blue band is the lambda_d corridor, drawn where it is promised
# (safety-liveness); each tube is drawn only while it was in force, with the set
# that triggered the next check outlined.

# %%
flights = {"open-loop": simulate(square, "open-loop", seed=0),
           "safety": simulate(square, "safety", seed=0),
           "safety-liveness": flight, "periodic": periodic}
figure, axes = plt.subplots(2, 2, figsize=(15, 11))
for axis, result in zip(axes.ravel(), flights.values()):
    plotting.draw_mission(axis, result, tubes=result.mode != "periodic")
    axis.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
save(figure, "07_modes.png")
for mode, result in flights.items():
    reasons = result.check_reasons
    counts = {reason: reasons.count(reason) for reason in dict.fromkeys(reasons)}
    print(f"{mode:>16}: {result.checks:4d} checks {counts}, max drift "
          f"{100 * result.max_drift:.1f} cm, collided: {result.collided}")

# %% [markdown]
# The schedule of the safety-liveness flight over time: for each check s, its
# horizon [t_s, t_s + T] (grey), the interval it was trusted for up to t_{s+1}
# (coloured by reason), and the predicted t_c and t_d. t_d comes first at most
# checks, up to about 2.5 s after the check as step 5 predicted; the goal checks
# come sooner (the median and the longest interval are printed below). Each
# plan's tube has its own U: the injected noise plus a margin for its lag
# prediction, which grows with how hard the plan turns.

# %%
figure, axis = plt.subplots(figsize=(9, 5))
plotting.draw_schedule(axis, flight)
axis.legend(fontsize=8, loc="center left", bbox_to_anchor=(1.01, 0.5))
save(figure, "07_schedule.png")
intervals = np.diff(flight.check_times)
print(f"median interval between checks: {np.median(intervals):.2f} s, longest "
      f"{intervals.max():.2f} s")
radii = [float(np.sqrt(np.linalg.eigvalsh(each.input_shape)[-1]))
         for each in flight.records if each.tube is not None]
print("U radius of each check's tube (m/s^2):", np.round(radii, 3))

# %% [markdown]
# ## 8. Algorithm 1 without Drake: the core and a vehicle of your own
#
# The scheduler block of step 6 only calls the scheduling core; the core knows
# nothing of Drake. Step 1's `fly_plain` is all a vehicle needs, and without its
# `check_now` rule it is the loop of README's "Algorithm 1 without Drake":
#
#     step = policy.start(y0)                        # the first check, at t = 0
#     while not step.done:
#         ...fly step.command(t), one controller step at a time, until step.measure_at
#         step = policy.check(step.measure_at, y)    # y measured then
#
# Self-triggered is the rule "check when the policy asks" (`t >= step.measure_at`).
# Flown so on the plain vehicle, the square takes 9 checks where the Diagram's
# flight took 10, and `drake_reach.evaluate_flight` audits the loop's arrays
# exactly as it audits a Drake flight: were the states inside their tubes at every
# sample, was any time flown uncertified?

# %%
plain = SelfTriggeredPolicy(square, "safety-liveness")
times, states, _, checks, last = fly_plain(
    plain, lambda step, t, y: t >= step.measure_at - dt / 2)
full = np.zeros((len(times), 12))                  # eq. 2's state layout
full[:, [0, 1, 6, 7]] = states
inputs = np.zeros((len(times), 2))                 # (not audited here)
audit = evaluate_flight(square, "safety-liveness", 0, plain.records, times, full,
                        commands=inputs, player_times=times, player_commands=inputs,
                        mission_time=times[-1], wall_time=0.0)
print(f"plain vehicle: {len(checks)} checks in {times[-1]:.1f} s ({last.outcome}); "
      f"the Diagram's flight: {flight.checks} in {flight.mission_time:.1f} s, tube "
      f"escapes {flight.tube_escapes} of {flight.tube_samples_checked} samples")
print(f"audit: tube escapes {audit.tube_escapes} of {audit.tube_samples_checked} samples, "
      f"uncertified time {audit.uncertified_time:g} s, max drift "
      f"{100 * audit.max_drift:.1f} cm")

# %% [markdown]
# 0 escapes: the plain vehicle is the linear model the tubes are built on, so it
# fits them by construction. The Diagram's nonlinear quadrotor fits them too
# (`flight.tube_escapes`: 0, at and between its tube samples). A vehicle of yours
# needs the same: noise inside N_x, U and the wind bound, and a lag the model
# describes (exercise 8 breaks it on purpose).
#
# ## 9. What changes the number of checks
#
# Three knobs, one at a time, on the square in safety-liveness mode: the mean wind
# (the tube's wind bound grows with it), lambda_d, and the horizon T (the number
# of reach sets N grows with T so that dt stays 1/40 s). Two seeds each; each
# case also prints why its checks were made.

# %%
square_flights = {0: flight, 1: simulate(square, "safety-liveness", seed=1)}


def checks_of(scenario, seeds=(0, 1)):
    """(mean checks, why they were made: counts over all seeds); the square itself
    is flown once per seed."""
    flown = [square_flights[s] if scenario is square
             else simulate(scenario, "safety-liveness", seed=s) for s in seeds]
    reasons = [reason for result in flown for reason in result.check_reasons]
    counts = {reason: reasons.count(reason) for reason in dict.fromkeys(reasons)}
    return float(np.mean([result.checks for result in flown])), counts


sweeps = {   # (value, scenario); the square as it is is one of the three
    "mean wind |d| (m/s)": [(0.0, square.replace(uncertainty={"wind": [0.0, 0.0]})),
                            (0.014, square),
                            (0.028, square.replace(uncertainty={"wind": [0.02, 0.02]}))],
    "lambda_d (m)": [(0.15, square.replace(schedule={"deviation": 0.15})), (0.25, square),
                     (0.4, square.replace(schedule={"deviation": 0.4}))],
    "horizon T (s)": [(1.0, square.replace(schedule={"horizon": 1.0, "reach_sets": 40})),
                      (2.5, square.replace(schedule={"horizon": 2.5, "reach_sets": 100})),
                      (5.0, square)],
}
figure, axes = plt.subplots(1, 3, figsize=(12, 3.6), sharey=True)
for axis, (name, cases) in zip(axes, sweeps.items()):
    values, deviations = [], []
    for x, scenario in cases:
        mean, counts = checks_of(scenario)
        values.append(mean)
        deviations.append(counts.get("deviation", 0) / 2)
        print(f"{name} = {x}: {mean} checks, why (both seeds): {counts}")
    axis.plot([x for x, _ in cases], values, "o-", label="checks")
    axis.plot([x for x, _ in cases], deviations, "s--", label="of them made at t_d")
    axis.set_xlabel(name)
axes[0].set_ylabel("checks (mean of 2 seeds)")
axes[0].legend(fontsize=8)
save(figure, "08_sweep.png")

# %% [markdown]
# More wind means faster-growing sets, so more checks: 7.5 without wind, 9.5 in
# the square's 0.014 m/s. At twice that it is still 9.5: more checks made at t_d
# (12 against 11, both seeds together), fewer before the goals. A wider corridor means fewer checks made at t_d: 19 (both
# seeds together) at lambda_d = 0.15 m, 11 at 0.25 m and 6 at 0.4 m. But the
# flight's checks go from 12.5 to 9.5 and then to 11.0: at 0.4 m the collision
# checks rise from 1 to 9, as t_c near the obstacles now comes before t_d. So
# step 5's "1.49 times as long" holds for one check in open space, not for a
# flight: once the corridor is wide, the obstacles and the checks before the
# goals set the pace. A short horizon adds "horizon" checks that the tube did not
# ask for (20.0 checks at T = 1 s), while beyond the ~2.5 s that a tube lasts a
# longer T changes little (9.0 at 2.5 s, 9.5 at 5 s).
#
# ## 10. Sensing the velocity every tick (the paper's future work)
#
# The paper ends with "the internal state of the system is monitored
# periodically" as future work. A quadrotor has its velocity estimate (optical
# flow, VIO) at the control rate for almost nothing; what the schedule saves is
# the position fix. `uncertainty.velocity_sensor` (a shape like N_x's velocity
# block: 1e-4 is 0.01 m/s) adds a velocity measurement every tick, and
# `schedule.sensing` says what it is for: with `"position"` it only watches (the
# per-tick monitor tests each measurement against the tube in force, and a
# contradiction brings the next position check to the next tick, reason
# "monitor"); with `"two-rate"` it also closes a velocity loop at the tick, and
# the tubes are the closed loop's, which grow much more slowly between position
# fixes (docs/reachability.md, section 10). Five flights of the square, seed 0:
# both sensing modes as the scenario is, then a vehicle with a 0.3 /s velocity
# drag that the model does not have (`[vehicle]` against `[model]`).

# %%
two_rate = square.replace(uncertainty={"velocity_sensor": 1e-4},
                          schedule={"sensing": "two-rate"})
watched = square.replace(uncertainty={"velocity_sensor": 1e-4})
drag = {"vehicle": {"velocity_drag": [0.3, 0.3]}, "model": {"velocity_drag": [0.0, 0.0]}}
sensing = {"position": flight, "two-rate": simulate(two_rate, "safety-liveness", seed=0),
           "position, drag": simulate(square.replace(**drag), "safety-liveness", seed=0),
           "position + monitor, drag": simulate(watched.replace(**drag), "safety-liveness",
                                                seed=0),
           "two-rate, drag": simulate(two_rate.replace(**drag), "safety-liveness", seed=0)}
figure, axis = plt.subplots(figsize=(10, 4.0))
for row, (name, result) in enumerate(sensing.items()):
    times = np.asarray(result.check_times)
    alarm = np.array([why == "monitor" for why in result.check_reasons])
    axis.plot(times[~alarm], np.full((~alarm).sum(), row), "o", color="tab:blue",
              label="position check" if row == 0 else None)
    axis.plot(times[alarm], np.full(alarm.sum(), row), "X", color="tab:red", markersize=9,
              label="check the monitor asked for" if row == 2 else None)
    monitor = "every tick" if result.input_violations is not None else "none"
    if result.input_violations is not None:
        axis.plot([0.0, result.mission_time], [row, row], color="0.6", linewidth=4,
                  zorder=0, label="velocity measured every tick" if row == 1 else None)
    alarms = f"{alarm.sum()} (first at {times[alarm][0]:.3f} s)" if alarm.any() else "0"
    print(f"{name}: {result.checks} checks, first at {times[1]:.3f} s, monitor: "
          f"{monitor}, alarms {alarms}, tube escapes {result.tube_escapes}, "
          f"excursions beyond lambda_d {result.liveness_violations}, max drift "
          f"{100 * result.max_drift:.1f} cm, {result.outcome}")
axis.set_yticks(range(len(sensing)), list(sensing))
axis.invert_yaxis()
axis.set_xlabel("time (s)")
axis.set_title("position checks, and the velocity measured every tick (two-rate, monitor)")
axis.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.2), ncol=3)
save(figure, "09_sensing.png")

# %% [markdown]
# As the scenario is, two-rate sensing makes 5 position checks where position
# sensing makes 10: the closed velocity loop keeps the tube narrow, so t_d comes
# later (its first check is at 4.725 s against 2.525 s). The drag is the kind of
# model error the tubes cannot see coming. With position sensing only, nothing is
# measured before the first check at 2.525 s; the flight leaves its tube (330 tube
# escapes, seen after the flight) and its corridor once (1 excursion beyond
# lambda_d: `drake-reach simulate` exits 3). The monitor alone sees the drag at the
# tick (the first alarm at 1.250 s), and the checks it asks for, with U and the
# wind bound enlarged, keep the flight in its tube and its corridor (0 escapes, 0
# excursions), at a price of 30 checks. Two-rate sensing measures the same
# velocities and also feeds them back: 0 escapes and 10 checks, the first at
# 1.700 s, where the monitor found the drag.
#
# ## 11. Exercises
#
# 1. **Halve lambda_d: predict, then run.** Use r(t) from step 5 to predict how long
#    one check now lasts and how many checks the square needs. Then run
#    `simulate(square.replace(schedule={"deviation": 0.125}), "safety-liveness")`.
#    *Hint:* solve r_0 + a t + b t^2 / 2 = lambda_d for t; the mission also gets a
#    little longer (every replan re-times the plan).
# 2. **Why does safety alone drift further than safety-liveness?** Compare the two
#    flights of step 7 and their `max_drift`. *Hint:* in safety mode t_d is not
#    tested, so in open space the next check waits for t_c or the horizon T = 5 s,
#    and the sets (and the real drift) keep growing; see the green outline of the
#    horizon check in step 7's safety panel.
# 3. **Write your own wind source.** A Drake `LeafSystem` with one 2-vector output
#    port and no inputs, e.g. a gust that blows at (0.1, 0) m/s from t = 5 s to
#    8 s. Fly the mission in it: `drake_reach.add_mission(builder, square,
#    "safety-liveness", wind=MyWind())`, then `configure_simulator`, pydrake's
#    `Simulator` and `evaluate_mission`, as `diagrams/custom_wind.py` does (its
#    `GustWind` is a pattern to copy). The tube is only as good as its bounds: is
#    your gust inside the ball `square.wind_bound_shape()` that the tubes assume?
#    Look at `result.assumption_violations` and `result.tube_escapes`; which step
#    of the argument breaks?
# 4. **Make t_c come first.** Move an obstacle closer to the first leg
#    (`square.replace(obstacles=np.array([[1.0, 0.1, 0.0], [2.1, 1.0, 0.0]]))`)
#    and find the first check whose reason is "collision". *Hint:*
#    `result.check_reasons`.
# 5. **Periodic at a lower rate.** What rate would the closed loop need to match
#    the self-triggered drift? *Hint:* `square.replace(schedule={"rate": 10.0})`
#    with mode "periodic"; compare `max_drift` and `checks`.
# 6. **Watch it in 3-D.** `drake-reach replay square --mode safety --out
#    flight.html` and open the file: watch the orange set grow between checks and
#    snap back at each one (`drake-reach simulate square --mode safety --meshcat`
#    shows it live).
# 7. **Tune the event trigger.** Fly step 1's event-triggered loop with
#    `THRESHOLD` = 0.03 and 0.06 m. How many plans, and what is the outcome
#    (`step.outcome_reason`)? *Hint:* the mission ends at a check that measures
#    the vehicle within lambda_g = 5 cm of the final goal
#    (`square.mission.goal_tolerance`); what if the vehicle comes to rest 5.5 cm
#    from it?
# 8. **A vehicle the tubes do not describe.** In `fly_plain`, fly the plain
#    double integrator without the lag (`Ad, Bd, Gd = model.discretize(dt)` and
#    `z = np.zeros(4)`, `z = Ad @ z + Bd @ (...)`) and audit the flight as in step 8.
#    The plans still compensate a lag that is not there: what does
#    `tube_escapes` say, and why can the mission still reach its goal? Then fly it with
#    `square.replace(schedule={"cascade_lag": "bounded"})` (the lag bounded as
#    noise, the appendix) and audit again.
# 9. **A slower attitude loop.** `python diagrams/gains.py` flies the square with
#    the cascade at 12 rad/s (`add_mission(..., cascade_gains=
#    drake_reach.CascadeGains(attitude_frequency=12.0), tracking_gains=(6.0, 5.0))`).
#    Why does it need more checks? *Hint:* `record.lag_bound` and each tube's U.
# 10. **Where it stops working.** Raise the mean wind
#    (`square.replace(uncertainty={"wind": [w, w]})`) until the square is no longer
#    finished. What does `result.outcome_reason` say, and which of r(t)'s terms
#    grew?
#
# ## Appendix: predicting the lag or bounding it
#
# The project first treated the attitude loop's whole lag as noise: a bound that
# had to hold in every direction, so it went into eta_u (the 0.12 m/s^2 kept in
# U's radius), and the tube's radius grew like eta_u t^2 / 2 whichever way the lag
# really pointed. Predicting the lag (step 2) instead moves the tube's centers to
# where the lagging vehicle will be and costs no radius. The old reading is still
# there: `schedule.cascade_lag = "bounded"` (the default is "predicted"). Its
# plans are computed on the plain double integrator, and its first check on the
# square:

# %%
bounded_square = square.replace(schedule={"cascade_lag": "bounded"})
bounded_first = SelfTriggeredPolicy(bounded_square, "safety-liveness").start(y0)
bounded_tube, bounded_decision = bounded_first.tube, bounded_first.decision
bounded_radius = float(np.sqrt(np.linalg.eigvalsh(bounded_first.record.input_shape)[-1]))
print(f"lag bounded: U radius {bounded_radius:.2f} m/s^2 (predicted: {radius:.3f}); "
      f"t_d = {bounded_decision.deviation_time:.3f} s (predicted: "
      f"{decision.deviation_time:.3f} s)")
print("radius of R_p at 1, 2, 3 s, bounded:",
      [round(float(bounded_tube.position(k).semi_axes()[0]), 3) for k in (40, 80, 120)], "m")
bounded_flight = simulate(bounded_square, "safety-liveness", seed=0)
blind = bounded_decision.deviation_time
print(f"lag bounded: about {blind:.2f} s per check, {bounded_flight.mission_time:.1f} s / "
      f"{blind:.2f} s = {bounded_flight.mission_time / blind:.1f}; flown: "
      f"{bounded_flight.checks} checks in {bounded_flight.mission_time:.1f} s "
      f"(max drift {100 * bounded_flight.max_drift:.1f} cm)")
print(f"input-bound violations: predicted {flight.input_bound_violations}, bounded "
      f"{bounded_flight.input_bound_violations}")

figure, axes = plt.subplots(2, 2, figsize=(12, 9.5))
for column, (name, each, each_plan) in enumerate((
        (f"lag predicted, U = {radius:.3f}", tube, plan),
        (f"lag bounded, U = {bounded_radius:.2f}", bounded_tube, bounded_first.plan))):
    top, bottom = axes[0, column], axes[1, column]
    for k in range(0, len(each), 20):
        for axis, part in ((top, each.position(k)), (bottom, each.velocity(k))):
            points = plotting.ellipse_points(part.center, part.shape)
            axis.plot(points[:, 0], points[:, 1], color=colors[k], linewidth=0.9)
    top.plot(*each_plan.planned_positions.T, "r-", label="plan p_tau")
    plotting.draw_obstacles(top, square)
    top.set(aspect="equal", xlabel="x (m)", ylabel="y (m)", title=f"R_p every 0.5 s, {name}")
    top.legend(fontsize=8, loc="lower right")
    bottom.plot(*each_plan.planned_velocities.T, "r-", label="planned velocity")
    bottom.set(aspect="equal", xlabel="v_x (m/s)", ylabel="v_y (m/s)",
               title=f"R_v every 0.5 s, {name}")
    bottom.legend(fontsize=8, loc="lower right")
for row in axes:
    row[0].set_xlim(row[1].get_xlim()); row[0].set_ylim(row[1].get_ylim())
save(figure, "09_lag_bounded.png")

# %% [markdown]
# With the lag bounded the sets are more than twice as wide (0.755 m against
# 0.328 m after 3 s, with U = 0.15 against 0.055 m/s^2), t_d comes after about
# 1.65 s instead of 2.5 s, and the bounded flight made 12 checks where the
# predicted one made 10, but in 15.4 s against 18.8 s: its plans are not slowed
# down to keep the lag small, and it drifted 11.9 cm against 5.6. The prediction is
# sound because it is checked: the tube's U keeps a margin for what the linear
# prediction may miss on the nonlinear vehicle, every plan's lag is certified
# (`record.lag_bound`), and the post-flight audit reads the realized eta_u off the
# logs (`result.input_bound_violations`: 0 in both flights).
#
# Appendix exercise: fly `bounded_square` in "safety-liveness" and "safety" and
# compare with the default: checks, `mission_time`, `max_drift`, and for each
# check the U radius of its tube (`record.input_shape`) and how long after the
# check its t_d came: `record.decision.deviation_time - record.plan_start_time`
# (decision times are absolute flight times). *Hint:* a bounded tube uses the
# scenario's U only while the plan's certified lag (`record.lag_bound`) fits in
# the 0.12 m/s^2 allowance; after a replan that turns harder, U grows past 0.15
# and t_d shrinks below the first check's. Which reading drifts further, and why
# is neither less safe?
#
# How the project got here (the lag model, the certificate, the ablation of each
# source of conservatism): [docs/vehicle.md](../docs/vehicle.md),
# [analysis/results/ablation.md](../analysis/results/ablation.md).
