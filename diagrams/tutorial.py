# %% [markdown]
# # Self-triggered control of a quadrotor, step by step
#
# This tutorial runs top to bottom as a plain script (`python diagrams/tutorial.py`,
# about a minute) and opens as a notebook in Jupyter or VS Code (it is in the
# percent-cell format; `jupytext --to notebook` converts it). Each step is a few
# lines of code and one picture; the pictures go to `docs/tutorial/`, and
# [docs/tutorial.md](../docs/tutorial.md) is this file rendered with them
# (`python diagrams/render_tutorial.py` regenerates it).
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
# checking at 40 Hz makes 627?** (And why did it need about 12 while the
# cascade's lag was treated as noise?)

# %%
import os
import pathlib

import numpy as np

os.environ.setdefault("MPLBACKEND", "Agg")
import matplotlib.pyplot as plt  # noqa: E402

from drake_reach import Ellipsoid, LinearModel, load_scenario, next_check, reach_tube  # noqa: E402
from drake_reach import plotting  # noqa: E402
from drake_reach.mission import simulate  # noqa: E402

# Where the pictures go (docs/tutorial/ beside this repository's docs).
FIGURES = pathlib.Path(os.environ.get(
    "DRAKE_REACH_TUTORIAL_FIGURES",
    pathlib.Path(__file__).resolve().parents[1] / "docs" / "tutorial"))
FIGURES.mkdir(parents=True, exist_ok=True)
SAVED = []  # the figures written, in order (the renderer shows them under their cell)


def save(figure, name):
    figure.tight_layout()
    figure.savefig(FIGURES / name, dpi=100)
    plt.close(figure)
    SAVED.append(name)


square = load_scenario("square")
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
# - **Event-triggered**: monitor a signal *continuously* (for example the tracking
#   error |p - p_tau|) and act when it crosses a threshold. Acting is rare, but the
#   sensor and the monitor never rest.
# - **Self-triggered**: at each check, *predict* the first time anything could go
#   wrong and sleep until then; nothing is sensed in between. The prediction here
#   is a reach tube: a sequence of ellipsoids guaranteed to contain the state.
#
# The paper's scheduler is self-triggered. Below, the same square flown with
# periodic checks (the closed-loop baseline) and self-triggered; the middle row
# shows what an event-triggered monitor would have to watch all the time (the
# tracking error of the self-triggered flight) and where it would cross 8 cm.

# %%
periodic = simulate(square, "periodic", seed=0)
flight = simulate(square, "safety-liveness", seed=0)
drift = np.linalg.norm(flight.states[:, :2] - flight.planned_positions, axis=1)
crossings = flight.times[1:][(drift[1:] > 0.08) & (drift[:-1] <= 0.08)]

figure, rows = plt.subplots(3, 1, figsize=(9, 4.6), sharex=True)
rows[0].vlines(periodic.check_times, 0, 1, color="dimgray", linewidth=0.4)
rows[0].set_title(f"periodic at 40 Hz: {periodic.checks} checks")
rows[1].plot(flight.times, 100 * drift, color="tab:blue")
rows[1].axhline(8, color="black", linestyle=":")
rows[1].vlines(crossings, 0, 100 * drift.max(), color="tab:red")
rows[1].set_title("event-triggered: sense |p - p_tau| (cm) all the time, act at a threshold")
rows[2].vlines(flight.check_times, 0, 1, color="tab:purple", linewidth=2)
rows[2].set_title(f"self-triggered (the paper): {flight.checks} checks, none sensed between")
rows[2].set_xlabel("time (s)")
for row in (rows[0], rows[2]):
    row.set_yticks([])
save(figure, "01_three_schedules.png")
print(f"periodic: {periodic.checks} checks in {periodic.mission_time:.1f} s; "
      f"self-triggered: {flight.checks} checks in {flight.mission_time:.1f} s")

# %% [markdown]
# ## 2. The vehicle: eq. 2 behind a PID cascade (Fig. 2), as one Drake Diagram
#
# The plant is the 12-state rigid-body quadrotor of eq. 2 (position, ZYX Euler
# angles, velocity, body rates; four rotor thrusts as input). The cascade of Fig. 2
# turns a commanded horizontal acceleration u into a tilt, the tilt into rotor
# speeds; altitude and yaw are held. `build_cascade_diagram` wires plant, cascade
# and a zero-order hold of the commands into one `Diagram`; `fly_commands`
# simulates it. The step response: 0.3 m/s^2 east for one second, then -0.3 for
# one second (so it ends at rest), then nothing.
#
# The vehicle cannot deliver a step: it has to tilt first, so the delivered
# acceleration a lags the command u. The roll and pitch loops are critically
# damped at omega_n = 20 rad/s, so to the linear order the vehicle delivers the
# command filtered by omega_n^2 / (s + omega_n)^2 (`drake_reach.attitude_lag`).
# That filter is a known function of the commands: below, the lag e = u - a
# measured on the nonlinear vehicle (middle panel) is overlaid with the lag
# e_hat that the filter predicts from the same commands, computed exactly (ZOH)
# by `attitude_lag.lagged_discretization` on a grid of dt / 10. The grey band
# is +-L, the bound on |e| that adds up the sizes of the command steps
# (`predict_lag(...).step_bounds`).

# %%
# The plant + cascade flown alone (drake_reach.cascade_flight); the mission Diagram
# of step 6 uses the same blocks.
from drake_reach.cascade_flight import build_cascade_diagram, fly_commands  # noqa: E402

from drake_reach.attitude_lag import lagged_discretization, predict_lag  # noqa: E402
from drake_reach.cascade import CascadeGains  # noqa: E402

dt = square.dt                                   # 1/40 s: the controller step
omega = CascadeGains().attitude_frequency        # omega_n of the roll/pitch loops, rad/s
commands = np.zeros((160, 2))
commands[40:80, 0], commands[80:120, 0] = 0.3, -0.3
diagram, parts = build_cascade_diagram(commands, dt)
print("blocks:", ", ".join(sorted(system.get_name() for system in diagram.GetSystems())))
fine = 10                                        # log (and predict) every dt / 10
step = fly_commands(commands, dt, log_period=dt / fine)
lag = -step.acceleration_errors()[:, 0]          # e = u - a, measured
# The prediction: the lag filter in front of a double integrator, state [p, v, a, a'].
Ad, Bd = lagged_discretization(LinearModel.double_integrator(), dt / fine, omega)
z, delivered = np.zeros(8), [0.0]
for command in np.repeat(commands, fine, axis=0):
    z = Ad @ z + Bd @ command
    delivered.append(z[4])
samples = np.rint(step.times / (dt / fine)).astype(int)   # the log times on that grid
lag_predicted = step.commands[:, 0] - np.asarray(delivered)[samples]
bound = predict_lag(LinearModel.double_integrator(), dt, np.zeros((0, 2)), commands,
                    omega).step_bounds
bound_at = bound[np.minimum((samples - 1) // fine, len(bound) - 1).clip(0)]

figure, (left, middle, right) = plt.subplots(1, 3, figsize=(13, 3.4))
left.plot(step.times, step.commands[:, 0], label="commanded u_x")
left.plot(step.times, step.accelerations()[:, 0], label="delivered a_x (eq. 2 + cascade)")
left.set_xlabel("time (s)"); left.set_ylabel("m/s^2"); left.legend(fontsize=8)
middle.fill_between(step.times, -bound_at, bound_at, color="0.85", label="+-L (a bound)")
middle.plot(step.times, lag, label="lag e = u_x - a_x, measured")
middle.plot(step.times, lag_predicted, "k--", linewidth=0.8, label="e_hat, predicted")
middle.set_xlabel("time (s)"); middle.set_ylabel("m/s^2"); middle.legend(fontsize=7)
right.plot(step.times, step.states[:, 0], label="x (m)")
right.plot(step.times, np.degrees(step.states[:, 4]), label="pitch theta (deg)")
right.set_xlabel("time (s)"); right.legend(fontsize=8)
save(figure, "02_step_response.png")
print(f"after each of the 3 command steps the lag is more than 0.03 m/s^2 for about "
      f"{np.sum(np.abs(lag) > 0.03) * dt / fine / 3:.2f} s; its peak is "
      f"{np.abs(lag).max():.3f} m/s^2 (the bound L: {bound.max():.3f})")
print(f"the prediction e_hat misses the measured lag by at most "
      f"{np.abs(lag - lag_predicted).max():.1e} m/s^2")

# %% [markdown]
# The delivered acceleration follows the command within a few tens of
# milliseconds, and how it lags is no mystery: the dashed prediction lies on the
# measured lag, to within the tiny error printed above. So, for planning, the
# vehicle is a **double integrator behind a known filter**: p'' = u - e_hat(u),
# with e_hat computed from the commands. What is left, the actuator noise and the
# prediction's own error, is lumped into one bounded input error eta_u.
#
# Why it matters whether the lag is predicted or bounded: a *bound* has to hold in
# every direction, so it goes into eta_u, and (step 5) the tube's radius grows
# like eta_u t^2 / 2 whichever way the lag really points. A *prediction* moves the
# tube's center to where the lagging vehicle will be and costs no radius at all.
# The mission first did the former (`schedule.cascade_lag = "bounded"`); the
# default now is the latter (`"predicted"`). (The step response's bound, 0.6
# m/s^2 right after the reversal, is much larger than a mission's: its planner
# limits the jerk so that the lag stays small.)
#
# ## 3. The planning model (eq. 3) and its uncertainty
#
# x = [x, y, v_x, v_y], x' = A x + B (u - e_hat + eta_u) + G d, y = C x + eta_x,
# with three uncertainties, each bounded by an ellipsoid E(0, Q) = {z : z^T Q^-1 z <= 1}:
#
# - sensor noise eta_x in E(0, N_x): the measured state is off by up to 1 cm, 1 cm/s;
# - input noise eta_u in E(0, U): the scenario's U is a ball of radius 0.15 m/s^2,
#   a budget of 0.12 for the cascade's lag plus 0.03 for the actuator noise the
#   simulation injects (`mission.input_budget`, printed below). With the lag
#   bounded, every tube uses all of it. With the lag predicted, each plan's tube
#   uses only the noise plus a 25% margin of that plan's lag bound
#   (`mission.LAG_MARGIN`), for what the linear prediction may miss on the
#   nonlinear vehicle (wind, larger tilts): see step 4;
# - wind d in a ball around zero that contains the mean wind (0.01, 0.01) m/s: the
#   vehicle does not know the wind, only its bound.
#
# (The paper prints B = [I; I]; a double integrator has B = [0; I], used here. See
# docs/design.md.)

# %%
from drake_reach import settings as mission_module  # noqa: E402

model = LinearModel.double_integrator(drag=square.uncertainty.drag)
print("A =\n", model.A, "\nB =\n", model.B, "\nG =\n", model.G)
u = square.uncertainty
lag_allowance, noise_radius = mission_module.input_budget(square)
print(f"U's radius {np.sqrt(u.input[0, 0]):.2f} m/s^2 = {lag_allowance:.2f} for the lag "
      f"(bounded reading) + {noise_radius:.2f} injected actuator noise")
shapes = {"sensor eta_x (position part of N_x), m": u.sensor[:2, :2],
          "input eta_u (the scenario's U), m/s^2": u.input,
          "wind d (the tube's bound), m/s": square.wind_bound_shape()}
rng = np.random.default_rng(0)
figure, axes = plt.subplots(1, 3, figsize=(11, 3.6))
for axis, (name, shape) in zip(axes, shapes.items()):
    ellipse = Ellipsoid(np.zeros(2), shape)
    points = plotting.ellipse_points(ellipse.center, ellipse.shape)
    samples = ellipse.sample(300, rng)
    axis.fill(points[:, 0], points[:, 1], alpha=0.3)
    axis.plot(samples[:, 0], samples[:, 1], ".", markersize=2)
    axis.set_title(f"{name}\nradius {ellipse.semi_axes()[0]:.3g}", fontsize=9)
    axis.set_aspect("equal")
noise_points = plotting.ellipse_points(np.zeros(2), noise_radius**2 * np.eye(2))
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
# simulation" of a PD tracker, Sec. IV-B). The online simulation flies the PD law
# on the *lagged* model (the filter of step 2 in front of the double integrator,
# from the filter state the commands so far leave: `attitude_lag.filter_state`),
# so the commands compensate the lag. The vehicle will play them blind. Where can
# it be at t_k? Starting from the measured set E(y, N_x) and pushing it through
# the model with every possible eta_u and d gives the reach sets
#
#     X_{k+1}  (outer bound of)  A_d X_k A_d^T  (+)  [noise accumulated over one step]
#
# ((+) is the Minkowski sum; `reach_tube` bounds it with an ellipsoid, by an SDP
# that is solved once per configuration and cached). Each set is an ellipsoid in
# 4-D; we draw its projections on position (R_p) and on velocity (R_v).
#
# This is the mission's first check, built as the scheduler builds it: the plan's
# predicted lag `predict_lag(model, dt, history, plan.inputs, omega)` (`history`:
# the commands held before the plan, none at the start) moves the tube's centers
# (`reach_tube(..., lag=predicted)`), and U is a ball of radius: injected noise +
# (LAG_MARGIN - 1) L + `attitude_lag.RESIDUAL_FLOOR`, rounded up to 5 mm/s^2
# (`settings.TubeSettings.input_radius_step`, so that tubes share cached shapes). Beside it,
# the first reading: the plan flown on the plain double integrator and a tube with
# the scenario's whole U = 0.15 m/s^2 (`cascade_lag = "bounded"`).

# %%
import math  # noqa: E402

from drake_reach import attitude_lag  # noqa: E402
from drake_reach.attitude_lag import filter_state  # noqa: E402
from drake_reach.online_simulation import replan  # noqa: E402
from drake_reach.settings import TubeSettings  # noqa: E402
INPUT_RADIUS_STEP = TubeSettings.input_radius_step

mission = square.mission
start = np.array([*mission.start, 0.0, 0.0])        # hovering at the start
history = np.zeros((0, 2))                          # no command held before
planning = dict(start_time=0.0, horizon_steps=square.schedule.reach_sets, dt=dt,
                max_speed=mission.max_speed, clearance=mission.clearance,
                vehicle_radius=square.vehicle.radius, drag=u.drag,
                jerk_limit=mission_module.jerk_limit(square, omega),
                start_acceleration=np.zeros(2))     # as the scheduler plans from hover
plan = replan(start, mission.goals, square.obstacles, **planning,
              attitude_frequency=omega, lag_state=filter_state(dt, history, omega))
predicted = predict_lag(model, dt, history, plan.inputs, omega)
lag_bound = float(predicted.step_bounds.max())
radius = INPUT_RADIUS_STEP * math.ceil(
    (noise_radius + (mission_module.LAG_MARGIN - 1) * lag_bound
     + attitude_lag.RESIDUAL_FLOOR) / INPUT_RADIUS_STEP - 1e-9)
wind_bound = Ellipsoid(np.zeros(2), square.wind_bound_shape())
tube = reach_tube(model, Ellipsoid(start, u.sensor), plan.inputs, dt, radius**2 * np.eye(2),
                  disturbance=wind_bound, lag=predicted)
# The first reading: the lag is noise inside the scenario's U.
bounded_plan = replan(start, mission.goals, square.obstacles, **planning)
bounded_tube = reach_tube(model, Ellipsoid(start, u.sensor), bounded_plan.inputs, dt,
                          u.input, disturbance=wind_bound)
U_bounded = float(np.sqrt(u.input[0, 0]))
print(f"this plan's lag bound L = {lag_bound:.3f} m/s^2 -> U radius {noise_radius:.3f} "
      f"+ {mission_module.LAG_MARGIN - 1:.2f} x {lag_bound:.3f} + "
      f"{attitude_lag.RESIDUAL_FLOOR:g} -> {radius:.3f} m/s^2 (bounded: {U_bounded:.2f})")
print(f"the prediction moves the centers by up to "
      f"{100 * np.abs(predicted.offsets[:, :2]).max():.1f} cm")
for name, each in (("predicted", tube), ("bounded", bounded_tube)):
    print(f"{name:>9}: {each} | radius of R_p at 1, 2, 3 s:",
          [round(float(each.position(k).semi_axes()[0]), 3) for k in (40, 80, 120)], "m")

figure, axes = plt.subplots(2, 2, figsize=(11, 8.4))
for column, (name, each, flown) in enumerate((
        (f"lag predicted, U = {radius:.3f}", tube, plan),
        (f"lag bounded, U = {U_bounded:.2f}", bounded_tube, bounded_plan))):
    top, bottom = axes[0, column], axes[1, column]
    plotting.draw_tube_positions(top, each, every=10, alpha=0.2, label="R_p every 0.25 s")
    top.plot(*flown.planned_positions.T, "r-", label="plan p_tau")
    plotting.draw_obstacles(top, square)
    top.set_aspect("equal"); top.legend(fontsize=8); top.set_title(f"position sets, {name}")
    plotting.draw_tube_velocities(bottom, each, every=10, alpha=0.2, label="R_v every 0.25 s")
    bottom.plot(*flown.planned_velocities.T, "r-", label="planned velocity")
    bottom.set_aspect("equal"); bottom.legend(fontsize=8)
    bottom.set_title(f"velocity sets, {name}")
for row in axes:
    row[1].set_xlim(row[0].get_xlim()); row[1].set_ylim(row[0].get_ylim())
save(figure, "04_reach_tube.png")

# %% [markdown]
# The sets start at 1 cm and grow fast: the input error alone gives about
# (1/2) eta_u t^2 metres. With the lag bounded (eta_u = 0.15) the vehicle could be
# about 75 cm from where it thinks it is after 3 s; with the lag predicted (eta_u =
# 0.055) about 33 cm, while the prediction moves the centers by several
# centimetres at no cost in radius. Either way, flying blind for the whole horizon
# T = 5 s is not safe.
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
# between samples).

# %%
def decide(each, flown):
    return next_check(each, flown.planned_positions, square.obstacles,
                      deviation_bound=square.schedule.deviation,
                      vehicle_radius=square.vehicle.radius,
                      plan_acceleration_bound=flown.plan_acceleration_bound)


def farthest_from_plan(each, flown):
    return np.array([each.position(k).max_distance(flown.planned_positions[k])
                     for k in range(len(each))])


decision, bounded_decision = decide(tube, plan), decide(bounded_tube, bounded_plan)
for name, each in (("predicted", decision), ("bounded", bounded_decision)):
    print(f"{name:>9}: t_c = {each.collision_time:.3f} s, t_d = {each.deviation_time:.3f} s, "
          f"t_(s+1) = {each.next_time:.3f} s ({each.reason})")
print(f"the mission's own first check (step 1's flight): t_d = "
      f"{flight.records[0].decision.deviation_time:.3f} s")
clearance = np.array([min(tube.position(k).distance(o[:2]) - o[2] - square.vehicle.radius
                          for o in square.obstacles) for k in range(len(tube))])
# A back-of-the-envelope bound: r(t) = r_0 + (v_0 + |d|) t + (eta_u + k |d|) t^2 / 2.
r0, v0 = np.sqrt(u.sensor[0, 0]), np.sqrt(u.sensor[2, 2])
speed_error = v0 + wind_bound.semi_axes()[0]


def by_hand(eta_u):
    acceleration_error = eta_u + u.drag[0] * wind_bound.semi_axes()[0]
    return r0 + speed_error * tube.times + 0.5 * acceleration_error * tube.times**2


estimate, bounded_estimate = by_hand(radius), by_hand(U_bounded)

figure, (left, right) = plt.subplots(1, 2, figsize=(11, 4.2))
k_d = int(round(decision.next_time / dt))
left.add_patch(plotting.band_patch([plan.planned_positions[: k_d + 1]],
                                   square.schedule.deviation, label="lambda_d corridor"))
for k, color in ((k_d, "tab:purple"), (int(round(decision.collision_time / dt)), "tab:red")):
    points = plotting.ellipse_points(tube.position(k).center, tube.position(k).shape)
    left.plot(points[:, 0], points[:, 1], color=color, label=f"R_p at {tube.times[k]:.2f} s")
plotting.draw_tube_positions(left, tube, every=8, until=decision.next_time, alpha=0.25)
left.plot(*plan.planned_positions.T, "r-", linewidth=0.8, label="plan")
plotting.draw_obstacles(left, square)
left.set_aspect("equal"); left.legend(fontsize=8)
left.set_title("the sets at t_d and t_c (lag predicted)")
right.plot(tube.times, farthest_from_plan(tube, plan), color="tab:purple",
           label="farthest point of R_p from plan, predicted")
right.plot(tube.times, estimate, ":", color="tab:purple", label="r(t) by hand, predicted")
right.plot(bounded_tube.times, farthest_from_plan(bounded_tube, bounded_plan), color="0.5",
           label="the same, bounded")
right.plot(tube.times, bounded_estimate, ":", color="0.5", label="r(t) by hand, bounded")
right.axhline(square.schedule.deviation, color="tab:purple", linestyle="--",
              label="lambda_d")
right.plot(tube.times, clearance, color="tab:red", label="clearance of R_p to obstacles")
right.axhline(0.0, color="tab:red", linestyle="--")
for time, color, text in ((decision.deviation_time, "tab:purple", " t_d = t_(s+1)"),
                          (decision.collision_time, "tab:red", " t_c"),
                          (bounded_decision.deviation_time, "0.5", " t_d bounded")):
    right.axvline(time, color=color, linewidth=0.8)
    right.text(time, -0.25 if color != "0.5" else -0.15, text, color=color, fontsize=8)
right.set_ylim(-0.3, 1.4); right.set_xlabel("time since the check (s)"); right.set_ylabel("m")
right.legend(fontsize=7, loc="upper left")
save(figure, "05_decision.png")
for name, each in (("predicted", estimate), ("bounded", bounded_estimate)):
    print(f"{name:>9} by hand: r(t) = lambda_d at t = "
          f"{tube.times[np.argmax(each > square.schedule.deviation)]:.2f} s")
blind = decision.deviation_time
print(f"one check buys about {blind:.1f} s: {flight.mission_time:.1f} s of mission / "
      f"{blind:.1f} s = {flight.mission_time / blind:.1f}, plus the first check and the "
      f"goal checks; step 1 flew {flight.checks}")
bounded_flight = simulate(square.replace(schedule={"cascade_lag": "bounded"}),
                          "safety-liveness", seed=0)
blind = bounded_decision.deviation_time
print(f"lag bounded: about {blind:.2f} s per check, {bounded_flight.mission_time:.1f} s / "
      f"{blind:.2f} s = {bounded_flight.mission_time / blind:.1f}; flown: "
      f"{bounded_flight.checks} checks in {bounded_flight.mission_time:.1f} s")

# %% [markdown]
# **This is the answer to the question.** The deviation from the plan that cannot
# be ruled out grows like r(t) = r_0 + (v_0 + |d|) t + (eta_u + k|d|) t^2 / 2: the
# noise bounds, integrated twice. With the lag predicted, eta_u is 0.055 m/s^2
# for this plan and r(t) reaches lambda_d = 25 cm after about 2.5 s (the tube
# agrees, and so does the mission's own first check), so one check buys about
# 2.5 s of blind flight. A 18.7 s mission then needs about 18.7 / 2.5 = 7.4 checks,
# plus the first one and a couple the scheduler adds before the goals: about 10,
# as flown. The periodic loop checks 40 times a second whether or not it needs to:
# 15.7 s x 40 Hz = 627. With the lag bounded, eta_u = 0.15 m/s^2, t_d comes after
# about 1.65 s, and the same arithmetic gives about 11 plus the first and the goal
# checks: the bounded flight made 12, and took longer (every replan re-times the
# plan). Predicting the lag instead of bounding it saved about a third of the
# checks. Near an obstacle t_c can come first (here it comes later). Halve the
# noise and r(t) reaches lambda_d later; double lambda_d and a check lasts about
# sqrt(2) times longer (the t^2 term dominates).
#
# ## 6. Algorithm 1 as the mission Diagram
#
# The whole loop is one Drake `Diagram`:
#
# - `wind` (a bounded gust source) drives the `quadrotor` (eq. 2);
# - the `cascade` flies the acceleration command (player output + `actuator_noise`);
# - the `player` holds the open-loop inputs u(t_s : t_s + T) of the plan in force;
# - the `scheduler` is Algorithm 1: at a check it reads the `sensor` (true state +
#   eta_x), replans, computes the tube, decides t_{s+1} and hands the new plan to
#   the player.
#
# Where do the events fire? The scheduler declares a *witness function*
# t_{s+1} - t: Drake's simulator finds its zero while integrating and fires an
# unrestricted-update event there. Nothing polls; between checks the scheduler
# does no work and the sensor is not read.

# %%
from drake_reach.mission import build_mission_diagram  # noqa: E402
from drake_reach.rendering import render_diagram  # noqa: E402

mission_diagram, blocks = build_mission_diagram(square, "safety-liveness", seed=0)
render_diagram(mission_diagram, FIGURES / "06_mission_diagram.svg", max_depth=1)
SAVED.append("06_mission_diagram.svg")
witnesses = blocks.scheduler.GetWitnessFunctions(
    blocks.scheduler.GetMyContextFromRoot(mission_diagram.CreateDefaultContext()))
print(f"the scheduler declares {len(witnesses)} witness function (the next check time)")
print("checks fired at (s):", np.round(flight.check_times, 2))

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
flights = {mode: simulate(square, mode, seed=0)
           for mode in ("open-loop", "safety", "safety-liveness", "periodic")}
figure, axes = plt.subplots(2, 2, figsize=(12, 11))
for axis, result in zip(axes.ravel(), flights.values()):
    plotting.draw_mission(axis, result, tubes=result.mode != "periodic")
    axis.legend(fontsize=6, loc="center")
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
# plan's tube has its own U: the injected noise plus 25% of that plan's lag
# bound, which depends on how hard the plan turns and on the commands before it.

# %%
figure, axis = plt.subplots(figsize=(9, 5))
plotting.draw_schedule(axis, flights["safety-liveness"])
axis.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.01, 0.5))
save(figure, "07_schedule.png")
intervals = np.diff(flights["safety-liveness"].check_times)
print(f"median interval between checks: {np.median(intervals):.2f} s, longest "
      f"{intervals.max():.2f} s")
radii = [float(np.sqrt(np.linalg.eigvalsh(record.input_shape)[-1]))
         for record in flights["safety-liveness"].records if record.tube is not None]
print("U radius of each check's tube (m/s^2):", np.round(radii, 3))

# %% [markdown]
# ## 8. What changes the number of checks
#
# Three knobs, one at a time, on the square in safety-liveness mode: the mean wind
# (the tube's wind bound grows with it), lambda_d, and the horizon T (the number
# of reach sets N grows with T so that dt stays 1/40 s). Two seeds each.

# %%
def checks(scenario, seeds=(0, 1)):
    return float(np.mean([simulate(scenario, "safety-liveness", seed=s).checks for s in seeds]))


sweeps = {
    "mean wind |d| (m/s)": [(w, square.replace(uncertainty={"wind": (w / 2**0.5,) * 2}))
                            for w in (0.0, 0.014, 0.028)],
    "lambda_d (m)": [(d, square.replace(schedule={"deviation": d}))
                     for d in (0.15, 0.25, 0.4)],
    "horizon T (s)": [(T, square.replace(schedule={"horizon": T, "reach_sets": int(40 * T)}))
                      for T in (1.0, 2.5, 5.0)],
}
figure, axes = plt.subplots(1, 3, figsize=(12, 3.4), sharey=True)
for axis, (name, cases) in zip(axes, sweeps.items()):
    values = [checks(scenario) for _, scenario in cases]
    axis.plot([x for x, _ in cases], values, "o-")
    axis.set_xlabel(name)
    print(name, dict(zip([x for x, _ in cases], values)))
axes[0].set_ylabel("checks (mean of 2 seeds)")
save(figure, "08_sweep.png")

# %% [markdown]
# More wind means faster-growing sets, so more checks, and replans that slow the
# mission down (between 0 and 0.014 m/s the difference is within what the seed
# changes); a wider corridor means fewer checks, until t_c or the goals set
# the pace; a short horizon adds "horizon" checks that the tube did not ask for,
# while beyond the ~2.5 s that a tube lasts a longer T changes nothing.
#
# Stronger wind is where this scheduler stops working (not plotted): at
# |d| = 0.04 m/s the square is still finished, with more checks and a longer
# mission; at 0.1 m/s (seed 0) the mission is aborted: the vehicle ends up a few
# centimetres from the last goal but cannot confirm it, and after 10 s without
# progress the scheduler gives up (`result.outcome_reason` says so). Finding out
# why is a good project.
#
# ## 9. Exercises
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
# 3. **Write your own wind source.** A Drake `LeafSystem` with one 2-vector output,
#    e.g. a gust that blows at (0.1, 0) m/s from t = 5 s to 8 s. Fly the cascade with
#    it (`fly_commands(..., wind_source=MyWind())`) and watch the drift. *Hint:*
#    copy the pattern of `drake_reach.wind.WindSource`. The tube is only as good as
#    its bounds: is your gust inside the ball `square.wind_bound_shape()` that the
#    tube assumes? If not, which step of the tutorial's argument breaks?
# 4. **Make t_c come first.** Move an obstacle closer to the first leg
#    (`square.replace(obstacles=np.array([[1.0, 0.1, 0.0], [2.1, 1.0, 0.0]]))`)
#    and find the first check whose reason is "collision". *Hint:*
#    `result.check_reasons`.
# 5. **Periodic at a lower rate.** What rate would the closed loop need to match
#    the self-triggered drift? *Hint:* `square.replace(schedule={"rate": 10.0})`
#    with mode "periodic"; compare `max_drift` and `checks`.
# 6. **Replay it in 3-D.** `drake-reach replay square --mode safety --out
#    flight.html` and open the file: watch the orange set grow between checks and
#    snap back at each one.
# 7. **Bound the lag instead of predicting it.** Fly
#    `bounded = square.replace(schedule={"cascade_lag": "bounded"})` in
#    "safety-liveness" and in "safety" and compare with the default: checks,
#    `mission_time`, `max_drift`, and the U radius of each check's tube
#    (`record.input_shape`) and its `record.decision.deviation_time`. First predict
#    the number of checks from step 5's bounded t_d. *Hint:* a bounded tube uses
#    the scenario's U only while the plan's certified lag (`record.lag_bound`,
#    1.25 L) fits in the 0.12 m/s^2 allowance; after a replan that turns harder,
#    U grows past 0.15 and t_d shrinks below step 5's. And the bounded plans are
#    computed on the plain double integrator, so the lag they ignore really pushes
#    the vehicle off the plan: which reading drifts further, and why is neither
#    less safe?
