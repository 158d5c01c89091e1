"""The high-level motion-planning model of the paper, eq. 3.

    x' = A x + B (u + eta_u) + G d,    y = C x + eta_x

with state ``x = [x, y, v_x, v_y]``, commanded acceleration ``u``, input noise
``eta_u``, wind ``d = [w_x, w_y]`` and sensor noise ``eta_x``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from drake_reach.validation import as_finite_array, as_positive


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
    def double_integrator(drag=(0.0, 0.0)) -> "LinearModel":
        """The paper's planar double integrator (eq. 3).

        ``A`` and ``G = [I; diag(k_x, k_y)]`` and ``C = I`` are as printed. ``B`` is
        ``[0; I]``: the paper prints ``B = [I; I]``, which would let the commanded
        acceleration move the position directly and is not a double integrator.

        Args:
            drag: the drag parameters (k_x, k_y) in 1/s through which the wind
                velocity d adds an acceleration ``k d``.
        """
        drag = as_finite_array("drag", drag, shape=(2,))
        A = np.zeros((4, 4))
        A[0, 2] = A[1, 3] = 1.0
        B = np.vstack([np.zeros((2, 2)), np.eye(2)])
        G = np.vstack([np.eye(2), np.diag(drag)])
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
