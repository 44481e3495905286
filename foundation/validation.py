"""Building settings, and one-line messages for invalid ones.

Every settings class of the project is a frozen pydantic model built with ``model_validate``;
what is wrong with an input is reported as one line naming the key, never as pydantic's
multi-line report.
"""

from __future__ import annotations

import math
from typing import Any, Mapping, TypeVar

from pydantic import BaseModel, ValidationError

Settings = TypeVar("Settings", bound=BaseModel)


def validation_error_line(err: ValidationError, cls: type[BaseModel] | None = None) -> str:
    """The first problem of ``err`` as one line: ``unknown key 'k' (known keys: ...)`` for an
    unexpected key (prefixed by the nested table it is in), ``key.path: message`` otherwise, and a
    model-level check's own message as it is."""
    first = err.errors()[0]
    loc = [str(part) for part in first.get("loc", ())]
    msg = str(first.get("msg", "invalid")).removeprefix("Value error, ")
    if first.get("type") == "extra_forbidden":
        known = _fields_of(cls, loc[:-1])
        line = f"unknown key '{loc[-1]}'" + (f" (known keys: {', '.join(known)})" if known else "")
        return f"{'.'.join(loc[:-1])}: {line}" if len(loc) > 1 else line
    key = ".".join(loc)
    return f"{key}: {msg}" if key and not msg.startswith(key) else msg


def _fields_of(cls: type[BaseModel] | None, path: list[str]) -> tuple[str, ...]:
    """Field names of the (nested) settings model at ``path`` below ``cls``."""
    model: Any = cls
    for name in path:
        field = model.model_fields.get(name) if _is_model(model) else None
        model = field.annotation if field is not None else None
    return tuple(model.model_fields) if _is_model(model) else ()


def _is_model(obj: Any) -> bool:
    return isinstance(obj, type) and issubclass(obj, BaseModel)


def build_settings(cls: type[Settings], values: Mapping[str, Any],
                   error: type[Exception] = ValueError) -> Settings:
    """``cls.model_validate(values)``, raising ``error`` with one line naming the key."""
    try:
        return cls.model_validate(dict(values))
    except ValidationError as err:
        raise error(validation_error_line(err, cls)) from None


def minimum_validator(minimums: Mapping[str, float]):
    """A pydantic field validator: each field named in ``minimums`` is unset (None) or >= its
    minimum (use as ``field_validator(*minimums)(minimum_validator(minimums))``)."""

    def at_least(cls, value, info):
        minimum = minimums[info.field_name]
        if value is not None and value < minimum:
            raise ValueError(f"must be >= {minimum}, got {value!r}")
        return value

    return at_least


def maximum_validator(maximums: Mapping[str, float]):
    """A pydantic field validator: each field named in ``maximums`` is unset (None) or <= its
    maximum (use as ``field_validator(*maximums)(maximum_validator(maximums))``)."""

    def at_most(cls, value, info):
        maximum = maximums[info.field_name]
        if value is not None and value > maximum:
            raise ValueError(f"must be <= {maximum:g}, got {value:g}")
        return value

    return at_most


def open_unit_interval(cls, value):
    """A pydantic field validator: the value is unset (None) or lies in (0, 1) (use as
    ``field_validator(*names)(open_unit_interval)``)."""
    if value is not None and not 0 < value < 1:
        raise ValueError(f"must lie in (0, 1), got {value!r}")
    return value


def require_finite(values: Mapping[str, float], minimum: float = 0.0, inclusive: bool = True,
                   prefix: str = "") -> None:
    """Raise ValueError naming the first value that is not finite and >= (or >) ``minimum``."""
    relation = ">=" if inclusive else ">"
    for name, value in values.items():
        if not math.isfinite(value) or value < minimum or (not inclusive and value == minimum):
            raise ValueError(f"{prefix}{name} must be a finite number {relation} {minimum:g}, got {value!r}")


def sign_problem(value: Any, allow_zero: bool = False) -> str | None:
    """``"must be a positive number"`` (``"must be a non-negative number"`` with ``allow_zero``)
    if ``value`` is not a finite int or float > 0 (>= 0); None if it is."""
    if isinstance(value, (int, float)) and math.isfinite(value) and (value >= 0 if allow_zero else value > 0):
        return None
    return "must be a non-negative number" if allow_zero else "must be a positive number"
