"""Routes around obstacle discs: the polyline through the goals, and the detours
through a small visibility graph of octagons (``planning``, step 1 of its
docstring). Plain geometry on (n, 3) discs and required distances.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from drake_reach.trajectory import NoFeasibleTrajectoryError, PlanningError


#: Route points closer than this (m) are merged: a spline knot needs a positive length.
MERGE_DISTANCE = 1e-9


def legs_clear(points, discs, required, margin):
    """Whether every leg of the polyline keeps the route graph's edge distances."""
    if len(discs) == 0:
        return True
    spare = spare_distances(points, discs, required)
    return bool(np.all(segment_distances(points[:-1], points[1:], discs[:, :2])
                       >= edge_thresholds(spare[:-1], spare[1:], required, margin)))


def check_outside(name, points, discs, required, meaning):
    if len(discs) == 0:
        return
    distance = np.linalg.norm(points[:, None, :] - discs[None, :, :2], axis=2)
    inside = np.argwhere(distance < required[None, :])
    if len(inside):
        i, j = inside[0]
        where = f"{name}[{i}] = {points[i].tolist()}" if name == "goals" else (
            f"{name} {points[i].tolist()}")
        raise PlanningError(
            f"{where} is inside obstacle {j} {discs[j].tolist()}: distance "
            f"{distance[i, j]:.4g} m < required {required[j]:.4g} m ({meaning})")


def segment_distances(a, b, centers):
    """Distances (E, n) from each center to each segment a[e] -> b[e]."""
    direction = b - a
    length_squared = np.maximum(np.einsum("ij,ij->i", direction, direction), 1e-300)
    relative = centers[None, :, :] - a[:, None, :]
    s = np.einsum("enk,ek->en", relative, direction) / length_squared[:, None]
    np.clip(s, 0.0, 1.0, out=s)
    offset = relative - s[:, :, None] * direction[:, None, :]
    return np.sqrt(np.einsum("enk,enk->en", offset, offset))


def spare_distances(points, discs, required):
    """(P, n) distance of each point to each disc center minus R_j."""
    offset = points[:, None, :] - discs[None, :, :2]
    return np.sqrt(np.einsum("pnk,pnk->pn", offset, offset)) - required[None, :]


def edge_thresholds(spare_a, spare_b, required, margin):
    # An edge keeps R_j + margin/2, or less next to an end point that is itself
    # closer than that (a measured start close to a disc), but always > R_j.
    slack = np.minimum(np.minimum(spare_a, spare_b), margin)
    return required[None, :] + 0.5 * np.maximum(slack, 0.0)


def route(start, velocity, goals, discs, required, margin):
    """Route points (P, 2) and, per goal, the index of its route point."""
    ends = np.vstack([start, goals])
    lengths = np.linalg.norm(np.diff(ends, axis=0), axis=1)
    blocked = np.zeros(len(goals), dtype=bool)
    if len(discs):
        spare = spare_distances(ends, discs, required)
        clear = segment_distances(ends[:-1], ends[1:], discs[:, :2]) >= edge_thresholds(
            spare[:-1], spare[1:], required, margin)
        blocked = ~np.all(clear, axis=1)
    points = [start]
    goal_index = []
    for leg, goal in enumerate(goals):
        # A goal at the previous point is merged with it, except a first goal at a
        # moving start: the vehicle must loop back to it.
        moving = len(points) == 1 and np.any(velocity != 0.0)
        if lengths[leg] > MERGE_DISTANCE or moving:
            if blocked[leg]:
                points.extend(detour(points[-1], goal, discs, required, margin))
            points.append(goal)
        goal_index.append(len(points) - 1)
    if len(points) == 1:
        # At rest on the only goal: one constant segment, then the hover.
        points.append(start)
        goal_index = [1] * len(goals)
    return np.array(points), np.array(goal_index)


@lru_cache(maxsize=32)
def octagon_graph(disc_bytes, required_bytes, margin):
    """The route graph's fixed part, cached (obstacles rarely change between checks).

    Returns the vertices (V, 2) of the octagons around the grown discs that keep
    margin/2 from every disc, their spare distances (V, n), the all-pairs shortest
    free-path lengths between vertices (V, V) (inf if none) and the next vertex on
    each such path (V, V) (Floyd-Warshall).
    """
    discs = np.frombuffer(disc_bytes).reshape(-1, 3)
    required = np.frombuffer(required_bytes)
    # Flat sides facing +-x and +-y, so axis-aligned legs get symmetric detours.
    angles = np.pi / 8 + np.arange(8) * np.pi / 4
    radii = (required + margin) / np.cos(np.pi / 8)
    vertices = (discs[:, None, :2] + radii[:, None, None]
                * np.stack([np.cos(angles), np.sin(angles)], axis=1)[None]).reshape(-1, 2)
    spare = spare_distances(vertices, discs, required)
    keep = np.all(spare > 0.5 * margin, axis=1)
    vertices, spare = vertices[keep], spare[keep]
    count = len(vertices)
    distance = np.full((count, count), np.inf)
    np.fill_diagonal(distance, 0.0)
    if count > 1:
        i, j = np.triu_indices(count, k=1)
        free = np.all(segment_distances(vertices[i], vertices[j], discs[:, :2])
                      >= edge_thresholds(spare[i], spare[j], required, margin), axis=1)
        lengths = np.linalg.norm(vertices[i] - vertices[j], axis=1)
        distance[i[free], j[free]] = lengths[free]
        distance[j[free], i[free]] = lengths[free]
    following = np.tile(np.arange(count), (count, 1))
    for k in range(count):
        through = distance[:, k:k + 1] + distance[k:k + 1, :]
        better = through < distance
        distance = np.where(better, through, distance)
        following = np.where(better, following[:, k:k + 1], following)
    for value in (vertices, spare, distance, following):
        value.setflags(write=False)
    return vertices, spare, distance, following


def detour(p, q, discs, required, margin):
    """Intermediate route points of the shortest free path from p to q through
    the octagon vertices (the straight leg p -> q is known to be blocked)."""
    vertices, vertex_spare, distance, following = octagon_graph(
        discs.tobytes(), required.tobytes(), float(margin))
    count = len(vertices)
    reach = []
    for end in (p, q):
        ends = np.broadcast_to(end, (count, 2))
        end_spare = np.broadcast_to(spare_distances(end[None, :], discs, required),
                                    (count, len(discs)))
        free = np.all(segment_distances(ends, vertices, discs[:, :2])
                      >= edge_thresholds(end_spare, vertex_spare, required, margin), axis=1)
        reach.append(np.where(free, np.linalg.norm(vertices - end, axis=1), np.inf))
    total = reach[0][:, None] + distance + reach[1][None, :]
    best = int(np.argmin(total)) if count else 0
    if count == 0 or not np.isfinite(total.flat[best]):
        raise NoFeasibleTrajectoryError(
            f"no obstacle-free route from {p.tolist()} to {q.tolist()} around "
            f"obstacles {discs.tolist()} (required distances {required.tolist()})")
    first, last = divmod(best, count)
    path = [first]
    while path[-1] != last:
        path.append(int(following[path[-1], last]))
    return [vertices[k] for k in path]
