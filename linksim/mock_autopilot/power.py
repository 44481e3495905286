"""The vehicle's propulsion power as the mock receives it: any ``power(airspeed) -> W``.

The mock has no power formula of its own. The formula's one home is
:func:`planner.model.propulsion_power` (docs/model.md §5), and :mod:`linksim.mock_autopilot` imports
nothing from :mod:`planner`, so the power model is passed in: in-process as any object with a
vectorized ``power(airspeed)`` method (:class:`PowerModel`), and to the mock process by its
command line, which the ``linksim autopilot`` entry point turns into the planner's function
(:mod:`linksim.flight.autopilot_vehicle`).

When nothing is passed, the vehicle draws :data:`DEFAULT_POWER`: the planner's ``exact``
rotary-wing power at the paper's default constants, *sampled* (power and slope at
evenly spaced speeds, ``default_power_curve.json``) and evaluated as a cubic Hermite
spline, so that no second copy of the formula exists. Between samples the spline is within
1e-9 of the formula relative to it (``tests/test_mavlink_vehicle.py`` checks the file against
the planner); beyond the last sample it continues along the last slope. Should the planner's
power model change, rewrite the file from it::

    python -c "import json; from linksim.flight.autopilot_vehicle import Propulsion, power_curve; \
    open('linksim/mock_autopilot/default_power_curve.json', 'w').write(json.dumps(power_curve(Propulsion())))"
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol

import numpy as np

DEFAULT_CURVE_FILE = Path(__file__).with_name("default_power_curve.json")


class PowerModel(Protocol):
    def power(self, airspeed) -> np.ndarray:
        """Propulsion power, W, at horizontal air speeds ``airspeed`` (m/s); vectorized."""


@dataclass(frozen=True)
class PowerCurve:
    """A power curve given by samples: ``speeds`` (m/s, ascending from 0), ``power`` (W) and
    ``slope`` (dP/dv, W per m/s) at each, a cubic Hermite spline in between."""

    speeds: tuple = field(repr=False)
    power_w: tuple = field(repr=False)
    slope: tuple = field(repr=False)
    name: str = "sampled"

    def __post_init__(self):
        v, p, d = (np.asarray(x, dtype=float) for x in (self.speeds, self.power_w, self.slope))
        if not (v.ndim == 1 and len(v) >= 2 and p.shape == v.shape and d.shape == v.shape):
            raise ValueError("a power curve needs two or more (speed, power, slope) samples")
        if v[0] != 0.0 or not np.all(np.diff(v) > 0):
            raise ValueError("power curve speeds must start at 0 and increase")
        if not (np.all(np.isfinite(p)) and np.all(np.isfinite(d)) and np.all(p >= 0)):
            raise ValueError("power curve values must be finite, powers >= 0")
        object.__setattr__(self, "_arrays", (v, p, d))

    def power(self, airspeed) -> np.ndarray:
        """Power, W, at air speeds ``airspeed`` (m/s, >= 0)."""
        v, p, d = self._arrays
        x = np.asarray(airspeed, dtype=float)
        i = np.clip(np.searchsorted(v, x, side="right") - 1, 0, len(v) - 2)
        h = v[i + 1] - v[i]
        t = np.clip((x - v[i]) / h, 0.0, 1.0)
        h00, h10 = (1 + 2 * t) * (1 - t) ** 2, t * (1 - t) ** 2
        h01, h11 = t * t * (3 - 2 * t), t * t * (t - 1)
        inside = h00 * p[i] + h10 * h * d[i] + h01 * p[i + 1] + h11 * h * d[i + 1]
        return np.where(x > v[-1], p[-1] + d[-1] * (x - v[-1]), inside)

    @classmethod
    def from_dict(cls, doc: dict) -> "PowerCurve":
        try:
            return cls(tuple(doc["speeds"]), tuple(doc["power_w"]), tuple(doc["slope"]),
                       str(doc.get("name", "sampled")))
        except (KeyError, TypeError) as err:
            raise ValueError(f"power curve: missing or malformed field {err}") from None

    @classmethod
    def load(cls, path) -> "PowerCurve":
        """Read a JSON curve in the form :meth:`from_dict` reads (ValueError with one line)."""
        try:
            doc = json.loads(Path(path).read_text(encoding="utf-8"))
        except (OSError, ValueError) as err:
            raise ValueError(f"power curve '{path}': cannot read ({err})") from None
        return cls.from_dict(doc)


DEFAULT_POWER = PowerCurve.load(DEFAULT_CURVE_FILE)

