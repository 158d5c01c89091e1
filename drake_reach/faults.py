"""The ``[faults]`` table of a scenario: fault injection and worst-case
disturbances, for testing what happens when the assumptions of Lemma 1 fail or are
pushed to their edge (docs/reliability.md, "Fault injection"). Read by the
mission's disturbance sources (``mission.disturbance_sources``, ``adversary``), the
compute clock (``timing.ComputeClock``) and the moving obstacles' source.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from drake_reach.validation import _show, as_in_range, as_positive, keyword_checked, number

#: Largest ``[faults]`` scale: a hundred times a declared bound is far beyond
#: what any tube certifies; larger values only overflow.
MAX_FAULT_SCALE = 100.0


@keyword_checked("faults.")
@dataclass(frozen=True)
class FaultsConfig:
    """Fault injection and worst-case disturbances (TOML table ``[faults]``), for
    testing what happens when the assumptions of Lemma 1 fail or are pushed to
    their edge. The defaults inject nothing.

    Args:
        wind_scale: the true wind blows at this multiple of the declared mean wind
            (and the gust bound's radius): above 1 the wind leaves the bound the
            tubes assume.
        input_noise_scale: the injected actuator noise at this multiple of its
            share of U (its radius).
        compute_overrun: seconds added to every real compute time t_r: a check
            then misses the deadline it was scheduled with.
        obstacle_speed_scale: the moving obstacles deviate from their nominal
            velocity by up to this multiple of their ``velocity_bound``: above 1
            they leave the bound the forecasts assume (the obstacle-side
            assumption monitor sees it).
        adversarial: worst-case disturbances instead of random ones (not a fault):
            the wind on the boundary of the bound the tubes assume and the
            actuator noise on the boundary of its share of U, pointed at the
            obstacle nearest the vehicle or in a random direction, switching at
            random times (``drake_reach.adversary``).
    """

    wind_scale: float = 1.0
    input_noise_scale: float = 1.0
    compute_overrun: float = 0.0
    adversarial: bool = False
    obstacle_speed_scale: float = 1.0

    def __post_init__(self):
        for key in ("wind_scale", "input_noise_scale", "obstacle_speed_scale"):
            object.__setattr__(self, key, as_in_range(
                f"faults.{key}", as_positive(f"faults.{key}", number(f"faults.{key}", getattr(self, key)),
                            allow_zero=True),
                0.0, MAX_FAULT_SCALE, why="far beyond what any tube certifies"))
        # At most the horizon: checked by the Scenario, which knows it.
        object.__setattr__(self, "compute_overrun", as_positive(
            "faults.compute_overrun", number("faults.compute_overrun", self.compute_overrun),
            allow_zero=True))
        if not isinstance(self.adversarial, (bool, np.bool_)):
            raise ValueError(f"faults.adversarial must be true or false, got "
                             f"{_show(self.adversarial)}")
        object.__setattr__(self, "adversarial", bool(self.adversarial))

    @property
    def injected(self) -> bool:
        """Whether any fault is injected (the assumptions of Lemma 1 may fail)."""
        return (self.wind_scale > 1.0 or self.input_noise_scale > 1.0
                or self.compute_overrun > 0.0 or self.obstacle_speed_scale > 1.0)
