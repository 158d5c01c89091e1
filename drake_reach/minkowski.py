"""External ellipsoidal bounds of Minkowski sums ``E(c_1, Q_1) (+) ... (+) E(c_K, Q_K)``.

The sum of ellipsoids is not an ellipsoid; the reach tube (Sec. IV-A) needs an
ellipsoid that contains it. Every bound here is a member of the family

    Q(alpha) = sum_i Q_i / alpha_i,   alpha_i > 0,  sum_i alpha_i = 1,       (F)

which for two summands is the familiar ``(1 + 1/p) Q_1 + (1 + p) Q_2`` with
``alpha_1 = p / (1 + p)``. Each member contains the sum: by Cauchy-Schwarz,
``sum_i sqrt(l^T Q_i l) = sum_i sqrt(alpha_i) sqrt(l^T Q_i l / alpha_i) <=
sqrt(l^T Q(alpha) l)`` for every direction ``l``, i.e. ``h_sum(l) <= h_Q(alpha)(l)``.

Closed forms: minimum (weighted) trace ``alpha_i ~ sqrt(tr(W Q_i))`` and the member
tight along a direction ``l`` (``alpha_i ~ sqrt(l^T Q_i l)``, the Ellipsoidal
Toolbox's ``minksum_ea``).

MathematicalProgram forms (S-procedure): with factors ``Q_i = L_i L_i^T`` and
``L = [L_1 ... L_K]``, the sum is ``{L z : |z_i| <= 1}`` and ``E(0, Q)`` contains
it if there are ``tau_i >= 0``, ``sum tau_i <= 1`` with

    [[diag(tau_i I), L^T], [L, Q]] >= 0        (a Schur complement of
                                                 Q >= sum_i Q_i / tau_i),

an LMI in (Q, tau) whose objective can be a (weighted) trace, or the largest
eigenvalue of a projection of Q ("radius"); for minimum volume the same condition
in ``P = Q^{-1}``, ``L^T P L <= diag(tau_i I)``, with
``AddMaximizeLogDeterminantCost(P)``. The LMI's feasible set is exactly (F) (plus
larger matrices), so for a positive definite weight the SDP's minimum trace is
attained only at the closed-form member, whatever the summands
(docs/reachability.md, section 3); "radius" and volume have no closed form.
An SDP answer satisfies its constraints only to solver tolerance, so
``outer_sum_sdp`` does not return the solver's Q: it re-derives the member of (F) for the solver's multipliers tau,
which contains the sum exactly (inflated by a relative rounding margin), and
reports how far the solver's Q falls short of it (the residual by which Q itself
would need inflating).
"""

from __future__ import annotations

import numpy as np

from drake_reach.ellipsoid import Ellipsoid
from drake_reach.validation import as_finite_array, as_shape_matrix

#: Relative margin added when inflating an SDP answer (rounding of the eigenvalue
#: check itself).
SOUNDNESS_MARGIN = 1e-12

OBJECTIVES = ("trace", "radius", "volume")


def _as_shapes(shapes) -> list[np.ndarray]:
    if isinstance(shapes, np.ndarray) and shapes.ndim == 3:
        shapes = list(shapes)
    try:
        shapes = list(shapes)
    except TypeError:
        raise ValueError(f"shapes must be a sequence of square matrices, got {shapes!r}") from None
    if not shapes:
        raise ValueError("shapes must hold at least one shape matrix, got none")
    result = [as_shape_matrix(f"shapes[{i}]", s) for i, s in enumerate(shapes)]
    size = result[0].shape[0]
    for i, s in enumerate(result):
        if s.shape[0] != size:
            raise ValueError(f"shapes[{i}] is {s.shape[0]}x{s.shape[0]}, expected {size}x{size}")
    return result


def _as_weight(weight, size):
    if weight is None:
        return np.eye(size)
    return as_shape_matrix("weight", weight, size)


def family_member(shapes, alphas) -> np.ndarray:
    """The member ``sum_i Q_i / alpha_i`` of family (F) (zero shapes are skipped).

    Args:
        shapes: K shape matrices (n, n).
        alphas: K positive weights summing to 1 (they are renormalized).
    """
    shapes = _as_shapes(shapes)
    alphas = as_finite_array("alphas", alphas, shape=(len(shapes),))
    if np.any(alphas <= 0):
        raise ValueError(f"alphas must be > 0, got {alphas}")
    return _family(shapes, alphas / np.sum(alphas))


def _family(shapes, alphas):
    total = np.zeros_like(shapes[0])
    for shape, alpha in zip(shapes, alphas):
        if alpha > 0:
            total = total + shape / alpha
    return 0.5 * (total + total.T)


def _alphas_from_scores(scores, shapes):
    """alpha_i proportional to sqrt(score_i); zero shapes get alpha 0 (skipped)."""
    nonzero = np.array([np.any(s != 0.0) for s in shapes])
    traces = np.array([np.trace(s) for s in shapes])
    # A nonzero shape the score ignores (e.g. no position part under a position
    # weight) still needs a positive alpha; the floor keeps the member finite.
    scores = np.where(nonzero, np.maximum(scores, 1e-12 * traces), 0.0)
    roots = np.sqrt(scores)
    if not np.any(roots > 0):
        return np.zeros(len(shapes))
    return roots / np.sum(roots)


def outer_sum_trace(shapes, weight=None) -> np.ndarray:
    """The member of (F) with minimum ``tr(W Q)`` (closed form).

    ``min sum_i t_i / alpha_i`` over the simplex, ``t_i = tr(W Q_i)``, is at
    ``alpha_i = sqrt(t_i) / sum_j sqrt(t_j)`` with value ``(sum_i sqrt(t_i))^2``.

    Args:
        shapes: K shape matrices (n, n).
        weight: PSD (n, n) weight W (default I: the plain trace). A weight on the
            position block makes the bound tightest where the decisions look.

    Returns:
        (n, n) shape matrix.
    """
    shapes = _as_shapes(shapes)
    weight = _as_weight(weight, shapes[0].shape[0])
    return _trace_member(shapes, weight)


def _trace_member(shapes, weight):
    scores = np.array([np.sum(weight * s) for s in shapes])
    alphas = _alphas_from_scores(scores, shapes)
    return _family(shapes, alphas)


def outer_sum_direction(shapes, direction) -> np.ndarray:
    """The member of (F) tight along ``direction`` l (``minksum_ea``):
    ``alpha_i ~ sqrt(l^T Q_i l)``, so ``h_Q(l) = sum_i h_Q_i(l)`` exactly."""
    shapes = _as_shapes(shapes)
    direction = as_finite_array("direction", direction, shape=(shapes[0].shape[0],))
    if not np.any(direction):
        raise ValueError("direction must be nonzero")
    scores = np.array([direction @ s @ direction for s in shapes])
    return _family(shapes, _alphas_from_scores(scores, shapes))


def _factor(shape):
    values, vectors = np.linalg.eigh(shape)
    keep = values > 1e-14 * max(values[-1], 0.0)
    return vectors[:, keep] * np.sqrt(values[keep])


def _tau_blocks(size, block_offsets):
    """The LMI coefficient of each tau_i: the identity on summand i's block of rows
    and columns ``block_offsets[i]:block_offsets[i + 1]``, zero elsewhere, (size, size)."""
    blocks = []
    for start, stop in zip(block_offsets[:-1], block_offsets[1:]):
        block = np.zeros((size, size))
        block[start:stop, start:stop] = np.eye(stop - start)
        blocks.append(block)
    return blocks


def _make_solver(solver):
    from pydrake.solvers import ClarabelSolver, ScsSolver
    if solver == "clarabel":
        return ClarabelSolver()
    if solver == "scs":
        return ScsSolver()
    raise ValueError(f"solver must be 'clarabel' or 'scs', got {solver!r}")


def outer_sum_sdp(shapes, objective: str = "trace", weight=None, solver: str = "clarabel",
                  return_info: bool = False):
    """An S-procedure outer bound of the Minkowski sum, by MathematicalProgram.

    Args:
        shapes: K shape matrices (n, n).
        objective: "trace" (minimum ``tr(W Q)``, LMI in (Q, tau)), "radius"
            (minimum largest eigenvalue of ``W Q W`` for a projection W, i.e. the
            largest semi-axis of the projection: what eq. 5's deviation test reads;
            a ``1e-6`` trace term keeps the rest of Q bounded) or "volume"
            (maximum ``log det P``, ``P = Q^{-1}``, needs a full-rank sum).
        weight: PSD weight W for "trace" (default I); for "radius" an orthogonal
            projection (default I: the largest semi-axis of Q).
        solver: "clarabel" (default) or "scs".
        return_info: also return a dict with the solver's tau, the raw Q, its
            shortfall ``inflation`` below the certified member (> 0 means the raw
            Q was not sound by that much), and the solver name.

    Returns:
        (n, n) sound shape matrix (and the info dict if asked).
    """
    shapes = _as_shapes(shapes)
    if objective not in OBJECTIVES:
        raise ValueError(f"objective must be one of {OBJECTIVES}, got {objective!r}")
    n = shapes[0].shape[0]
    weight = _as_weight(weight, n)
    if objective == "radius" and not np.allclose(weight @ weight, weight, atol=1e-12):
        raise ValueError(f"weight must be an orthogonal projection for 'radius', got {weight}")
    solver_instance = _make_solver(solver)
    active = [i for i, s in enumerate(shapes) if np.any(s != 0.0)]
    if not active:
        result = np.zeros((n, n))
        return (result, {"tau": np.zeros(len(shapes)), "raw": result, "inflation": 0.0,
                         "solver": solver}) if return_info else result
    # Balance the problem: the tube's shapes span many orders of magnitude (mm^2
    # positions next to (m/s)^2 velocities), while the solvers' tolerances are
    # absolute. A diagonal congruence keeps containment and maps the objective.
    total = sum(shapes[i] for i in active)
    diagonal = np.sqrt(np.maximum(np.diag(total), 1e-300))
    diagonal = np.where(np.diag(total) > 0, diagonal, 1.0)
    scale = 1.0 / diagonal
    scaled = [scale[:, None] * shapes[i] * scale[None, :] for i in active]
    factors = [_factor(0.5 * (s + s.T)) for s in scaled]
    if objective == "volume":
        prog, tau, read = _volume_program(factors, n)
    else:
        prog, tau, read = _trace_program(factors, n, objective, weight, diagonal, scaled)
    result = solver_instance.Solve(prog)
    if not result.is_success():
        raise RuntimeError(
            f"{solver} failed on the Minkowski-sum SDP: {result.get_solution_result()}")
    tau_value = np.clip(result.GetSolution(tau), 0.0, None)
    raw_scaled = read(result)
    raw = diagonal[:, None] * raw_scaled * diagonal[None, :]
    raw = 0.5 * (raw + raw.T)
    sound, inflation, full_tau = _certify(shapes, active, tau_value, raw)
    if return_info:
        return sound, {"tau": full_tau, "raw": raw, "inflation": inflation, "solver": solver}
    return sound


def _simplex_program(factors):
    """The program with tau on the simplex, and the S-procedure LMI's size data."""
    from pydrake.solvers import MathematicalProgram
    prog = MathematicalProgram()
    tau = prog.NewContinuousVariables(len(factors), "tau")
    prog.AddLinearConstraint(np.ones((1, len(factors))), [-np.inf], [1.0], tau)
    prog.AddBoundingBoxConstraint(0.0, 1.0, tau)
    ranks = [f.shape[1] for f in factors]
    return prog, tau, np.hstack(factors), np.cumsum([0] + ranks)


def _symmetric_coefficients(size, offset, n, transform=None):
    """The LMI coefficient of each entry Q[row, col] (row <= col) of a symmetric
    n x n variable placed at ``offset`` of a (size, size) matrix (optionally
    congruence-transformed there: ``T E T^T``)."""
    matrices = []
    for row in range(n):
        for col in range(row, n):
            entry = np.zeros((n, n))
            entry[row, col] = entry[col, row] = 1.0
            if transform is not None:
                entry = transform @ entry @ transform.T
            block = np.zeros((size, size))
            block[offset:offset + entry.shape[0], offset:offset + entry.shape[0]] = entry
            matrices.append(block)
    return matrices


def _trace_program(factors, n, objective, weight, diagonal, scaled):
    """min tr(W Q) (or the largest eigenvalue of W Q W, "radius") subject to
    [[diag(tau_i I), L^T], [L, Q]] >= 0, in the balanced coordinates."""
    prog, tau, L, block_offsets = _simplex_program(factors)
    r = L.shape[1]
    size = r + n
    Q = prog.NewSymmetricContinuousVariables(n, "Q")
    entries = [Q[row, col] for row in range(n) for col in range(row, n)]
    # [[diag(tau_i I), L^T], [L, Q]] >= 0, written as F0 + sum x_j F_j.
    F0 = np.zeros((size, size))
    F0[:r, r:] = L.T
    F0[r:, :r] = L
    prog.AddLinearMatrixInequalityConstraint(
        [F0, *_tau_blocks(size, block_offsets), *_symmetric_coefficients(size, r, n)],
        np.array(list(tau) + entries))
    if objective == "radius":
        # t I - V^T D Q_s D V >= 0 with V an orthonormal basis of W's range
        # (Q = D Q_s D in the caller's coordinates), and the trace of every block
        # kept small so the directions W ignores stay bounded.
        t = prog.NewContinuousVariables(1, "t")
        values, vectors = np.linalg.eigh(weight)
        basis = vectors[:, values > 0.5]
        transform = basis.T @ np.diag(diagonal)
        p = basis.shape[1]
        coefficients = [-block for block in _symmetric_coefficients(p, 0, n, transform)]
        prog.AddLinearMatrixInequalityConstraint(
            [np.zeros((p, p)), np.eye(p), *coefficients], np.array([t[0]] + entries))
        cost_weight = 1e-6 * np.eye(n) / max(float(np.trace(sum(scaled))), 1e-300)
        scale_t = 1.0 / max(float(np.linalg.eigvalsh(
            transform @ sum(scaled) @ transform.T)[-1]), 1e-300)
        prog.AddLinearCost(np.array([scale_t]), 0.0, t)
    else:
        cost_weight = diagonal[:, None] * weight * diagonal[None, :]
        # Normalize the objective to order one (the solvers' tolerances are
        # absolute): the trace of the plain sum is within a factor K of the optimum.
        cost_weight = cost_weight / max(float(np.sum(cost_weight * sum(scaled))), 1e-300)
    coefficients = [cost_weight[row, col] * (1.0 if row == col else 2.0)
                    for row in range(n) for col in range(row, n)]
    prog.AddLinearCost(np.array(coefficients), 0.0, np.array(entries))
    return prog, tau, lambda result: result.GetSolution(Q)


def _volume_program(factors, n):
    """max log det P subject to diag(tau_i I) - L^T P L >= 0 (P = Q^{-1})."""
    prog, tau, L, block_offsets = _simplex_program(factors)
    if np.linalg.matrix_rank(L) < n:
        raise ValueError("objective 'volume' needs a full-rank Minkowski sum; "
                         f"the summands span rank {np.linalg.matrix_rank(L)} < {n}")
    r = L.shape[1]
    P = prog.NewSymmetricContinuousVariables(n, "P")
    matrices = [np.zeros((r, r)), *_tau_blocks(r, block_offsets)]
    variables = list(tau)
    for row in range(n):
        for col in range(row, n):
            E = np.zeros((n, n))
            E[row, col] = E[col, row] = 1.0
            matrices.append(-(L.T @ E @ L))
            variables.append(P[row, col])
    prog.AddLinearMatrixInequalityConstraint(matrices, np.array(variables))
    prog.AddPositiveSemidefiniteConstraint(P)
    prog.AddMaximizeLogDeterminantCost(P)
    return prog, tau, lambda result: np.linalg.inv(result.GetSolution(P))


def _certify(shapes, active, tau_value, raw):
    """Makes an SDP answer sound without trusting the solver's Q.

    The solver's multipliers tau (clipped to > 0, renormalized onto the simplex)
    define the member ``sum_i Q_i / tau_i`` of (F), which contains the sum exactly
    (Cauchy-Schwarz, module doc); it is returned inflated by a relative rounding
    margin. The solver's own Q is checked against it: ``inflation`` reports how
    far Q falls short of the member (<= 0: Q was sound as returned) -- the residual
    by which Q would have to be inflated to be sound.
    """
    tau_value = np.maximum(tau_value, 1e-12 * max(np.max(tau_value), 1e-300))
    tau_value = tau_value / np.sum(tau_value)
    full_tau = np.zeros(len(shapes))
    full_tau[active] = tau_value
    member = _family([shapes[i] for i in active], tau_value)
    shortfall = -float(np.linalg.eigvalsh(raw - member)[0])
    sound = member * (1.0 + SOUNDNESS_MARGIN)
    return sound, shortfall, full_tau


def minkowski_outer(ellipsoids, method: str = "trace", weight=None, direction=None,
                    solver: str = "clarabel") -> Ellipsoid:
    """An outer ellipsoid of ``E_1 (+) ... (+) E_K`` (centers add).

    Args:
        ellipsoids: a sequence of ``Ellipsoid`` of one dimension.
        method: "trace" (closed-form minimum weighted trace), "direction"
            (closed form, tight along ``direction``), "sdp_trace" or "sdp_volume"
            (MathematicalProgram, see ``outer_sum_sdp``).
        weight: PSD weight for the trace objectives.
        direction: the direction for "direction".
        solver: SDP solver for the sdp methods.
    """
    ellipsoids = list(ellipsoids)
    if not ellipsoids or not all(isinstance(e, Ellipsoid) for e in ellipsoids):
        raise ValueError(f"ellipsoids must be a nonempty sequence of Ellipsoid, got {ellipsoids!r}")
    dims = {e.dim for e in ellipsoids}
    if len(dims) != 1:
        raise ValueError(f"ellipsoids must share one dimension, got {sorted(dims)}")
    shapes = [e.shape for e in ellipsoids]
    center = np.sum([e.center for e in ellipsoids], axis=0)
    if method == "trace":
        shape = outer_sum_trace(shapes, weight)
    elif method == "direction":
        if direction is None:
            raise ValueError("method 'direction' needs a direction")
        shape = outer_sum_direction(shapes, direction)
    elif method == "sdp_trace":
        shape = outer_sum_sdp(shapes, "trace", weight, solver)
    elif method == "sdp_volume":
        shape = outer_sum_sdp(shapes, "volume", None, solver)
    else:
        raise ValueError(
            "method must be 'trace', 'direction', 'sdp_trace' or 'sdp_volume', "
            f"got {method!r}")
    return Ellipsoid._trusted(center, shape)
