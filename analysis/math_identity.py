"""Bit-identity of the reachability math across a code change.

``record OUT.pkl`` flies the built-in scenarios (safety-liveness, seed 0; square
also in safety and with seed 1) and keeps every call the scheduler makes into the
math (``reach_tube``, ``propagate_set``, ``predict_lag``, ``filter_state``,
``lag_error_bound``, ``next_check``) with a hash of its output. ``replay OUT.pkl`` feeds the same
arguments to the functions of the current tree and reports, per function, how
many outputs hash identically, and the largest difference of those that do not.
``decisions OUT.pkl`` rebuilds every recorded tube with the closed-form default
(``position_trace``; the flights recorded the SDP) and re-runs the decision that
followed it (``next_check``): how many decisions stay the same.

Whole flights cannot be compared against another branch while the scheduler
changes beside the math; the calls a flight made can.
"""

from __future__ import annotations

import hashlib
import pickle
import sys

import numpy as np

FLIGHTS = (("square", "safety-liveness", 0), ("square", "safety", 1),
           ("line", "safety-liveness", 0), ("experiment", "safety-liveness", 0),
           ("crossing", "safety-liveness", 0))
FUNCTIONS = ("reach_tube", "propagate_set", "predict_lag", "filter_state", "lag_error_bound",
             "next_check")


def _arrays(value):
    """The arrays that make up an output, in a fixed order."""
    from drake_reach.attitude_lag import PredictedLag
    from drake_reach.ellipsoid import Ellipsoid
    from drake_reach.reach_tube import ReachTube
    from drake_reach.scheduling import CheckDecision

    if isinstance(value, CheckDecision):
        return [np.array([np.nan if x is None else x for x in _decision(value)])]
    if isinstance(value, ReachTube):
        return [value.times, value.centers, value.shapes, value.interpolation_error]
    if isinstance(value, PredictedLag):
        return [value.offsets, value.step_means, value.step_bounds]
    if isinstance(value, Ellipsoid):
        return [value.center, value.shape]
    return [np.asarray(value)]


def _decision(value):
    return (value.next_time, value.collision_time, value.deviation_time)


def digest(value) -> str:
    hasher = hashlib.sha256()
    for array in _arrays(value):
        hasher.update(np.ascontiguousarray(array, dtype=float).tobytes())
    return hasher.hexdigest()


def _functions():
    import importlib

    attitude_lag = importlib.import_module("drake_reach.attitude_lag")
    scheduling = importlib.import_module("drake_reach.scheduling")
    importlib.import_module("drake_reach.reach_tube")
    # The package binds drake_reach.reach_tube to the function; the module is here:
    tubes = sys.modules["drake_reach.reach_tube"]
    return {"reach_tube": tubes.reach_tube, "propagate_set": tubes.propagate_set,
            "predict_lag": attitude_lag.predict_lag,
            "filter_state": attitude_lag.filter_state,
            "lag_error_bound": attitude_lag.lag_error_bound, "next_check": scheduling.next_check}


def record(path):
    import drake_reach.scheduler as scheduler
    from drake_reach.mission import simulate

    calls = []
    originals = _functions()

    def wrap(name):
        function = originals[name]

        def recorded(*args, **kwargs):
            result = function(*args, **kwargs)
            calls.append((name, args, kwargs, digest(result),
                          [np.array(a, dtype=float) for a in _arrays(result)]))
            return result
        return recorded

    for name in FUNCTIONS:
        setattr(scheduler, name, wrap(name))
    summaries = []
    for scenario, mode, seed in FLIGHTS:
        result = simulate(scenario, mode, seed)
        summaries.append((scenario, mode, seed, len(result.records)))
        print(scenario, mode, seed, "checks", len(result.records), "calls", len(calls),
              flush=True)
    with open(path, "wb") as stream:
        pickle.dump({"calls": calls, "flights": summaries}, stream)


def replay(path):
    with open(path, "rb") as stream:
        corpus = pickle.load(stream)
    functions = _functions()
    same = {name: 0 for name in FUNCTIONS}
    total = {name: 0 for name in FUNCTIONS}
    worst = {name: 0.0 for name in FUNCTIONS}
    for name, args, kwargs, expected, outputs in corpus["calls"]:
        result = functions[name](*args, **kwargs)
        total[name] += 1
        if digest(result) == expected:
            same[name] += 1
            continue
        for new, old in zip(_arrays(result), outputs):
            scale = max(float(np.max(np.abs(old), initial=0.0)), 1e-300)
            worst[name] = max(worst[name], float(np.max(np.abs(new - old), initial=0.0)) / scale)
    for name in FUNCTIONS:
        print(f"{name}: {same[name]} of {total[name]} outputs bit-identical; the others "
              f"differ by at most {worst[name]:.2e} of their largest entry")
    return same, total


def decisions(path, method="position_trace"):
    """Each recorded tube rebuilt with ``method`` and the decision that followed it
    re-run on it: how many decisions (next time, t_c, t_d, reason) stay the same,
    and how far the shapes move."""
    with open(path, "rb") as stream:
        corpus = pickle.load(stream)
    functions = _functions()
    same = total = 0
    worst = 0.0
    tube = None
    for name, args, kwargs, _, outputs in corpus["calls"]:
        if name == "reach_tube":
            changed = dict(kwargs, method=method)
            tube = functions["reach_tube"](*args, **changed)
            # The decisions read the position blocks only (the velocity blocks carry
            # a 1e-6 weight, which leaves the solver's answer loose there).
            old_blocks, new_blocks = outputs[2][1:, :2, :2], tube.shapes[1:, :2, :2]
            worst = max(worst, float(np.max(np.abs(new_blocks - old_blocks)
                                            / np.abs(old_blocks).max(axis=(1, 2))[:, None, None])))
        elif name == "next_check" and tube is not None:
            decision = functions["next_check"](tube, *args[1:], **kwargs)
            old = functions["next_check"](*args, **kwargs)
            total += 1
            same += (_decision(decision) == _decision(old) and decision.reason == old.reason)
            tube = None
    print(f"{method}: {same} of {total} decisions identical; position blocks within "
          f"{worst:.1e} of their largest entry")
    return same, total


if __name__ == "__main__":
    command, target = sys.argv[1], sys.argv[2]
    {"record": record, "replay": replay, "decisions": decisions}[command](target)
