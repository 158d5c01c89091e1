"""Parts of the ``drake-reach`` command line that are not argument parsing: the
``--json`` keys for its help, the check of ``--set`` keys, and a standard output
that outlives its reader."""

from __future__ import annotations

import os
from pathlib import Path


def summary_keys() -> tuple[tuple[str, ...], tuple[str, ...]]:
    """(keys ``MissionResult.summary()`` always writes, keys it writes only when
    they apply), read from that method's source without importing it (``--help``
    loads no Drake), so the ``--json`` help cannot drift from what is written."""
    import ast
    import importlib.util

    for module in ("drake_reach.results", "drake_reach.mission"):
        spec = importlib.util.find_spec(module)
        tree = ast.parse(Path(spec.origin).read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            if isinstance(node, ast.ClassDef) and node.name == "MissionResult":
                (method,) = [item for item in node.body
                             if isinstance(item, ast.FunctionDef) and item.name == "summary"]
                conditional = {id(key) for branch in ast.walk(method)
                               if isinstance(branch, ast.IfExp) for key in ast.walk(branch)}
                keys = [key for dictionary in ast.walk(method)
                        if isinstance(dictionary, ast.Dict) for key in dictionary.keys
                        if isinstance(key, ast.Constant) and isinstance(key.value, str)]
                return (tuple(k.value for k in keys if id(k) not in conditional),
                        tuple(k.value for k in keys if id(k) in conditional))
    raise RuntimeError("MissionResult.summary not found")  # a broken library, not input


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

