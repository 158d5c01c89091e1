"""Mutated scenario files for the fuzz tests (a plain module: pytest puts tests/ on
sys.path): a built-in scenario with one value replaced by an extreme or wrongly
typed one, written back as TOML."""

from __future__ import annotations

import copy
import math
import random
import tomllib

from drake_reach.scenario import _builtin_directory, builtin_scenarios

#: The values each key is set to (``2**70`` overflows a TOML 64-bit integer on
#: purpose: ``tomllib`` reads it as a Python int).
EXTREMES = (0, -1, 1e-300, 1e300, math.nan, 2**70)
#: Values of the wrong type.
WRONG_TYPES = ("x", True, [1.0, 2.0], {"a": 1})
#: Keys every scenario may carry beyond its built-in file (the optional tables).
OPTIONAL_KEYS = (
    "vehicle.mass", "vehicle.inertia_scale", "vehicle.thrust_coefficient_scale",
    "vehicle.attitude_frequency", "vehicle.velocity_drag",
    "model.mass", "model.inertia_scale", "model.thrust_coefficient_scale",
    "model.attitude_frequency", "model.velocity_drag", "model.wind",
    "model.lag_damping", "model.lag_delay", "model.input_residual",
    "mission.jerk_limit", "mission.clearance",
    "faults.wind_scale", "faults.input_noise_scale", "faults.compute_overrun",
    "faults.adversarial", "faults.obstacle_speed_scale",
    "schedule.monitor", "schedule.cascade_lag", "schedule.stop_reserve",
    "schedule.sensing", "schedule.velocity_gain", "uncertainty.velocity_sensor",
)


def builtin_document(name: str) -> dict:
    """The parsed TOML of the built-in scenario ``name``."""
    return tomllib.loads((_builtin_directory() / f"{name}.toml").read_text(encoding="utf-8"))


def _format(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, list):
        return "[" + ", ".join(_format(item) for item in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{key} = {_format(item)}" for key, item in value.items()) + "}"
    raise TypeError(f"cannot write {value!r} as TOML")


def to_toml(document: dict) -> str:
    """``document`` (tables, arrays of tables and plain values) as TOML text."""
    lines = [f"{key} = {_format(value)}" for key, value in document.items()
             if not isinstance(value, dict) and not _is_table_array(value)]
    for key, value in document.items():
        if isinstance(value, dict):
            lines.append(f"\n[{key}]")
            lines += [f"{name} = {_format(item)}" for name, item in value.items()]
        elif _is_table_array(value):
            for table in value:
                lines.append(f"\n[[{key}]]")
                lines += [f"{name} = {_format(item)}" for name, item in table.items()]
    return "\n".join(lines) + "\n"


def _is_table_array(value) -> bool:
    return isinstance(value, list) and bool(value) and all(isinstance(v, dict) for v in value)


def keys_of(document: dict) -> list[str]:
    """The dotted keys of ``document``'s values (``obstacles.0.radius``), plus
    ``OPTIONAL_KEYS``, sorted."""
    keys = set(OPTIONAL_KEYS)
    for key, value in document.items():
        if isinstance(value, dict):
            keys.update(f"{key}.{name}" for name in value)
        elif _is_table_array(value):
            for index, table in enumerate(value):
                keys.update(f"{key}.{index}.{name}" for name in table)
        else:
            keys.add(key)
    if "obstacles" in document:
        keys.update(("obstacles.0.radius", "obstacles.0.velocity", "obstacles.0.velocity_bound"))
    return sorted(keys)


def mutated(document: dict, key: str, value, *, element: bool = False) -> dict:
    """A copy of ``document`` with ``key`` set to ``value`` (with ``element``,
    only the first number of a vector or matrix value)."""
    document = copy.deepcopy(document)
    *parents, last = key.split(".")
    table = document
    for parent in parents:
        table = table[int(parent)] if parent.isdigit() else table.setdefault(parent, {})
    if element and isinstance(table.get(last), list):
        target = table[last]
        while isinstance(target[0], list):
            target = target[0]
        target[0] = value
    else:
        table[last] = value
    return document


def all_mutations() -> list[tuple[str, str, object, bool]]:
    """Every (scenario, key, value, element) of the built-ins, in a fixed order."""
    cases = []
    for name in builtin_scenarios():
        document = builtin_document(name)
        for key in keys_of(document):
            for value in EXTREMES + WRONG_TYPES:
                cases.append((name, key, value, False))
            current = _lookup(document, key)
            if isinstance(current, list):
                for value in EXTREMES:
                    cases.append((name, key, value, True))
    return cases


def _lookup(document, key):
    table = document
    for part in key.split("."):
        if isinstance(table, list):
            table = table[int(part)] if int(part) < len(table) else None
        elif isinstance(table, dict):
            table = table.get(part)
        else:
            return None
    return table


def sample(count: int, seed: int = 20) -> list[tuple[str, str, object, bool]]:
    """``count`` mutations drawn without replacement with a fixed seed."""
    cases = all_mutations()
    return random.Random(seed).sample(cases, min(count, len(cases)))


def case_id(case) -> str:
    name, key, value, element = case
    return f"{name}:{key}{'[0]' if element else ''}={_format(value)}"


#: Modes a fuzzed scenario is flown in (a key of the periodic mode flies in it).
FUZZ_MODES = ("safety-liveness", "safety", "periodic", "open-loop")
#: CPU seconds a fuzzed command may take before it counts as hung.
CPU_BUDGET = 30.0


def mode_for(case, rng: random.Random) -> str:
    """The mode to fly ``case`` in: periodic for ``schedule.rate``, else drawn."""
    return "periodic" if case[1] == "schedule.rate" else rng.choice(FUZZ_MODES)


class Hung(Exception):
    """A fuzzed command ran past its CPU budget."""


def run_in_process(path, mode: str, json_path) -> dict:
    """Runs ``drake-reach simulate path --mode mode --json json_path`` through
    ``drake_reach.cli.main`` in this process and returns its status, its stdout
    and stderr, the warnings it raised and the CPU seconds it took; raises
    ``Hung`` past ``CPU_BUDGET`` (a process-time alarm, so a loaded machine does
    not make it fire early)."""
    import contextlib
    import io
    import signal
    import time
    import warnings

    from drake_reach import cli

    def hung(signum, frame):
        raise Hung(f"{path} ({mode}) ran past {CPU_BUDGET} s of CPU time")

    out, err = io.StringIO(), io.StringIO()
    previous = signal.signal(signal.SIGVTALRM, hung)
    signal.setitimer(signal.ITIMER_VIRTUAL, CPU_BUDGET)
    started = time.process_time()
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err), \
                warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            status = cli.main(["simulate", str(path), "--mode", mode, "--json", str(json_path)])
    finally:
        signal.setitimer(signal.ITIMER_VIRTUAL, 0.0)
        signal.signal(signal.SIGVTALRM, previous)
    return dict(status=status, stdout=out.getvalue(), stderr=err.getvalue(),
                warnings=[str(w.message) for w in caught
                          if issubclass(w.category, (RuntimeWarning, UserWarning))],
                cpu=time.process_time() - started)
