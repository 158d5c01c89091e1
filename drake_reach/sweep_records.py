"""The records of many flights: their comparable values, CSV files, per-group
statistics and the sweep figure (``experiments.fly`` makes the records;
``drake-reach sweep`` and ``analysis/`` read them).
"""

from __future__ import annotations

import csv
import json
import math
import os

import numpy as np

#: Record keys that measure the machine (wall times), not the flight: they differ
#: between two runs of the same job, on any executor.
TIMING_KEYS = ("compute_time_s", "wall_time_s", "real_time_factor")


def flight_values(record: dict) -> dict:
    """``record`` without the ``TIMING_KEYS``: what two runs of the same job share,
    comparable with ``==`` (NaN, e.g. t_c of a check without a tube, becomes the
    string "nan", since NaN != NaN)."""
    return {key: _comparable(value) for key, value in record.items()
            if key not in TIMING_KEYS}


def _comparable(value):
    if hasattr(value, "tolist"):
        value = value.tolist()
    if isinstance(value, float) and math.isnan(value):
        return "nan"
    if isinstance(value, (list, tuple)):
        return [_comparable(item) for item in value]
    return value


def _cell(value) -> str:
    if hasattr(value, "tolist"):
        value = value.tolist()
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else ("inf" if value > 0 else
                                                        "-inf" if value < 0 else "nan")
    if isinstance(value, (list, tuple, dict)):
        return json.dumps(value)
    return str(value)


def record_columns(records) -> list[str]:
    """Every key of ``records``, in first-seen order."""
    columns: dict = {}
    for record in records:
        for key in record:
            columns.setdefault(key, None)
    return list(columns)


def write_csv(records, path) -> None:
    """Writes ``records`` to ``path`` as CSV: one row per record, one column per
    key (``record_columns``); lists as JSON, non-finite floats as inf/nan, None
    and missing keys empty."""
    records = list(records)
    columns = record_columns(records)
    with open(path, "w", newline="", encoding="utf-8") as stream:
        writer = csv.writer(stream)
        writer.writerow(columns)
        for record in records:
            writer.writerow([_cell(record.get(key)) for key in columns])


def _read_cell(text: str):
    if text == "":
        return None
    if text in ("True", "False"):
        return text == "True"
    if text in ("inf", "-inf", "nan"):
        return float(text)
    try:
        return json.loads(text)
    except ValueError:
        return text


def read_csv(path) -> list[dict]:
    """The records ``write_csv`` wrote: numbers, booleans, lists and non-finite
    floats as they were; empty cells are left out of their record."""
    with open(path, newline="", encoding="utf-8") as stream:
        return [{key: value for key, value in ((key, _read_cell(text))
                                               for key, text in row.items())
                 if value is not None}
                for row in csv.DictReader(stream)]


def group_statistics(records, by, columns) -> list[dict]:
    """Mean, std, min and max of ``columns`` over the records of each group.

    Args:
        records: flight records (those with ``error`` are counted, not averaged).
        by: the keys that define a group (e.g. ``("mode", "uncertainty.wind")``).
        columns: the numeric keys to summarize (booleans count as 0/1).

    Returns:
        One dict per group, in first-seen order: the ``by`` values, ``flights``,
        ``failed``, and ``{column}_mean``, ``_std``, ``_min``, ``_max``.
    """
    groups: dict = {}
    for record in records:
        key = tuple(json.dumps(_plain(record.get(name))) for name in by)
        groups.setdefault(key, []).append(record)
    rows = []
    for members in groups.values():
        flown = [r for r in members if "error" not in r]
        row = {name: members[0].get(name) for name in by}
        row.update(flights=len(flown), failed=len(members) - len(flown))
        for column in columns:
            values = np.array([math.nan if r.get(column) is None else float(r[column])
                               for r in flown], dtype=float)
            for name, function in (("mean", np.mean), ("std", np.std), ("min", np.min),
                                   ("max", np.max)):
                row[f"{column}_{name}"] = float(function(values)) if len(values) else math.nan
        rows.append(row)
    return rows


def _plain(value):
    return value.tolist() if hasattr(value, "tolist") else value


#: The panels of ``plot_sweep``: record key, axis label, scale.
SWEEP_PANELS = (("checks", "state checks per flight", 1.0),
                ("max_drift_m", "max drift |p - p_tau| (cm)", 100.0),
                ("mission_time_s", "mission time (s)", 1.0))


def sweep_axis_value(value) -> float:
    """A swept value as a number on the plot's x axis: a scalar itself, a vector its
    Euclidean norm (``uncertainty.wind`` -> the wind speed)."""
    array = np.asarray(value, dtype=float)
    return float(array) if array.ndim == 0 else float(np.linalg.norm(array))


def plot_sweep(records, path, *, key: str, panels=SWEEP_PANELS, title: str | None = None,
               axes=None) -> None:
    """Draws each panel's record key against the swept ``key``: the mean over the
    seeds of each (mode, other swept values) group as a line, the seed spread
    (min to max) as a band, flights that did not reach the goal as open rings.

    Args:
        records: flight records of a sweep over ``key`` (``fly``).
        path: the figure file (.png, .svg, .pdf); None to draw into ``axes`` only.
        key: the swept dotted key on the x axis (a vector's norm, see
            ``sweep_axis_value``).
        panels: (record key, label, scale) per panel.
        title: the figure's title (default: the scenario and the key).
        axes: existing matplotlib axes, one per panel (then nothing is saved
            unless ``path`` is given).
    """
    import matplotlib

    if axes is None:
        matplotlib.use(os.environ.get("MPLBACKEND", "Agg"))
    from matplotlib import pyplot

    flown = [r for r in records if "error" not in r and key in r]
    if not flown:
        raise ValueError(f"no finished flight has the swept key {key!r}")
    others = [k for k in flown[0] if "." in k and k != key]
    figure = None
    if axes is None:
        figure, axes = pyplot.subplots(1, len(panels), figsize=(4.2 * len(panels), 3.6),
                                       layout="constrained")
    axes = np.atleast_1d(axes)
    groups: dict = {}
    for record in flown:
        label = record["mode"] + "".join(f", {k} = {record[k]}" for k in others)
        groups.setdefault(label, []).append(record)
    for index, (label, members) in enumerate(groups.items()):
        color = f"C{index}"
        xs = sorted({sweep_axis_value(r[key]) for r in members})
        for axis, (column, ylabel, scale) in zip(axes, panels):
            values = [[scale * float(r[column]) for r in members
                       if sweep_axis_value(r[key]) == x and r.get(column) is not None]
                      for x in xs]
            mean = [np.mean(v) if v else np.nan for v in values]
            axis.plot(xs, mean, "-o", color=color, markersize=4, label=label)
            axis.fill_between(xs, [min(v) if v else np.nan for v in values],
                              [max(v) if v else np.nan for v in values],
                              color=color, alpha=0.2, linewidth=0)
            missed = [(sweep_axis_value(r[key]), scale * float(r[column])) for r in members
                      if not r.get("goal_reached") and r.get(column) is not None]
            if missed:
                axis.scatter(*zip(*missed), s=40, facecolors="none", edgecolors=color,
                             linewidths=1.0)
            axis.set_xlabel(f"|{key}|" if np.ndim(members[0][key]) else key)
            axis.set_ylabel(ylabel)
            axis.grid(True, alpha=0.3)
    axes[0].legend(fontsize=7)
    if figure is not None:
        figure.suptitle(title or f"{flown[0]['scenario']}: sweep of {key} "
                        "(mean; band: seed min-max; rings: goal not reached)", fontsize=10)
    if path is not None:
        (figure or axes[0].figure).savefig(path, dpi=120)
    if figure is not None:
        pyplot.close(figure)
