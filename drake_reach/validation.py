"""Argument checking shared by the library, the scenario loader and the systems.

Every check raises ``ValueError`` whose message names the argument (or scenario
field) and the offending value, so that a user reading one line of the CLI's
stderr knows what to fix.
"""

from __future__ import annotations

import numpy as np

#: Relative tolerance for symmetry and positive semidefiniteness of shape matrices:
#: an eigenvalue >= -PSD_TOLERANCE * max(1, |largest eigenvalue|) counts as zero.
PSD_TOLERANCE = 1e-10


def _show(value) -> str:
    text = np.array2string(np.asarray(value), precision=6, threshold=20) if (
        isinstance(value, np.ndarray)) else repr(value)
    return text if len(text) <= 120 else text[:117] + "..."


def as_finite_array(name: str, value, *, shape: tuple | None = None,
                    ndim: int | None = None) -> np.ndarray:
    """Returns ``value`` as a float array, checking that it is finite and, when given,
    that it has exactly ``shape`` (``-1`` matches any size) or ``ndim`` dimensions."""
    try:
        array = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be numeric, got {_show(value)}") from None
    if ndim is not None and array.ndim != ndim:
        raise ValueError(
            f"{name} must have {ndim} dimension(s), got shape {array.shape}: {_show(value)}")
    if shape is not None:
        if array.ndim != len(shape) or any(
                want not in (-1, got) for want, got in zip(shape, array.shape)):
            want_text = str(tuple("any" if s == -1 else s for s in shape)).replace("'", "")
            raise ValueError(
                f"{name} must have shape {want_text}, got {array.shape}: {_show(value)}")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name} must be finite (no NaN or inf), got {_show(value)}")
    return array


def as_shape_matrix(name: str, value, size: int | None = None) -> np.ndarray:
    """Returns a symmetric positive semidefinite shape matrix.

    A scalar ``s`` means ``s * I`` (``size`` is then required); a square matrix is
    checked for symmetry and for eigenvalues >= -PSD_TOLERANCE * scale. The result is
    exactly symmetric (averaged with its transpose).
    """
    array = as_finite_array(name, value)
    if array.ndim == 0:
        if size is None:
            raise ValueError(f"{name}: a scalar shape needs a known dimension")
        if array < 0:
            raise ValueError(f"{name} must be >= 0 (a scalar s means s*I), got {float(array)}")
        return float(array) * np.eye(size)
    if array.ndim != 2 or array.shape[0] != array.shape[1]:
        raise ValueError(f"{name} must be a square matrix, got shape {array.shape}")
    if size is not None and array.shape[0] != size:
        raise ValueError(f"{name} must be {size}x{size}, got {array.shape[0]}x{array.shape[1]}")
    scale = max(1.0, float(np.max(np.abs(array))))
    if np.max(np.abs(array - array.T)) > PSD_TOLERANCE * scale:
        raise ValueError(f"{name} must be symmetric, got {_show(array)}")
    array = 0.5 * (array + array.T)
    smallest = float(np.linalg.eigvalsh(array)[0]) if array.size else 0.0
    if smallest < -PSD_TOLERANCE * scale:
        raise ValueError(
            f"{name} must be positive semidefinite (smallest eigenvalue {smallest:.3g}), "
            f"got {_show(array)}")
    return array


def as_positive(name: str, value, *, allow_zero: bool = False) -> float:
    """Returns ``value`` as a finite float that is > 0 (or >= 0 with ``allow_zero``)."""
    number = float(as_finite_array(name, value, shape=()))
    if number < 0 or (number == 0 and not allow_zero):
        bound = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"{name} must be {bound}, got {number:g}")
    return number
