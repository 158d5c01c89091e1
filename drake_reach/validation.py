"""Argument checking shared by the library, the scenario loader and the systems.

Every check raises ``ValueError`` whose message names the argument (or scenario
field) and the offending value, so that a user reading one line of the CLI's
stderr knows what to fix.
"""

from __future__ import annotations

import dataclasses
import difflib
import functools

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
    except (TypeError, ValueError, OverflowError):
        # OverflowError: an integer beyond float range (TOML integers are unbounded).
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


def as_in_range(name: str, value, low: float, high: float, *, unit: str = "",
                why: str = "", allow_low: bool = True) -> float:
    """Returns ``value`` as a finite float in ``[low, high]`` (``(low, high]``
    without ``allow_low``); the message names ``name``, the bound with ``unit``
    and, when given, ``why`` (what makes it the bound)."""
    number = float(as_finite_array(name, value, shape=()))
    reason = f" ({why})" if why else ""
    if number < low or (number == low and not allow_low):
        bound = ">=" if allow_low else ">"
        raise ValueError(f"{name} must be {bound} {low:g}{unit}{reason}, got {number:g}")
    if number > high:
        raise ValueError(f"{name} must be at most {high:g}{unit}{reason}, got {number:g}")
    return number


def largest_radius(shape) -> float:
    """The largest semi-axis sqrt(lambda_max) of a PSD shape matrix (0 for a zero
    matrix); computed on the matrix scaled to norm 1, so that no square of a huge
    entry overflows."""
    shape = np.asarray(shape, dtype=float)
    scale = float(np.max(np.abs(shape))) if shape.size else 0.0
    if scale == 0.0:
        return 0.0
    return float(np.sqrt(max(float(np.linalg.eigvalsh(shape / scale)[-1]), 0.0) * scale))


# --- scenario fields: the checks shared by the scenario's config dataclasses -------


def is_number(value) -> bool:
    """A real number that is not a bool (``radius = true`` is a typo, not 1 m)."""
    return (isinstance(value, (int, float, np.integer, np.floating))
            and not isinstance(value, (bool, np.bool_)))


def is_numeric(value) -> bool:
    """A number or a (nested) list, tuple or numeric array of numbers."""
    if isinstance(value, np.ndarray):
        return value.dtype.kind in "iuf"
    if isinstance(value, (list, tuple)):
        return all(is_numeric(item) for item in value)
    return is_number(value)


def numeric(key: str, value):
    """Rejects anything but numbers and (nested) lists of numbers; np.array would
    otherwise turn ``"1.5"`` or ``true`` into a float silently."""
    if not is_numeric(value):
        raise ValueError(f"{key} must be a number or a list of numbers, got {_show(value)}")
    return value


def number(key: str, value):
    """Rejects anything but a single number (not a bool, not a list)."""
    if not is_number(value):
        raise ValueError(f"{key} must be a number, got {_show(value)}")
    return value


def read_only(array) -> np.ndarray:
    """A read-only float copy of ``array``."""
    array = np.array(array, dtype=float)
    array.setflags(write=False)
    return array


def text(key: str, value) -> str:
    """``value``, which must be a string."""
    if not isinstance(value, str):
        raise ValueError(f"{key} must be a string, got {_show(value)}")
    return value


def choice(key: str, value, choices) -> str:
    """``value``, which must be one of the strings ``choices``."""
    if not isinstance(value, str) or value not in choices:
        raise ValueError(f"{key} must be one of {', '.join(map(repr, choices))}, got "
                         f"{_show(value)}")
    return value


def did_you_mean(prefix: str, name, known) -> str:
    """``"did you mean <prefix><match>? "`` for a near miss of ``name`` among
    ``known``, or ``""``."""
    close = difflib.get_close_matches(str(name), tuple(known), n=1)
    return f"did you mean {prefix}{close[0]}? " if close else ""


def unknown_key_message(prefix: str, name, value, known) -> str:
    """``unknown key <prefix><name> = <value>``, with a "did you mean" for a near
    miss among ``known`` and the list of known keys."""
    known = tuple(known)
    hint = did_you_mean(prefix, name, known)
    return f"unknown key {prefix}{name} = {_show(value)} ({hint}known: {', '.join(known)})"


def keyword_checked(prefix: str):
    """Makes a config dataclass reject unknown and missing keys with the
    ValueError a TOML file gets (not Python's TypeError), so a scenario built or
    changed in code (``Scenario.replace``, ``dataclasses.replace``) is checked
    exactly like a file."""
    def decorate(cls):
        fields = [field for field in dataclasses.fields(cls) if field.init]
        names = tuple(field.name for field in fields)
        required = tuple(field.name for field in fields
                         if field.default is dataclasses.MISSING
                         and field.default_factory is dataclasses.MISSING)
        generated = cls.__init__

        @functools.wraps(generated)
        def __init__(self, *args, **kwargs):
            if len(args) > len(names):
                raise ValueError(f"{cls.__name__} takes at most {len(names)} values "
                                 f"({', '.join(names)}), got {len(args)}")
            for name, value in kwargs.items():
                if name not in names:
                    raise ValueError(unknown_key_message(prefix, name, value, names))
            given = set(names[:len(args)]) | set(kwargs)
            for name in required:
                if name not in given:
                    raise ValueError(f"missing required key {prefix}{name}")
            generated(self, *args, **kwargs)

        cls.__init__ = __init__
        return cls
    return decorate
