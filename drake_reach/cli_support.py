"""Parts of the ``drake-reach`` command line that are not argument parsing: the
``--json`` keys for its help, the check of ``--set`` keys, the ``--vehicle`` and
``--model`` options, and a standard output that outlives its reader."""

from __future__ import annotations

import argparse
import os

#: The mission modes (issue 5, section 3) and what each one does.
MODES = {
    "open-loop": "one initial check, no replanning (Table I, row 1)",
    "safety": "self-triggered, t_{s+1} = t_c or T (Fig. 5(b))",
    "safety-liveness": "self-triggered by eq. 6: min(t_c, t_d, T) (Fig. 5(c))",
    "periodic": "closed loop, checks at schedule.rate (Fig. 5(d))",
}

#: What ``--plot`` may write.
PLOT_SUFFIXES = (".png", ".svg", ".pdf")

#: Exit status of ``simulate`` when the mission ended without reaching its goal
#: (outcome "aborted" or "time_limit"), hit an obstacle on the way, or broke a
#: promise (``broken_promises``); 2 is bad input, 0 the goal reached with the
#: promises kept.
MISSION_NOT_COMPLETED = 3


class UsageError(ValueError):
    """Bad command-line input: reported in one line, exit status 2."""


def integer_at_least(text: str, minimum: int) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer, got {text!r}") from None
    if value < minimum:
        raise argparse.ArgumentTypeError(f"must be >= {minimum}, got {value}")
    return value


def positive_integer(text: str) -> int:
    return integer_at_least(text, 1)


def seed_argument(text: str) -> int:
    return integer_at_least(text, 0)




def add_vehicle_arguments(parser) -> None:
    """``--vehicle`` and ``--model`` of the commands that fly (or draw) a mission."""
    from drake_reach.vehicle_model import BUILTIN_MODELS, DEFAULT_MODELS, VEHICLES

    parser.add_argument(
        "--vehicle", choices=VEHICLES, default="quadrotor", metavar="VEHICLE",
        help="the vehicle flown: quadrotor (the project's plant and cascade, default) or "
             "rotorpy (RotorPy's Hummingbird and its SE3Control; the extra: "
             "pip install -e \".[rotorpy]\"); rotorpy flies the model identified from it "
             f"({DEFAULT_MODELS['rotorpy']}) unless --model names another")
    parser.add_argument(
        "--model", metavar="MODEL",
        help="a model file (drake-reach identify's --out: a [model] table and optional "
             "[uncertainty] keys) whose keys replace the scenario's, or a built-in model ("
             + ", ".join(BUILTIN_MODELS) + ")")


def vehicle_scenario(scenario, arguments):
    """(the scenario flown, the model's source or None) for ``--vehicle`` and
    ``--model``; a missing RotorPy is a ``UsageError`` naming the extra."""
    from drake_reach.vehicle_model import DEFAULT_MODELS, read_model_file, with_model

    if arguments.vehicle == "rotorpy":
        from drake_reach.rotorpy_vehicle import import_rotorpy

        try:
            import_rotorpy()
        except ImportError:
            raise UsageError("--vehicle rotorpy needs RotorPy, an optional extra: "
                             "pip install -e \".[rotorpy]\"") from None
    model = arguments.model or DEFAULT_MODELS[arguments.vehicle]
    if model is None:
        return scenario, None
    return with_model(scenario, model), read_model_file(model)[1]


def vehicle_text(vehicle: str, model) -> str:
    """The line that says which vehicle flew with which model (``vehicle_scenario``'s
    source, None for the scenario's own ``[model]``)."""
    return f"vehicle {vehicle}, model {model or 'from the scenario'}"


def broken_promises(summary: dict) -> str:
    """What a flight that reached its goal promised and did not keep (Lemma 1's
    tube, and in safety-liveness the lambda_d corridor), with the flags raised,
    as one phrase; "" when it kept its promises."""
    broken = []
    if summary.get("tube_escapes"):
        broken.append(f"{summary['tube_escapes']} tube escapes")
    if summary.get("mode") == "safety-liveness" and summary.get("liveness_violations"):
        broken.append(f"{summary['liveness_violations']} excursions beyond lambda_d")
    if not broken:
        return ""
    return (f"{', '.join(broken)} (flagged in flight: {summary.get('assumption_violations') or 0}"
            f" assumption violations; in the log: {summary.get('input_bound_violations') or 0}"
            " steps with eta_u outside U)")


def mission_status(summary: dict) -> tuple[int, str]:
    """(exit status, the one stderr line's text or "") of ``simulate`` for a flight's
    summary: 0 when the goal was reached with no collision and no broken promise
    (``broken_promises``), else ``MISSION_NOT_COMPLETED``."""
    if summary.get("outcome", "goal") != "goal" or summary.get("collided"):
        reason = " ".join(str(summary.get("outcome_reason", "")).split())
        return MISSION_NOT_COMPLETED, f"mission {summary.get('outcome')}: {reason}"
    broken = broken_promises(summary)
    if broken:
        return (MISSION_NOT_COMPLETED,
                f"mission reached the goal but broke its promise: {broken}")
    return 0, ""


def summary_keys() -> tuple[tuple[str, ...], tuple[str, ...]]:
    """(keys ``MissionResult.summary()`` always writes, keys it writes only when
    they apply): ``results.SUMMARY_KEYS`` and ``CONDITIONAL_SUMMARY_KEYS``."""
    from drake_reach.results import CONDITIONAL_SUMMARY_KEYS, SUMMARY_KEYS

    return SUMMARY_KEYS, CONDITIONAL_SUMMARY_KEYS


def json_keys_text() -> str:
    """The ``--json`` keys as the help lists them."""
    always, sometimes = summary_keys()
    return ", ".join(always) + (f"; when they apply: {', '.join(sometimes)}" if sometimes
                                else "")


def check_set_keys(scenario, values: dict) -> None:
    """Fails on a ``--set`` key that names no scenario value, with a "did you mean"
    (``scenario.unknown_key_message``); the values are checked later, per job."""
    import dataclasses

    from drake_reach.scenario import unknown_key_message

    known = []
    for field in dataclasses.fields(scenario):
        value = getattr(scenario, field.name)
        known += ([f"{field.name}.{f.name}" for f in dataclasses.fields(value)]
                  if dataclasses.is_dataclass(value) else [field.name])
    for key, value in values.items():
        if key not in known:
            # A sweep's list: shown by its first value, as the per-job check would.
            shown = value[0] if isinstance(value, list) and value else value
            raise ValueError(f"--set: {unknown_key_message('', key, shown, known)}")


class ClosedPipeTolerant:
    """Standard output that, once its reader has gone (``| head``: EPIPE), points
    its descriptor at /dev/null and drops the rest, so the command's outcome and
    exit status do not depend on when the reader stopped."""

    def __init__(self, stream):
        self._stream = stream

    def _closed(self):
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, self._stream.fileno())
        os.close(devnull)

    def write(self, text):
        try:
            return self._stream.write(text)
        except BrokenPipeError:
            self._closed()
            return len(text)

    def flush(self):
        try:
            self._stream.flush()
        except BrokenPipeError:
            self._closed()

    def __getattr__(self, name):
        return getattr(self._stream, name)

