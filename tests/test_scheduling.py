import math

import numpy as np
import pytest

import drake_reach.scheduling as scheduling
from drake_reach.ellipsoid import Ellipsoid
from drake_reach.linear_model import LinearModel
from drake_reach.reach_tube import reach_tube
from drake_reach.scheduling import (CheckDecision, closest_point_2d, farthest_distance_2d,
                                    next_check)
from helpers import (DT, random_workload, sampled_workload, signal_classes, simulate,
                     translating_disc)


# ----- analytic decisions -------------------------------------------------------------

def test_collision_time_head_on():
    tube = translating_disc()
    obstacle_x, obstacle_radius, vehicle_radius = 1.6123, 0.2, 0.05
    t_hit = (obstacle_x - 0.1 - obstacle_radius - vehicle_radius) / 1.0  # 1.2623 s
    decision = next_check(tube, tube.centers[:, :2], [[obstacle_x, 0.0, obstacle_radius]],
                          deviation_bound=10.0, vehicle_radius=vehicle_radius)
    expected = math.floor(t_hit / DT) * DT  # start of the step that contains t_hit
    assert decision.collision_time == pytest.approx(expected, abs=1e-12)
    assert decision.next_time == decision.collision_time and decision.reason == "collision"
    assert decision.deviation_time is None and not decision.forced
    assert decision.next_time <= t_hit < decision.next_time + DT


def test_collision_time_grazing():
    tube = translating_disc()
    obstacle = [2.0, 0.15, 0.1]
    reach = 0.1 + 0.1 + 0.02  # position radius + obstacle radius + vehicle radius
    t_hit = 2.0 - math.sqrt(reach**2 - 0.15**2)
    decision = next_check(tube, tube.centers[:, :2], [obstacle], 10.0, vehicle_radius=0.02)
    assert decision.collision_time == pytest.approx(math.floor(t_hit / DT) * DT, abs=1e-12)
    # Passing just outside the reach: no collision.
    miss = next_check(tube, tube.centers[:, :2], [[2.0, reach + 0.0101, 0.1]], 10.0,
                      vehicle_radius=0.02)
    assert miss.collision_time is None and miss.reason == "horizon"
    assert miss.next_time == pytest.approx(tube.times[-1])


def test_deviation_time_growing_disc():
    r0, sigma, bound = 0.05, 0.1, 0.2
    tube = translating_disc(position_radius=r0, velocity_spread=sigma)
    t_exit = math.sqrt(bound**2 - r0**2) / sigma  # 1.9365 s
    decision = next_check(tube, tube.centers[:, :2], np.zeros((0, 3)), bound)
    assert decision.deviation_time == pytest.approx(math.floor(t_exit / DT) * DT, abs=1e-12)
    assert decision.reason == "deviation" and decision.collision_time is None
    # A plan offset b from the centers: F_k = b + r_k exactly for a disc.
    offset = 0.03
    plan = tube.centers[:, :2] + [0.0, offset]
    t_exit = math.sqrt((bound - offset)**2 - r0**2) / sigma
    decision = next_check(tube, plan, np.zeros((0, 2)), bound)
    assert decision.deviation_time == pytest.approx(math.floor(t_exit / DT) * DT, abs=1e-12)
    # A plan acceleration bound a adds a dt^2 / 8 between samples.
    acceleration = 0.01 * 8 / DT**2
    t_exit = math.sqrt((bound - offset - 0.01)**2 - r0**2) / sigma
    decision = next_check(tube, plan, np.zeros((0, 2)), bound,
                          plan_acceleration_bound=acceleration)
    assert decision.deviation_time == pytest.approx(math.floor(t_exit / DT) * DT, abs=1e-12)
    off = next_check(tube, plan, np.zeros((0, 2)), bound, liveness=False)
    assert off.deviation_time is None and off.reason == "horizon"


def test_deviation_with_elongated_set_uses_exact_farthest_distance():
    # Position block diag(0.04, 0.0025) (semi-axes 0.2, 0.05), constant in time; a
    # plan offset along the minor axis: the hard case F^2 = l2 + b^2 l2 / (l2 - l1).
    model = LinearModel.double_integrator(drag=(0.0, 0.0))
    initial = Ellipsoid([0.0, 0.0, 1.0, 0.0], np.diag([0.04, 0.0025, 0.0, 0.0]))
    tube = reach_tube(model, initial, np.zeros((40, 2)), DT, 0.0)
    b = 0.02
    farthest = math.sqrt(0.04 + b * b * 0.04 / (0.04 - 0.0025))
    plan = tube.centers[:, :2] + [0.0, b]
    assert next_check(tube, plan, [], farthest * (1 + 1e-9)).reason == "horizon"
    decision = next_check(tube, plan, [], farthest * (1 - 1e-9))
    assert decision.forced and decision.next_time == tube.times[0]
    # The ball bound (b + 0.2) would have been wrong by 0.02 - 0.0008: the margin
    # between the exact value and the ball bound is safe.
    assert next_check(tube, plan, [], 0.5 * (farthest + b + 0.2)).reason == "horizon"


def test_forced_tie_and_horizon():
    tube = translating_disc(start_time=3.0)
    forced = next_check(tube, tube.centers[:, :2], [[0.05, 0.0]], 10.0)
    assert forced.forced and forced.reason == "collision"
    assert forced.next_time == forced.collision_time == pytest.approx(3.0)
    # Collision and deviation on the same step: the collision is reported.
    wide = translating_disc(position_radius=0.05, velocity_spread=0.1, start_time=3.0)
    t_exit = math.sqrt(0.2**2 - 0.05**2) / 0.1
    k = math.floor(t_exit / DT)
    x_hit = wide.centers[k + 1, 0] + math.sqrt(wide.shapes[k + 1, 0, 0]) - 1e-6
    tie = next_check(wide, wide.centers[:, :2], [[x_hit, 0.0]], 0.2)
    assert tie.collision_time == tie.deviation_time == pytest.approx(3.0 + k * DT)
    assert tie.reason == "collision"
    nothing = next_check(tube, tube.centers[:, :2], np.zeros((0, 2)), 10.0)
    assert nothing == CheckDecision(None, None, tube.times[-1], "horizon")
    points = next_check(tube, tube.centers[:, :2], [[1.5, 0.0]], 10.0)
    discs = next_check(tube, tube.centers[:, :2], [[1.5, 0.0, 0.0]], 10.0)
    assert points == discs


# ----- the fast path against a plain reference ----------------------------------------

def reference_decision(tube, plan, obstacles, deviation_bound, vehicle_radius):
    """The same bounds as next_check, evaluated step by step with Ellipsoid methods."""
    collision = deviation = None
    clearance = obstacles[:, 2] + vehicle_radius
    for k in range(len(tube) - 1):
        a, b = tube.position(k), tube.position(k + 1)
        delta = tube.interpolation_error[k]
        if deviation is None and max(a.max_distance(plan[k]), b.max_distance(
                plan[k + 1])) + delta > deviation_bound:
            deviation = k
        if collision is None:
            for o, r in zip(obstacles[:, :2], clearance):
                directions = [o - 0.5 * (a.center + b.center)]
                for e in (a, b):
                    directions.append(o - e.closest_point(o))
                best = -np.inf
                for l in directions:
                    if np.linalg.norm(l) == 0:
                        continue
                    l = l / np.linalg.norm(l)
                    best = max(best, min(l @ o - a.support(l), l @ o - b.support(l)))
                if a.distance(o) == 0 or b.distance(o) == 0 or best - delta <= r:
                    collision = k
                    break
    return collision, deviation


@pytest.mark.slow
def test_fast_path_matches_reference_and_batched_path(monkeypatch):
    rng = np.random.default_rng(30)
    outcomes = set()
    for trial in range(16):
        tube, plan, obstacles, bound, vehicle = random_workload(rng)
        decision = next_check(tube, plan, obstacles, bound, vehicle)
        collision, deviation = reference_decision(tube, plan, obstacles, bound, vehicle)
        got = (None if decision.collision_time is None else round(decision.collision_time / DT),
               None if decision.deviation_time is None else round(decision.deviation_time / DT))
        assert got == (collision, deviation), trial
        outcomes.add(decision.reason)
        # Batched tier (no scalar candidates) gives the same decision.
        monkeypatch.setattr(scheduling, "_SCALAR_CANDIDATES", 0)
        assert next_check(tube, plan, obstacles, bound, vehicle) == decision
        monkeypatch.setattr(scheduling, "_SCALAR_CANDIDATES", 6)
    assert outcomes >= {"collision", "deviation"}


def test_scalar_solvers_match_batched_solvers():
    rng = np.random.default_rng(31)
    for trial in range(400):
        values = np.sort(rng.random(2) * 10.0**rng.uniform(-4, 0, 2))
        if trial % 7 == 0:
            values[0] = 0.0  # a segment
        if trial % 11 == 0:
            values[1] = values[0]  # a disc
        e = Ellipsoid([0.0, 0.0], np.diag(values))
        a = rng.standard_normal(2) * 10.0**rng.uniform(-3, 0.5)
        if trial % 5 == 0:
            a[1] = 0.0  # on the minor axis: the hard case of the farthest point
        if trial % 13 == 0:
            a[:] = 0.0
        farthest = farthest_distance_2d(values[0], values[1], a[0], a[1])
        assert farthest == pytest.approx(e.max_distance(a), rel=1e-10, abs=1e-15)
        # An upper bound once the decisions' rounding slack is added.
        assert farthest * (1 + scheduling._ROUNDING) >= e.max_distance(a)
        if not e.contains(a, tol=0.0):
            closest = np.array(closest_point_2d(values[0], values[1], a[0], a[1]))
            np.testing.assert_allclose(closest, e.closest_point(a), rtol=1e-9, atol=1e-14)


# ----- Lemma 1 on sampled trajectories ------------------------------------------------


@pytest.mark.slow
def test_lemma_one_on_sampled_trajectories():
    """No sampled trajectory hits an obstacle or leaves the corridor at any
    sub-sample time of [t_s, next_time] (exact continuous simulation)."""
    steps, substeps = 80, 8
    model, inputs, initial, input_shape, disturbance, tube = sampled_workload(steps)
    plan = tube.centers[:, :2] + 0.01 * np.sin(np.arange(steps + 1) / 5)[:, None]
    obstacles = np.array([[1.2, 0.25, 0.1], [1.9, -0.4, 0.05], [0.6, -0.3, 0.0]])
    vehicle, bound = 0.05, 0.2
    decision = next_check(tube, plan, obstacles, bound, vehicle)
    assert decision.reason in ("collision", "deviation") and not decision.forced
    last = int(round((decision.next_time - tube.times[0]) / DT))
    rng = np.random.default_rng(32)
    # Adversarial trajectories pushed toward each obstacle and across the corridor
    # at the decision step, plus the random classes.
    directions, targets = [], []
    for o in obstacles[:, :2]:
        for k in (max(last - 2, 1), last, last + 1):
            away = o - tube.centers[k, :2]
            directions.append(away / np.linalg.norm(away))
            targets.append(k)
    angles = np.linspace(0, 2 * np.pi, 8, endpoint=False)
    directions += list(np.stack([np.cos(angles), np.sin(angles)], axis=1))
    targets += [last] * 8
    repeat = 300 // len(directions) + 1
    x0, eta, wind, _ = signal_classes(
        rng, model, initial, inputs, DT, substeps, input_shape, disturbance,
        per_class=len(directions) * repeat,
        adversarial_directions=np.repeat(directions, repeat, axis=0),
        adversarial_steps=np.repeat(targets, repeat))
    states = simulate(model, x0, inputs, DT, substeps, eta, wind)
    window = slice(0, last * substeps + 1)  # sub-grid times in [t_s, next_time]
    positions = states[:, window, :2]
    fine_times = np.arange(last * substeps + 1) / substeps
    plan_fine = np.stack([np.interp(fine_times, np.arange(steps + 1), plan[:, i])
                          for i in range(2)], axis=1)
    deviation = np.linalg.norm(positions - plan_fine[None], axis=2)
    clearance = np.min([np.linalg.norm(positions - o[:2], axis=2) - (o[2] + vehicle)
                        for o in obstacles], axis=0)
    print(f"\nLemma 1 check over [t_s, {decision.next_time:.3f}] ({decision.reason}): "
          f"{x0.shape[0]} trajectories, max deviation {deviation.max():.4f} <= {bound}, "
          f"min clearance {clearance.min():.4f} > 0")
    assert deviation.max() <= bound
    assert clearance.min() > 0.0
    # Not vacuous: the trajectories come close to the limit the decision guards.
    if decision.reason == "deviation":
        assert deviation.max() > 0.8 * bound
    else:
        assert clearance.min() < 0.2 * (obstacles[:, 2].max() + vehicle + bound)


# ----- bad arguments -------------------------------------------------------------------

@pytest.mark.parametrize("change, match", [
    (dict(tube="tube"), "tube"),
    (dict(plan=np.zeros((5, 2))), "plan"),
    (dict(plan=np.full((41, 2), np.nan)), "plan"),
    (dict(obstacles=np.zeros((3, 4))), "obstacles"),
    (dict(obstacles=[[1.0, 2.0, -0.5]]), "radii"),
    (dict(obstacles=[[1.0, np.nan]]), "obstacles"),
    (dict(deviation_bound=0.0), "deviation_bound"),
    (dict(deviation_bound=np.inf), "deviation_bound"),
    (dict(vehicle_radius=-0.1), "vehicle_radius"),
    (dict(liveness="yes"), "liveness"),
    (dict(plan_acceleration_bound=-1.0), "plan_acceleration_bound"),
])
def test_bad_arguments(change, match):
    tube = translating_disc(steps=40)
    arguments = dict(tube=tube, plan=tube.centers[:, :2], obstacles=[[1.0, 0.0, 0.1]],
                     deviation_bound=0.3)
    arguments.update(change)
    with pytest.raises(ValueError, match=match):
        next_check(**arguments)
