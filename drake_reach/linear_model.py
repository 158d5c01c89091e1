"""The high-level motion-planning model of the paper, eq. 3.

    x' = A x + B (u + eta_u) + G d,    y = C x + eta_x

with state ``x = [x, y, v_x, v_y]``, commanded acceleration ``u``, input noise
``eta_u``, wind ``d = [w_x, w_y]`` and sensor noise ``eta_x``. Beyond the paper, a
real vehicle's velocity damping (rotor and body drag) and the wind as a force
through it (``double_integrator(damping=, wind="force")``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from drake_reach.validation import as_finite_array, as_positive

#: How the wind d enters the model (``LinearModel.double_integrator``).
WIND_READINGS = ("drift", "force")


def expm(matrix: np.ndarray) -> np.ndarray:
    """Matrix exponential by scaling and squaring of a degree-18 Taylor series.

    After scaling, ``||M|| <= 1/2`` and the truncated tail is below ``1e-18``;
    numpy has no ``expm`` and the project does not depend on scipy for one call.
    """
    matrix = np.asarray(matrix, dtype=float)
    norm = np.linalg.norm(matrix, 1)
    squarings = max(0, int(np.ceil(np.log2(norm / 0.5)))) if norm > 0.5 else 0
    scaled = matrix / 2.0**squarings
    result = np.eye(matrix.shape[0])
    term = np.eye(matrix.shape[0])
    for order in range(1, 19):
        term = term @ scaled / order
        result = result + term
    for _ in range(squarings):
        result = result @ result
    return result


@dataclass(frozen=True, eq=False)
class LinearModel:
    """A continuous-time LTI model ``x' = A x + B (u + eta_u) + G d, y = C x + eta_x``.

    Args:
        A: (n, n) state matrix.
        B: (n, m) input matrix (commanded acceleration and its noise eta_u).
        G: (n, w) disturbance matrix (the wind d).
        C: (p, n) output matrix.
    """

    A: np.ndarray
    B: np.ndarray
    G: np.ndarray
    C: np.ndarray
    _key: bytes = field(init=False, repr=False)

    def __post_init__(self):
        A = as_finite_array("A", self.A, ndim=2)
        n = A.shape[0]
        if A.shape != (n, n):
            raise ValueError(f"A must be square, got shape {A.shape}")
        B = as_finite_array("B", self.B, shape=(n, -1))
        G = as_finite_array("G", self.G, shape=(n, -1))
        C = as_finite_array("C", self.C, shape=(-1, n))
        for name, value in (("A", A), ("B", B), ("G", G), ("C", C)):
            value.setflags(write=False)
            object.__setattr__(self, name, value)
        object.__setattr__(self, "_key", b"|".join(
            m.tobytes() + str(m.shape).encode() for m in (A, B, G, C)))

    @staticmethod
    def double_integrator(drag=(0.0, 0.0), damping=(0.0, 0.0),
                          wind: str = "drift") -> "LinearModel":
        """The paper's planar double integrator (eq. 3), with optional velocity damping.

        ``A = [[0, I], [0, -diag(c_x, c_y)]]`` (the paper's is undamped), ``B = [0; I]``
        and ``C = I``. The paper prints ``B = [I; I]``, which would let the commanded
        acceleration move the position directly and is not a double integrator.

        The wind d enters in one of two readings (docs/reachability.md, section 1):

        - ``"drift"`` (the paper's, ``G = [I; diag(k_x, k_y)]``): the wind velocity
          moves the position directly and adds an acceleration ``k d``;
        - ``"force"`` (``G = [0; diag(c_x, c_y)]``): air-relative drag,
          ``v' = u - c (v - d)``, so the wind acts only as the acceleration ``c d``
          through the damping (how RotorPy applies it).

        Args:
            drag: the drift reading's (k_x, k_y) in 1/s; must be zero with "force".
            damping: (c_x, c_y) >= 0 in 1/s, the rotor/body drag on the velocity
                (per axis); "force" needs one of them > 0.
            wind: "drift" or "force".
        """
        drag = as_finite_array("drag", drag, shape=(2,))
        damping = as_finite_array("damping", damping, shape=(2,))
        if np.any(damping < 0):
            raise ValueError(f"damping must be >= 0 on both axes, got {damping}")
        if wind not in WIND_READINGS:
            raise ValueError(f"wind must be one of {WIND_READINGS}, got {wind!r}")
        A = np.zeros((4, 4))
        A[0, 2] = A[1, 3] = 1.0
        # -0.0 would change the model's bytes (its cache key) for no damping.
        A[2:, 2:] = np.diag([-c if c else 0.0 for c in damping])
        B = np.vstack([np.zeros((2, 2)), np.eye(2)])
        if wind == "drift":
            G = np.vstack([np.eye(2), np.diag(drag)])
        else:
            if np.any(drag != 0):
                raise ValueError(f"drag must be (0, 0) with wind='force' (the wind acts "
                                 f"through damping there), got {drag}")
            if not np.any(damping > 0):
                raise ValueError(f"damping must be > 0 on an axis with wind='force' (the "
                                 f"wind acts only through it), got {damping}")
            G = np.vstack([np.zeros((2, 2)), np.diag(damping)])
        return LinearModel(A=A, B=B, G=G, C=np.eye(4))

    @property
    def num_states(self) -> int:
        return self.A.shape[0]

    @property
    def num_inputs(self) -> int:
        return self.B.shape[1]

    @property
    def num_disturbances(self) -> int:
        return self.G.shape[1]

    def __eq__(self, other):
        return isinstance(other, LinearModel) and self._key == other._key

    def __hash__(self):
        return hash(self._key)

    def discretize(self, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Exact zero-order-hold discretization over a step ``dt``.

        Returns ``(Ad, Bd, Gd)`` with ``Ad = e^{A dt}``, ``Bd = int_0^dt e^{A s} ds B``
        and ``Gd`` likewise, from one exponential of the augmented matrix
        ``[[A, B, G], [0, 0, 0]] dt``. This holds for any ``A``, not only the
        nilpotent one of the double integrator. The arrays are read-only and cached.
        """
        dt = as_positive("dt", dt)
        return _discretize(self, dt)


@lru_cache(maxsize=256)
def _discretize(model: LinearModel, dt: float):
    n, m, w = model.num_states, model.num_inputs, model.num_disturbances
    augmented = np.zeros((n + m + w, n + m + w))
    augmented[:n, :n] = model.A
    augmented[:n, n:n + m] = model.B
    augmented[:n, n + m:] = model.G
    exponential = expm(augmented * dt)
    parts = (exponential[:n, :n].copy(), exponential[:n, n:n + m].copy(),
             exponential[:n, n + m:].copy())
    for part in parts:
        part.setflags(write=False)
    return parts


def linear_response(transition, input_matrix, initial, inputs, rows: int | None = None):
    """The states z_0 .. z_N of ``z_{k+1} = M z_k + B u_k`` from ``z_0 = initial``.

    ``z_k = M^k z_0 + sum_{j<k} M^{k-1-j} B u_j``: the sum is a convolution of the
    impulse response ``M^i B`` with the inputs, one ``numpy.convolve`` per input
    and state entry whose response is not identically zero (the planar models
    here are axis-decoupled, so half of them are), where a loop over the steps
    would cost a few microseconds of Python per step. The powers are cached per
    (M, B) and grown as longer inputs come.

    Args:
        transition: (n, n) M.
        input_matrix: (n, m) B.
        initial: (n,) z_0.
        inputs: (N, m) u_0 .. u_{N-1}.
        rows: return only the first ``rows`` entries of the state (default all).

    Returns:
        (N + 1, rows) the states.
    """
    inputs = np.asarray(inputs, dtype=float)
    steps = len(inputs)
    transition = np.asarray(transition, dtype=float)
    input_matrix = np.asarray(input_matrix, dtype=float)
    rows = transition.shape[0] if rows is None else rows
    powers, impulse, pairs = _impulse_response(transition, input_matrix, rows, steps)
    states = powers[:steps + 1] @ np.asarray(initial, dtype=float)
    for i, c in pairs if steps else ():
        states[1:, i] += np.convolve(impulse[:steps, i, c], inputs[:, c])[:steps]
    return states


#: (M bytes, B bytes, rows) -> (powers, impulse response, nonzero pairs), grown on demand.
_responses: dict = {}


def _impulse_response(transition, input_matrix, rows: int, steps: int):
    key = (transition.tobytes(), transition.shape, input_matrix.tobytes(), rows)
    cached = _responses.get(key)
    if cached is not None and len(cached[1]) >= steps:
        return cached
    length = max(steps, 2 * len(cached[1]) if cached is not None else 256)
    n = transition.shape[0]
    full = np.empty((length + 1, n, n))
    full[0] = np.eye(n)
    for k in range(length):
        full[k + 1] = transition @ full[k]
    impulse = full[:length] @ input_matrix                 # M^i B, (L, n, m)
    pairs = tuple((i, c) for i in range(rows) for c in range(input_matrix.shape[1])
                  if np.any(impulse[:, i, c]))
    cached = (np.ascontiguousarray(full[:, :rows]), np.ascontiguousarray(impulse[:, :rows]),
              pairs)
    for array in cached[:2]:
        array.setflags(write=False)
    if len(_responses) > 32:
        _responses.clear()
    _responses[key] = cached
    return cached
