"""The scenario: every physical and algorithmic input of a plan, typed and validated.

Defaults are the paper's Table 2 read as docs/model.md §1, §5 and §7 say. All values are
SI and linear (W, m, s, Hz) unless a key ends in ``_dB``; the ``_dB`` spellings are accepted on
input only and resolved to the linear key.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Literal, Mapping, Sequence

import numpy as np
from pydantic import BaseModel, ConfigDict, ValidationError, field_validator, model_validator

from foundation.io import read_text_file
from foundation.strict_parsing import loads_toml
from foundation.validation import maximum_validator, minimum_validator, open_unit_interval

Point = tuple[float, float]

#: Input-only decibel spellings and the linear key each one sets.
DB_ALIASES = {"sigma2_dB": "sigma2", "beta0_dB": "beta0", "psi_dB": "psi"}


#: Smallest value of the keys bounded below (error radii m, slot counts; noise, gains and powers
#: within the range the solver is validated for).
MINIMUM = {"r_W": 0, "r_E": 0, "r_R": 0, "N1": 1, "N2": 1, "sigma2": 1e-30, "beta0": 1e-30, "psi": 1e-30,
           "P_S_max": 1e-6, "P_R_max": 1e-6, "P_J_max": 1e-6, "a_max": 1e-2}

#: Largest value of each key the solver is validated for (SI units; a value beyond is refused at
#: validation, naming the key, rather than failing inside a solve): slot counts, a flight period of
#: about a day, a path-loss exponent of 10, dB quantities within ±300 dB, ...
MAXIMUM = {"N1": 1000, "N2": 1000, "T": 1e5, "H": 1e4, "V_max": 1e3, "a_max": 1e3, "eta": 10.0,
           "B": 1e12, "sigma2": 1e30, "beta0": 1e30, "psi": 1e30, "P_S_max": 1e4, "P_R_max": 1e4,
           "P_J_max": 1e4, "r_W": 1e4, "r_E": 1e4, "r_R": 1e4, "xi": 1e6, "P0": 1e4, "P1": 1e4,
           "U_tip": 1e3, "v0": 100.0, "d0": 10.0, "rho": 10.0, "s": 1.0, "A": 100.0}

#: Largest |coordinate| of a node position, m.
COORDINATE_MAX = 1e6

#: Range of a value given in dB (``sigma2_dB``, ...): 10^(±30) in linear terms.
DB_RANGE = 300.0


class ScenarioError(ValueError):
    """A scenario input is invalid. ``str(err)`` is one line naming the key and the problem."""


class Scenario(BaseModel):
    """A validated, immutable scenario (docs/model.md §1, §5, §7)."""

    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False, strict=True)

    # geometry (m), docs/model.md §1
    q_I: Point = (0.0, 350.0)
    q_F: Point = (700.0, 350.0)
    q_S: Point = (200.0, 500.0)
    q_D: Point = (500.0, 200.0)
    q_W: Point = (350.0, 450.0)  # estimated warden position  q̂_W
    q_E: Point = (350.0, 200.0)  # estimated eavesdropper position  q̂_E
    r_W: float = 15.0
    r_E: float = 15.0
    # relay position error (m): the flown relay is anywhere within r_R of its planned waypoint in
    # every slot (its own tracking and navigation error); 0 = the paper (docs/model.md §13)
    r_R: float = 0.0
    H: float = 75.0
    # radio
    sigma2: float = 1e-12  # W  (-120 dBW)
    P_S_max: float = 1.0  # W
    P_R_max: float = 1.0  # W
    P_J_max: float = 1.0  # W, P̂ of the uniform jammer P_J ~ U[0, P̂]
    beta0: float = 1e-3  # -30 dB
    eta: float = 2.1  # S->W path-loss exponent (Table 2's "ζ")
    eps: float = 0.01  # covertness tolerance ε (what the plan claims and the verifier checks)
    # certification margin m: design against ε(1 - m) so a finite Monte-Carlo check can decide
    covert_margin: float = 0.0
    # mean: the paper's mean-channel DEP >= 1 - ε; outage: per fading block, DEP >= 1 - ε with
    # probability >= 1 - outage_max against a warden that knows the block fading
    covert_criterion: Literal["mean", "outage"] = "mean"
    outage_max: float | None = None  # δ of the outage criterion (required with it, unused otherwise)
    B: float = 1e6  # Hz
    psi: float = 1e-13  # residual self-interference level ψ (-130 dB)
    jam_in_rate: Literal["peak", "mean"] = "peak"  # P̄_J in R1^sec: P̂ or P̂/2
    # flight and discretization
    V_max: float = 50.0  # m/s
    # horizontal acceleration limit between consecutive segments (m/s²); None = unlimited, the
    # paper as published. 5 m/s² is PX4's default MPC_ACC_HOR_MAX: without it the paper's
    # plans ask for ~40 m/s² turns that no multicopter (nor our mock autopilot) can fly.
    a_max: float | None = 5.0
    # mean wind (m/s, plan frame: x east, y north): propulsion power is taken at the air speed
    # |v - wind| (docs/model.md §14); (0, 0) = still air, the paper
    wind: Point = (0.0, 0.0)
    T: float = 100.0  # s
    N1: int = 50
    N2: int = 50
    # algorithm
    xi: float = 0.01  # Dinkelbach/AO tolerance ξ̂ on φ (bit/s/J)
    energy_model: Literal["paper", "exact"] = "paper"
    # rotary-wing propulsion (Zeng, Xu, Zhang 2019), docs/model.md §5
    P0: float = 79.8563  # W, blade profile power in hover
    P1: float = 88.6279  # W, induced power in hover
    U_tip: float = 120.0  # m/s
    v0: float = 4.03  # m/s, mean rotor induced velocity in hover
    d0: float = 0.6  # fuselage drag ratio
    rho: float = 1.225  # kg/m^3
    s: float = 0.05  # rotor solidity
    A: float = 0.503  # m^2, rotor disc area

    # ---------------------------------------------------------------- field checks
    @field_validator("sigma2", "P_S_max", "P_R_max", "P_J_max", "beta0", "B", "psi", "H",
                     "V_max", "T", "P0", "P1", "U_tip", "v0", "d0", "rho", "s", "A", "xi", "eta")
    @classmethod
    def _positive(cls, value: float) -> float:
        if not value > 0:
            raise ValueError(f"must be > 0, got {value!r}")
        return value

    @field_validator("a_max", mode="before")
    @classmethod
    def _unlimited(cls, value):
        unlimited = isinstance(value, str) and value.strip().lower() in ("none", "inf", "unlimited")
        if unlimited or value == math.inf:
            return None
        return value

    @field_validator("a_max")
    @classmethod
    def _positive_or_unlimited(cls, value):
        if value is not None and not value > 0:
            raise ValueError(f"must be > 0 (or 'none' for no limit), got {value!r}")
        return value

    _at_least = field_validator(*MINIMUM)(minimum_validator(MINIMUM))

    _at_most = field_validator(*MAXIMUM)(maximum_validator(MAXIMUM))

    @field_validator("q_I", "q_F", "q_S", "q_D", "q_W", "q_E")
    @classmethod
    def _within_reach(cls, value: Point) -> Point:
        if any(abs(c) > COORDINATE_MAX for c in value):
            raise ValueError(f"coordinates must lie within ±{COORDINATE_MAX:g} m, got {list(value)}")
        return value

    _open_unit = field_validator("eps", "outage_max")(open_unit_interval)

    @field_validator("covert_margin")
    @classmethod
    def _unit_interval(cls, value: float) -> float:
        if not 0 <= value < 1:
            raise ValueError(f"must lie in [0, 1), got {value!r}")
        return value

    @field_validator("outage_max", mode="before")
    @classmethod
    def _unset(cls, value):
        if isinstance(value, str) and value.strip().lower() == "none":
            return None
        return value

    # ---------------------------------------------------------------- cross checks
    @model_validator(mode="after")
    def _outage(self) -> "Scenario":
        if self.covert_criterion == "outage" and self.outage_max is None:
            raise ValueError("outage_max: required with covert_criterion = 'outage' "
                             "(the per-block outage probability δ allowed, e.g. 0.05)")
        if self.covert_criterion == "mean" and self.outage_max is not None:
            raise ValueError("outage_max: only used with covert_criterion = 'outage' "
                             "(set covert_criterion = 'outage' too)")
        return self

    @model_validator(mode="after")
    def _geometry(self) -> "Scenario":
        d_sw = math.dist(self.q_S, self.q_W)
        if self.r_W >= d_sw:
            raise ValueError(
                f"r_W: warden error radius {self.r_W:g} m must be smaller than |q_S - q_W| = "
                f"{d_sw:g} m (the robust S->W gain would be unbounded)")
        wind_speed = math.hypot(*self.wind)
        if wind_speed >= self.V_max:
            raise ValueError(
                f"wind: wind speed {wind_speed:g} m/s must be below V_max = {self.V_max:g} m/s "
                f"(the relay could not hold a waypoint against it)")
        straight = math.dist(self.q_I, self.q_F)
        if straight == 0:
            raise ValueError("q_F: the final position must differ from the initial one q_I "
                             f"({list(self.q_I)}): a relay that never moves hovers, whose energy the "
                             "paper's model makes infinite")
        if straight > self.T * self.V_max * (1 - 1e-9):
            raise ValueError(
                f"T: the flight q_I -> q_F ({straight:g} m) cannot be flown within T = {self.T:g} s "
                f"at V_max = {self.V_max:g} m/s (needs T > {straight / self.V_max:g} s)")
        return self

    # ---------------------------------------------------------------- derived
    @property
    def N(self) -> int:
        """Number of slots N = N1 + N2 (docs/model.md §1)."""
        return self.N1 + self.N2

    def point(self, name: str) -> np.ndarray:
        """A node position as a float array of shape (2,), in m."""
        return np.asarray(getattr(self, name), dtype=float)

    def replace(self, **changes: Any) -> "Scenario":
        """A validated copy with ``changes`` applied (raises :class:`ScenarioError`)."""
        return scenario_from_mapping({**self.to_dict(), **changes})

    def to_dict(self) -> dict[str, Any]:
        """Every key, resolved, SI units, JSON-ready (points as lists)."""
        return {key: [float(v) for v in value] if isinstance(value, tuple) else value
                for key, value in self.model_dump().items()}


SCENARIO_KEYS: tuple[str, ...] = tuple(Scenario.model_fields)


def _format_validation_error(err: ValidationError, source: str) -> str:
    first = err.errors()[0]
    loc = first.get("loc", ())
    key = str(loc[0]) if loc else ""
    msg = first.get("msg", "invalid").removeprefix("Value error, ")
    if first.get("type") == "extra_forbidden":
        msg = f"unknown key (known keys: {', '.join(SCENARIO_KEYS)})"
    elif first.get("type") == "finite_number":
        msg = f"must be a finite number, got {first.get('input')!r}"
    elif "input" in first and first.get("type") != "value_error":
        msg = f"{msg}, got {first['input']!r}"
    where = f"{source}: " if source else ""
    if msg.startswith(f"{key}:") or not key:
        return f"{where}{msg}"
    extra = f" (and {len(err.errors()) - 1} more problem(s))" if len(err.errors()) > 1 else ""
    return f"{where}key '{key}': {msg}{extra}"


def _resolve_db(values: Mapping[str, Any], source: str) -> dict[str, Any]:
    out = dict(values)
    for db_key, lin_key in DB_ALIASES.items():
        if db_key in out:
            if lin_key in values:
                raise ScenarioError(f"{source}: keys '{db_key}' and '{lin_key}' both given; use one")
            raw = out.pop(db_key)
            if isinstance(raw, bool) or not isinstance(raw, (int, float)) or not math.isfinite(raw):
                raise ScenarioError(f"{source}: key '{db_key}': must be a finite number in dB, "
                                    f"got {raw!r}")
            if abs(raw) > DB_RANGE:
                raise ScenarioError(f"{source}: key '{db_key}': must lie in [-{DB_RANGE:g}, {DB_RANGE:g}] dB, "
                                    f"got {raw:g}")
            out[lin_key] = 10.0 ** (raw / 10.0)
    return out


def scenario_from_mapping(values: Mapping[str, Any], source: str = "scenario") -> Scenario:
    """Validate a mapping of scenario keys (missing keys take the defaults)."""
    values = _resolve_db(values, source)
    for key, value in values.items():
        if isinstance(value, bool):
            raise ScenarioError(f"{source}: key '{key}': booleans are not accepted, got {value!r}")
        if isinstance(value, list):
            values[key] = tuple(value)
    try:
        return Scenario.model_validate(values)
    except ValidationError as err:
        raise ScenarioError(_format_validation_error(err, source)) from None
    except TypeError as err:  # e.g. a non-string key from a hand-made mapping
        raise ScenarioError(f"{source}: {err}") from None


#: Most digits of an integer given with ``--set`` (64-bit integers have at most 19).
INT_DIGITS = 18


def parse_override(text: str) -> tuple[str, Any]:
    """Parse one ``--set key=value``; ``q_W=350,450`` gives a point, numbers stay numbers."""
    if "=" not in text:
        raise ScenarioError(f"--set '{text}': expected key=value")
    key, raw = (part.strip() for part in text.split("=", 1))
    if not key:
        raise ScenarioError(f"--set '{text}': missing key before '='")
    if raw == "":
        raise ScenarioError(f"--set '{text}': missing value after '='")

    def scalar(token: str) -> Any:
        token = token.strip()
        digits = len(token.lstrip("+-"))
        if token.lstrip("+-").isdigit() and digits > INT_DIGITS:
            raise ScenarioError(f"--set '{key}': an integer of {digits} digits is out of range "
                                f"(at most {INT_DIGITS} digits)")
        for kind in (int, float):
            try:
                return kind(token)
            except ValueError:
                pass
        return token

    if "," in raw:
        return key, tuple(scalar(tok) for tok in raw.split(","))
    return key, scalar(raw)


def load_scenario_file(path: str | Path) -> dict[str, Any]:
    """Read a scenario TOML file into a plain mapping (not yet validated)."""
    path = Path(path)
    data = loads_toml(read_text_file(path, ScenarioError, "scenario file"), str(path), ScenarioError)
    if "scenario" in data and isinstance(data["scenario"], dict) and len(data) == 1:
        data = data["scenario"]
    for key, value in data.items():
        if isinstance(value, dict):
            raise ScenarioError(f"{path}: key '{key}': tables are not scenario keys")
    return data


def build_scenario(path: str | Path | None = None, overrides: Sequence[str] = (),
                   **changes: Any) -> Scenario:
    """Defaults <- TOML file <- ``--set`` overrides <- keyword changes, validated once."""
    values = load_scenario_file(path) if path is not None else {}
    source = "scenario" if path is None else str(path)
    values.update(parse_override(text) for text in overrides)
    if overrides and "--set" not in source:
        source = f"{source} with --set"
    values.update(changes)
    return scenario_from_mapping(values, source)


DEFAULT = Scenario()
