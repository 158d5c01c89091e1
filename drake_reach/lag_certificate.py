"""Per-plan certificates for the cascade's lag behind the commands (eta_u's budget).

eta_u of eq. 3 covers everything that makes the delivered acceleration differ from
the commanded one. Its largest part is the cascade's lag, which depends on the
commands themselves, so it is certified plan by plan from the commands
(``attitude_lag``: ``predict_lag``, ``lag_error_bound``) instead of being trusted from the
scenario: ``certify_lag`` gives each plan's tube the U its lag needs. The lag at a
seam depends on the commands held before it, so the policy keeps the last second
of them (``command_history``).
"""

from __future__ import annotations

import math

import numpy as np

from drake_reach.attitude_lag import (RESIDUAL_FLOOR, history_steps, lag_error_bound,
                                      predict_lag)
from drake_reach.segments import active_segment


def certify_lag(lag, tube, history: np.ndarray, inputs: np.ndarray, predict: bool = True):
    """(certified lag, U for the tube, predicted lag or None) for a plan flown
    after ``history``.

    eta_u's radius splits into the cascade's lag and the injected actuator
    noise. The certified lag is ``lag.margin`` times the linear bound
    (``attitude_lag.lag_error_bound``). "bounded": if it fits its allowance, the
    scenario's U is sound; otherwise the tube uses a ball whose radius covers it
    plus the noise. "predicted": the tube's centers follow the linear prediction
    (``attitude_lag.predict_lag``), and U is a ball covering the noise,
    ``(margin - 1)`` times the linear bound and ``attitude_lag.RESIDUAL_FLOOR``.
    ``predict=False`` gives the "bounded" answer whatever the lag model (for
    plans whose online simulation did not fly the lag).

    Args:
        lag: the ``settings.LagSettings``.
        tube: the ``settings.TubeSettings`` (model, dt, U, the radius rounding).
    """
    if lag.model is None:
        return None, tube.input_shape, None
    if lag.predicted and predict:
        predicted = predict_lag(tube.model, tube.dt, history, inputs, lag.model)
        linear = float(predicted.step_bounds.max())
        residual = (lag.margin - 1.0) * linear + RESIDUAL_FLOOR
        return (lag.margin * linear,
                tube.input_ball(residual + lag.injected_noise_radius), predicted)
    commands = np.vstack([history, inputs])
    bound = lag.margin * float(lag_error_bound(commands, tube.dt, lag.model)
                               [len(history):].max())
    if bound <= lag.allowance:
        return bound, tube.input_shape, None
    return bound, tube.input_ball(bound + lag.injected_noise_radius), None


def unpredicted_shape(record) -> np.ndarray:
    """The U that bounds eta_u under ``record``'s plan without the lag prediction
    (for propagations that do not follow it): the tube's ball grown by the whole
    certified lag."""
    if record.predicted_lag is None:
        return record.input_shape
    radius = math.sqrt(float(np.linalg.eigvalsh(record.input_shape)[-1]))
    return (radius + record.lag_bound)**2 * np.eye(len(record.input_shape))


def command_history(segments, history: np.ndarray, last_start: float | None,
                    plan_start: float, dt: float, lag=None) -> np.ndarray:
    """The commands held before ``plan_start`` that the lag still remembers
    (``attitude_lag.history_steps``: a second, 40 steps at 40 Hz, for the cascade):
    ``history`` (held before the last flown plan's start ``last_start``) and what
    ``segments`` hold from ``last_start`` up to ``plan_start``.

    Older steps do not matter (g(1 s) < 1e-7 for the cascade; counting the first
    kept step from zero over-estimates, which is safe). ``lag``: the
    ``attitude_lag.LagModel`` (None: the last second).
    """
    count = math.ceil(1.0 / dt) if lag is None else history_steps(dt, lag)
    if not segments or last_start is None:
        return np.zeros((0, 2))
    steps = round((plan_start - last_start) / dt)
    played = np.array([active_segment(segments, last_start + k * dt).input_at(
        last_start + k * dt) for k in range(steps)]).reshape(-1, 2)
    return np.vstack([history, played])[-count:]


def commanded(segments, plan_start: float, dt: float) -> np.ndarray:
    """The acceleration commanded just before ``plan_start`` (zero at hover).

    The new plan starts from it, so the command has no step at the seam: the
    cascade's lag turns any step into tracking error that eta_u must cover.
    """
    segment = active_segment(segments, plan_start - dt)
    return np.zeros(2) if segment is None else segment.input_at(plan_start - dt)
