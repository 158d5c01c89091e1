"""Model files: the vehicle model a scenario flies with, kept apart from the mission.

A model file is a scenario fragment: a ``[model]`` table and, optionally, an
``[uncertainty]`` table, with the scenario file's keys (docs/scenarios.md).
``drake-reach identify LOG --out MODEL.toml`` writes one from a flight
(``identification.IdentifiedModel.toml_text``). ``with_model(scenario, MODEL)``
is the scenario with the file's keys in place of its own (keys the file leaves
out keep the scenario's values), as ``drake-reach simulate SCENARIO --model
MODEL.toml`` flies it; pasting the tables into the scenario file is the same.

The mission (goals, obstacles, the wind and noise bounds, the schedule) belongs to
the scenario, the model to the vehicle: one identified file serves every mission
the vehicle flies. ``BUILTIN_MODELS`` are shipped with the package:
``"rotorpy_hummingbird"``, identified from a 15 s RotorPy flight by
``analysis/identify_rotorpy.py``, is what ``--vehicle rotorpy`` flies by default.

Plain TOML and dataclasses: no systems framework.
"""

from __future__ import annotations

import importlib.resources
import os
import tomllib

#: The vehicles a mission flies (``mission.add_mission(vehicle=)``): the project's
#: quadrotor plant (eq. 2) with its PID cascade (Fig. 2), or RotorPy's Hummingbird
#: with its own SE3Control (``drake_reach.rotorpy_vehicle``, the ``rotorpy`` extra).
VEHICLES = ("quadrotor", "rotorpy")

#: The tables a model file may hold.
MODEL_TABLES = ("model", "uncertainty")

#: Model files shipped with the package (``drake_reach/models/NAME.toml``).
BUILTIN_MODELS = ("rotorpy_hummingbird",)

#: The model each vehicle of ``mission.VEHICLES`` flies when none is given; None:
#: the scenario's own ``[model]``.
DEFAULT_MODELS = {"quadrotor": None, "rotorpy": "rotorpy_hummingbird"}


def builtin_model_text(name: str) -> str:
    """The text of a built-in model file (``BUILTIN_MODELS``)."""
    if name not in BUILTIN_MODELS:
        raise ValueError(f"unknown built-in model {name!r} (built-ins: "
                         f"{', '.join(BUILTIN_MODELS)})")
    resource = importlib.resources.files("drake_reach") / "models" / f"{name}.toml"
    return resource.read_text(encoding="utf-8")


def read_model_file(model) -> tuple[dict, str]:
    """(tables, source) of a model file: a built-in name (``BUILTIN_MODELS``) or a
    path to a TOML file holding only ``MODEL_TABLES``.

    Raises:
        ValueError: naming the file, for a missing or unreadable file, invalid TOML,
            or a table that is not a model file's.
    """
    if not isinstance(model, (str, os.PathLike)):
        raise ValueError(f"model must be a built-in model name or a path, got {model!r}")
    text = os.fspath(model)
    if text in BUILTIN_MODELS:
        source, content = f"{text} (built-in model)", builtin_model_text(text)
    else:
        source = text
        try:
            with open(text, encoding="utf-8") as stream:
                content = stream.read(1_000_000)
        except FileNotFoundError:
            raise ValueError(f"model file {text} does not exist (built-in models: "
                             f"{', '.join(BUILTIN_MODELS)})") from None
        except (OSError, UnicodeDecodeError) as error:
            raise ValueError(f"cannot read model file {text}: {error}") from None
    try:
        tables = tomllib.loads(content)
    except tomllib.TOMLDecodeError as error:
        raise ValueError(f"{source}: not valid TOML: {' '.join(str(error).split())}") from None
    for name, value in tables.items():
        if name not in MODEL_TABLES or not isinstance(value, dict):
            raise ValueError(f"{source}: a model file holds only the tables "
                             f"{', '.join(f'[{t}]' for t in MODEL_TABLES)}, got {name!r}")
    if "model" not in tables:
        raise ValueError(f"{source}: a model file needs a [model] table")
    return tables, source


def with_model(scenario, model):
    """``scenario`` (a ``Scenario`` or a name/path) flown with the model file
    ``model`` (``read_model_file``): the file's keys replace the scenario's, checked
    as a scenario file's are (a ValueError names the file and the key)."""
    from drake_reach.scenario import load_scenario

    scenario = load_scenario(scenario)
    tables, source = read_model_file(model)
    try:
        return scenario.replace(**{name: dict(values) for name, values in tables.items()})
    except ValueError as error:
        raise ValueError(f"{source}: {' '.join(str(error).split())}") from None
