"""Settings of a Monte-Carlo check: what is simulated, how many trials, at what confidence.

A frozen pydantic model; invalid values raise :class:`SettingsError` with one line naming the
setting. ``workers``, ``chunk_size`` and ``progress`` only change how the work is executed, never
the result (see :mod:`linksim.montecarlo.streams`).
"""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, ValidationError, field_validator, model_validator

from foundation.processes import available_cores, too_many_workers
from foundation.stats import DEFAULT_CONFIDENCE
from foundation.validation import minimum_validator, open_unit_interval

#: Warden models of docs/model.md §10, in the order they are reported.
WARDEN_MODELS = ("paper", "instantaneous", "finite", "noise-uncertainty")

#: Trials per slot and simulation job when neither ``trials`` nor ``halfwidth`` is given. With the
#: default plan (N1 = N2 = 50) and the paper warden this is about 2 x 10^8 simulated samples,
#: a few seconds on two cores.
DEFAULT_TRIALS = 1_000_000

#: Smallest and largest compute chunk, trials (powers of two; see streams.SUM_BLOCK, STREAM_BLOCK).
MIN_CHUNK = 1 << 10
MAX_CHUNK = 1 << 16
#: The compute chunk by default, trials: half a seeding block, the fastest of the powers of two
#: on the default plan (about 12 % less CPU time than 8192; its buffers still fit in cache).
DEFAULT_CHUNK = 1 << 15


#: Smallest halfwidth (even 10^-6 needs about 10^12 trials, far above max_trials).
MIN_HALFWIDTH = 1e-6
#: Most radiometer samples per decision of the finite warden (beyond, it is the paper warden).
MAX_FINITE_SAMPLES = 10**9

#: Largest noise uncertainty ±ρ of the noise-uncertainty warden, dB (10^(ρ/10) stays finite).
MAX_RHO_DB = 100.0

#: Smallest value of each integer setting.
INTEGER_MINIMUM = {"trials": 1, "seed": 0, "search_rings": 1, "search_angles": 1, "search_boundary": 1, "workers": 1,
                   "max_trials": 1}


class SettingsError(ValueError):
    """A check setting is invalid; ``str(err)`` is one line naming the setting."""


class _CombinationError(ValueError):
    """Settings that do not go together, naming the one to change; ``str(err)`` is
    ``"setting: message"`` (what a one-line report of the whole model shows)."""

    def __init__(self, setting: str, message: str):
        super().__init__(f"{setting}: {message}")
        self.setting, self.message = setting, message


def default_workers() -> int:
    """Worker processes by default: the cores this process may use, at most 2."""
    return max(1, min(2, available_cores()))


class CheckSettings(BaseModel):
    """What a check simulates and how (frozen; every field has a default).

    Statistics: every check holds at ``confidence`` over all its slots jointly (Bonferroni over
    slots; DEP = P_FA + P_MD splits each slot's error again in two).
    """

    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)

    wardens: tuple[Literal["paper", "instantaneous", "finite", "noise-uncertainty"], ...] = ("paper",)
    trials: int | None = None  # trials per slot and simulation job; None: DEFAULT_TRIALS or from halfwidth
    halfwidth: float | None = None  # plan the trials so probabilities are within ±halfwidth
    max_trials: int = 200_000_000  # refuse a halfwidth that needs more trials than this
    sequential: bool = False  # look at 65536 x 2^k trials and stop once nothing is INCONCLUSIVE
    confidence: float = DEFAULT_CONFIDENCE
    seed: int = 1
    finite_samples: tuple[int, ...] = (1, 10, 100)  # radiometer samples n of the finite warden
    rho_dB: float = 2.0  # noise uncertainty: warden noise power log-uniform within ±rho_dB
    importance_sampling: bool = True  # covert outage of the instantaneous warden by IS as well
    # per-block covert outage requirement δ of the instantaneous warden; None: the plan's own
    # (covert_criterion = outage), or no outage requirement for a plan that claims none
    outage_max: float | None = None
    search_rings: int = 24  # worst-case search: interior rings of the error disk
    search_angles: int = 96  # worst-case search: angles per interior ring
    search_boundary: int = 1440  # worst-case search: points on the disk boundary
    rate_rtol: float = 1e-9  # relative tolerance of deterministic rate comparisons (float rounding)
    # execution only (never changes the result)
    workers: int = 1
    chunk_size: int = DEFAULT_CHUNK
    progress: bool = False

    @field_validator("wardens")
    @classmethod
    def _wardens(cls, value):
        if not value:
            raise ValueError("at least one warden model is needed")
        if len(set(value)) != len(value):
            raise ValueError(f"repeated warden model in {list(value)}")
        return tuple(m for m in WARDEN_MODELS if m in value)

    @field_validator("workers")
    @classmethod
    def _workers(cls, value):
        problem = too_many_workers(value)
        if problem:
            raise ValueError(problem)
        return value

    @field_validator("halfwidth")
    @classmethod
    def _halfwidth(cls, value):
        if value is not None and not MIN_HALFWIDTH <= value < 0.5:
            raise ValueError(f"must lie in [{MIN_HALFWIDTH:g}, 0.5), got {value}")
        return value

    _open_unit = field_validator("confidence", "outage_max")(open_unit_interval)

    @field_validator("finite_samples")
    @classmethod
    def _finite_samples(cls, value):
        if not value:
            raise ValueError("at least one sample count is needed")
        if any(n < 1 for n in value):
            raise ValueError(f"sample counts must be >= 1, got {list(value)}")
        if any(n > MAX_FINITE_SAMPLES for n in value):
            raise ValueError(f"sample counts must be <= {MAX_FINITE_SAMPLES:g}, got {max(value)}")
        return tuple(sorted(set(value)))

    @field_validator("rho_dB", "rate_rtol")
    @classmethod
    def _positive(cls, value):
        if not value > 0:
            raise ValueError(f"must be > 0, got {value}")
        return value

    @field_validator("rho_dB")
    @classmethod
    def _rho_range(cls, value):
        if value > MAX_RHO_DB:
            raise ValueError(f"must be <= {MAX_RHO_DB:g} dB, got {value:g}")
        return value

    _at_least = field_validator(*INTEGER_MINIMUM)(minimum_validator(INTEGER_MINIMUM))

    @field_validator("chunk_size")
    @classmethod
    def _chunk(cls, value):
        if value & (value - 1) or not MIN_CHUNK <= value <= MAX_CHUNK:
            raise ValueError(f"must be a power of two from {MIN_CHUNK} to {MAX_CHUNK}, got {value}")
        return value

    @model_validator(mode="after")
    def _trials_or_halfwidth(self):
        if self.trials is not None and self.halfwidth is not None:
            raise _CombinationError("trials", "give either trials or halfwidth, not both")
        if self.trials is not None and self.trials > self.max_trials:
            raise _CombinationError("trials", f"{self.trials:,} is more than max_trials = {self.max_trials:,} "
                                              f"(as for a halfwidth; raise max_trials if that is meant)")
        return self

    def statistical(self) -> dict:
        """The settings that determine the result (everything but execution), JSON-ready."""
        return self.model_dump(mode="json", exclude={"workers", "chunk_size", "progress"})


def make_settings(**values) -> CheckSettings:
    """Validate settings, raising :class:`SettingsError` with one line naming the setting."""
    try:
        return CheckSettings.model_validate(values)
    except ValidationError as err:
        first = err.errors()[0]
        cause = first.get("ctx", {}).get("error")  # what a validator raised, if one did
        key, msg = ".".join(str(p) for p in first.get("loc", ())), str(cause or first.get("msg", "invalid"))
        if isinstance(cause, _CombinationError):
            key, msg = cause.setting, cause.message
        elif first.get("type") == "extra_forbidden":
            msg = f"unknown setting (known: {', '.join(CheckSettings.model_fields)})"
        elif first.get("type") == "literal_error":
            key, msg = "wardens", f"unknown warden model {first.get('input')!r} (known: {', '.join(WARDEN_MODELS)})"
        raise SettingsError(f"setting '{key or 'settings'}': {msg}") from None
