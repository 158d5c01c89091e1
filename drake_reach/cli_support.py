"""Parts of the ``drake-reach`` command line that are not argument parsing: the
``--json`` keys for its help, the check of ``--set`` keys, and a standard output
that outlives its reader."""

from __future__ import annotations

import argparse
import os
from pathlib import Path

#: The mission modes (issue 5, section 3) and what each one does.
MODES = {
    "open-loop": "one initial check, no replanning (Table I, row 1)",
    "safety": "self-triggered, t_{s+1} = t_c or T (Fig. 5(b))",
    "safety-liveness": "self-triggered by eq. 6: min(t_c, t_d, T) (Fig. 5(c))",
    "periodic": "closed loop, checks at schedule.rate (Fig. 5(d))",
}

#: What ``--plot`` may write.
PLOT_SUFFIXES = (".png", ".svg", ".pdf")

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

