"""When the MathematicalProgram SDP is the closed form, and what an SDP changes
where it is not (issue 23, item 4; docs/reachability.md, section 3).

1. Every built-in configuration (square, line, experiment, crossing: their model,
   dt, sensor set, U and wind ball) and 20 random anisotropic ones (per-axis drag
   or damping in either wind reading, elongated wind and input sets, x/y-different
   sensor noise): the tube of the default SDP (``sdp_position_trace``) against its
   closed form (``position_trace``). The theorem says they agree in every
   configuration; the table says how closely.
2. Anisotropic cases under the objective eq. 5 reads, the largest position
   semi-axis (``outer_sum_sdp(objective="radius")``, solved for the whole tube
   through its dual and checked against the SDP), and under the per-step minimum
   volume (``sdp_volume``): how much the semi-axes move, and t_d and t_c on a
   straight leg.

Writes analysis/results/sdp_objectives.md.

    python analysis/sdp_objectives.py
"""

from __future__ import annotations

import pathlib
import time

import numpy as np

from _report import write_report
from drake_reach.ellipsoid import Ellipsoid
from drake_reach.linear_model import LinearModel
from drake_reach.minkowski import outer_sum_sdp
from drake_reach.reach_tube import (POSITION_WEIGHT_FLOOR, ReachTube, reach_tube,
                                    step_noise_shapes)
from drake_reach.scenario import load_scenario
from drake_reach.scheduling import next_check

RESULTS = pathlib.Path(__file__).resolve().parent / "results" / "sdp_objectives.md"
BUILT_IN = ("square", "line", "experiment", "crossing")
#: A ball of the size the predicted-lag certificate gives U (noise + margin), m/s^2.
LAG_BALL = 0.055


def built_in_configurations():
    """(name, model, dt, steps, X_0, U, wind ball) of every built-in scenario, with
    the scenario's U and with the predicted-lag reading's ball."""
    for name in BUILT_IN:
        scenario = load_scenario(name)
        u = scenario.uncertainty
        model = LinearModel.double_integrator(drag=u.drag)
        wind = Ellipsoid(np.zeros(2), scenario.wind_bound_shape())
        for label, U in (("U", u.input), ("lag ball", LAG_BALL**2 * np.eye(2))):
            yield (f"{name} ({label})", model, scenario.dt, scenario.schedule.reach_sets,
                   np.asarray(u.sensor), np.asarray(U), wind)


def random_configuration(rng, steps=60):
    """An anisotropic configuration: per-axis drag or damping, elongated sets."""
    def ellipse(smallest, largest):
        angle = rng.uniform(0, np.pi)
        rotation = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
        return rotation @ np.diag(rng.uniform(smallest, largest, 2)**2) @ rotation.T
    if rng.random() < 0.5:
        model = LinearModel.double_integrator(drag=rng.uniform(0, 0.3, 2),
                                              damping=rng.uniform(0, 1, 2) * (rng.random() < 0.5))
    else:
        model = LinearModel.double_integrator(damping=rng.uniform(0.05, 1.0, 2), wind="force")
    sensor = np.diag(np.r_[rng.uniform(0.001, 0.05, 2), rng.uniform(0.001, 0.05, 2)]**2)
    return (model, rng.choice([1 / 40, 0.1]), steps, sensor, ellipse(0.01, 0.1),
            Ellipsoid(np.zeros(2), ellipse(0.005, 0.1)))


def compare_methods(model, dt, steps, sensor, U, wind):
    """The SDP tube against its closed form: (largest relative difference of the
    position semi-axes, largest and smallest (SDP - closed) / closed of the
    objective tr(W X_k) both minimize, SDP seconds, closed-form seconds)."""
    initial = Ellipsoid(np.zeros(model.num_states), sensor)
    inputs = np.zeros((steps, model.num_inputs))
    tubes, seconds = {}, {}
    for method in ("sdp_position_trace", "position_trace"):
        started = time.perf_counter()
        tubes[method] = reach_tube(model, initial, inputs, dt, U, wind, method=method)
        seconds[method] = time.perf_counter() - started
    sdp, closed = (tubes[m].shapes[1:] for m in ("sdp_position_trace", "position_trace"))
    axes = [np.sqrt(np.linalg.eigvalsh(s[:, :2, :2])) for s in (sdp, closed)]
    weight = np.diag(np.r_[1.0, 1.0, [POSITION_WEIGHT_FLOOR] * (model.num_states - 2)])
    objectives = [np.einsum("ij,kji->k", weight, s) for s in (sdp, closed)]
    gap = (objectives[0] - objectives[1]) / objectives[1]
    return (float(np.max(np.abs(axes[0] - axes[1]) / axes[1])), float(gap.max()),
            float(gap.min()), seconds["sdp_position_trace"], seconds["position_trace"])


# ----- the largest position semi-axis, for a whole tube ---------------------------

def tube_summands(model, dt, sensor, U, wind_shape, k):
    """The summands of X_k (module doc of reach_tube, step 3): the noise of every
    step m < k through Ad^m, and the initial set through Ad^k."""
    Ad = model.discretize(dt)[0]
    w_eta, w_d = step_noise_shapes(model, dt, U, wind_shape)
    summands, power = [], np.eye(model.num_states)
    for _ in range(k):
        summands += [power @ w @ power.T for w in (w_eta, w_d) if w is not None]
        power = Ad @ power
    summands.append(power @ sensor @ power.T)
    return np.array(summands)


def least_radius_member(summands):
    """The member of (F) with the least largest position semi-axis, through the
    dual ``max over Y >= 0, tr Y = 1 of (sum_i sqrt(tr(Y A_i)))^2`` (A_i the position
    blocks): Y = [[1 + p, q], [q, 1 - p]] / 2 over the unit disk, a concave
    function, by a polar grid refined five times. Returns (member, duality gap:
    the member's largest eigenvalue over the dual value, minus 1 -- it certifies
    how far from the optimum the member can be)."""
    A = summands[:, :2, :2]
    mean, half, off = (A[:, 0, 0] + A[:, 1, 1]) / 2, (A[:, 0, 0] - A[:, 1, 1]) / 2, A[:, 0, 1]

    def value(p, q):
        return np.sqrt(np.maximum(mean[None] + p[:, None] * half[None] + q[:, None] * off[None],
                                  0.0)).sum(axis=1)
    angles, radii = np.meshgrid(np.linspace(0, 2 * np.pi, 361), np.linspace(0, 1, 51))
    p, q = (radii * np.cos(angles)).ravel(), (radii * np.sin(angles)).ravel()
    best = int(np.argmax(value(p, q)))
    p0, q0 = p[best], q[best]
    for scale in (2e-2, 2e-3, 2e-4, 2e-5, 2e-6):
        dp, dq = (grid.ravel() for grid in np.meshgrid(*[np.linspace(-scale, scale, 21)] * 2))
        p, q = p0 + dp, q0 + dq
        inside = p**2 + q**2 <= 1.0
        p, q = p[inside], q[inside]
        best = int(np.argmax(value(p, q)))
        p0, q0 = p[best], q[best]
    dual = float(value(np.array([p0]), np.array([q0]))[0])**2
    scores = np.maximum(mean + p0 * half + q0 * off, 1e-12 * np.trace(A, axis1=1, axis2=2))
    alphas = np.sqrt(scores) / np.sum(np.sqrt(scores))
    member = np.einsum("kij,k->ij", summands, 1.0 / alphas)
    return member, float(np.linalg.eigvalsh(member[:2, :2])[-1]) / dual - 1.0


ANISOTROPIC = {
    "elongated wind ball: D = diag(0.1, 0.01)^2": dict(
        model=LinearModel.double_integrator((0.1, 0.1)), wind=np.diag([0.1, 0.01])**2),
    "per-axis damping (0.9, 0.05), force": dict(
        model=LinearModel.double_integrator(damping=(0.9, 0.05), wind="force"),
        wind=0.1**2 * np.eye(2)),
    "x/y sensor: 5 cm / 1 mm": dict(
        sensor=np.diag([0.05, 0.001, 0.05, 0.001])**2),
    "elongated U: diag(0.1, 0.02)^2": dict(U=np.diag([0.1, 0.02])**2,
                                           wind=0.01**2 * np.eye(2)),
}


def anisotropic_case(changes, dt=1 / 40, steps=200):
    base = dict(model=LinearModel.double_integrator((0.1, 0.1)), sensor=1e-4 * np.eye(4),
                U=0.06**2 * np.eye(2), wind=0.01**2 * np.eye(2))
    base.update(changes)
    return base["model"], dt, steps, base["sensor"], base["U"], base["wind"]


def leg_inputs(dt, steps):
    """A straight leg along x: accelerate for 1 s, then cruise at about 1.1 m/s."""
    times = dt * np.arange(steps)
    return np.stack([np.where(times < 1.0, 1.125 * np.sin(np.pi * times)**2, 0.0),
                     0.0 * times], axis=1)


def objective_study(model, dt, steps, sensor, U, wind_shape):
    """Semi-axes and decisions of the radius and volume members against the
    closed form: a dict of numbers for the report."""
    initial = Ellipsoid(np.zeros(4), sensor)
    inputs = leg_inputs(dt, steps)
    wind = Ellipsoid(np.zeros(2), wind_shape)
    closed = reach_tube(model, initial, inputs, dt, U, wind, method="position_trace")
    volume = reach_tube(model, initial, inputs, dt, U, wind, method="sdp_volume")
    shapes, gaps = np.array(closed.shapes), []
    for k in range(1, steps + 1):
        shapes[k], gap = least_radius_member(tube_summands(model, dt, sensor, U, wind_shape, k))
        gaps.append(gap)
    radius = ReachTube(closed.times, closed.centers, shapes, dt, closed.interpolation_error)
    check = {}
    for k in (5, 20):     # the dual against MathematicalProgram's own optimum
        sdp = outer_sum_sdp(list(tube_summands(model, dt, sensor, U, wind_shape, k)), "radius",
                            np.diag([1.0, 1.0, 0.0, 0.0]))
        check[k] = np.linalg.eigvalsh(shapes[k][:2, :2])[-1] / np.linalg.eigvalsh(
            sdp[:2, :2])[-1] - 1.0
    axes = {name: np.sqrt(np.linalg.eigvalsh(tube.shapes[1:, :2, :2]))
            for name, tube in (("closed", closed), ("radius", radius), ("volume", volume))}
    plan = closed.centers[:, :2]
    decisions = {}
    for name, tube in (("closed", closed), ("radius", radius), ("volume", volume)):
        decisions[name] = (
            [next_check(tube, plan, np.zeros((0, 2)), bound).deviation_time
             for bound in (0.1, 0.25)],
            [next_check(tube, plan, [obstacle], 10.0, liveness=False).collision_time
             for obstacle in ([1.2, 0.3, 0.0], [3.0, 0.0, 0.0])])
    return dict(axes=axes, decisions=decisions, gap=max(gaps), check=check)


def _seconds(value):
    return "-" if value is None else f"{value:.3f}"


def main():
    import os
    load = os.getloadavg()[0]
    lines = ["# The SDP and its closed form (issue 23, item 4)", "",
             "Generated by `python analysis/sdp_objectives.py`. The theorem behind the "
             "first table is in docs/reachability.md, section 3. Seconds: one cold "
             f"computation each, on {os.cpu_count()} cores at load {load:.1f} when "
             "the run started.", "",
             "## 1. `sdp_position_trace` against `position_trace`, whole tubes", "",
             "| configuration | position semi-axes, max rel. diff. | tr(W X_k): (SDP - closed) "
             "/ closed, min / max | SDP s | closed form s |", "|---|---|---|---|---|"]
    for name, *configuration in built_in_configurations():
        axes, high, low, sdp_time, closed_time = compare_methods(*configuration)
        lines.append(f"| {name} | {axes:.1e} | {low:.1e} / {high:.1e} | {sdp_time:.2f} | "
                     f"{closed_time:.3f} |")
    rng = np.random.default_rng(23)
    worst = [0.0, -np.inf, np.inf]
    for _ in range(20):
        axes, high, low, _, _ = compare_methods(*random_configuration(rng))
        worst = [max(worst[0], axes), max(worst[1], high), min(worst[2], low)]
    lines += [f"| 20 random anisotropic (worst) | {worst[0]:.1e} | {worst[2]:.1e} / "
              f"{worst[1]:.1e} | | |", "",
              "## 2. Objectives without a closed form, on anisotropic cases", "",
              "Straight leg along x (1 s of acceleration, then 1.1 m/s), dt = 1/40 s, "
              "200 sets, U = 0.06^2 I and a 0.01 m/s wind ball unless changed. Largest / "
              "smallest position semi-axis of the min-radius member (dual, gap below) and "
              "of the per-step min-volume SDP (`sdp_volume`), relative to the closed form, "
              "over the tube; t_d at lambda_d = 0.1 / 0.25 m; t_c for a point obstacle "
              "0.3 m beside the leg at x = 1.2 m / on it at x = 3 m.", "",
              "| case | radius: largest / smallest axis | volume: largest / smallest | "
              "t_d closed / radius / volume (s) | t_c closed / radius / volume (s) |",
              "|---|---|---|---|---|"]
    for name, changes in ANISOTROPIC.items():
        study = objective_study(*anisotropic_case(changes))
        axes, decisions = study["axes"], study["decisions"]
        ratio = {m: (axes[m][:, 1] / axes["closed"][:, 1], axes[m][:, 0] / axes["closed"][:, 0])
                 for m in ("radius", "volume")}
        cells = [f"{r[0].min():.3f}-{r[0].max():.3f} / {r[1].min():.3f}-{r[1].max():.3f}"
                 for r in (ratio["radius"], ratio["volume"])]
        td = [" / ".join(_seconds(decisions[m][0][i]) for m in ("closed", "radius", "volume"))
              for i in range(2)]
        tc = [" / ".join(_seconds(decisions[m][1][i]) for m in ("closed", "radius", "volume"))
              for i in range(2)]
        lines.append(f"| {name} | {cells[0]} | {cells[1]} | {td[0]}; {td[1]} | "
                     f"{tc[0]}; {tc[1]} |")
        lines.append(f"|   (dual gap <= {study['gap']:.1e}; dual / SDP - 1 at k = 5, 20: "
                     f"{study['check'][5]:.1e}, {study['check'][20]:.1e}) | | | | |")
    write_report(RESULTS, lines)


if __name__ == "__main__":
    main()
