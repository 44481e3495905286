"""Adapters to the verification steps that live in other packages.

``linksim.montecarlo.check_plan(plan_doc, settings) -> dict`` and
``linksim.flight.fly_plan(plan_doc, settings) -> dict`` (``docs/interfaces.md``) are imported
lazily, so a campaign without checks or flights runs on an installation that lacks them, and a
campaign that asks for them records a clear error for that step instead of crashing.
"""

from __future__ import annotations

import dataclasses
import importlib
from typing import Any, Callable, Mapping

VERDICTS = ("PASS", "FAIL", "INCONCLUSIVE")
CHECK_KEYS = ("id", "requirement", "verdict", "worst_slot", "margin", "message")


class StepUnavailable(RuntimeError):
    """A configured step's package is not importable in this installation."""


def _module(name: str, what: str):
    try:
        return importlib.import_module(name)
    except ModuleNotFoundError as err:
        raise StepUnavailable(f"{what} needs '{name}', which is not importable here "
                              f"({err}); install the linksim package or drop [{what}] from the campaign"
                              ) from None


def _settings_class(module, names: tuple[str, ...], what: str):
    for name in names:
        cls = getattr(module, name, None)
        if cls is not None:
            return cls
    raise StepUnavailable(f"{what}: {module.__name__} exposes none of {', '.join(names)}")


def _field_names(cls) -> set[str] | None:
    if dataclasses.is_dataclass(cls):
        return {f.name for f in dataclasses.fields(cls)}
    fields = getattr(cls, "model_fields", None)  # pydantic
    return set(fields) if fields is not None else None


def _nested(cls, values: Mapping[str, Any]) -> dict[str, Any]:
    """TOML tables and arrays for fields whose default is itself a dataclass (e.g. a flight's
    ``tolerances`` table or ``origin = [lat, lon, alt]``) become instances of that dataclass."""
    out = dict(values)
    if not dataclasses.is_dataclass(cls):
        return out
    for f in dataclasses.fields(cls):
        if f.name not in out:
            continue
        default = f.default
        if default is dataclasses.MISSING and f.default_factory is not dataclasses.MISSING:
            default = f.default_factory()
        if not dataclasses.is_dataclass(default) or isinstance(default, type):
            continue
        value, kind = out[f.name], type(default)
        try:
            if isinstance(value, dict):
                out[f.name] = kind(**value)
            elif isinstance(value, list):
                out[f.name] = kind(*value)
        except TypeError as err:
            raise ValueError(f"{f.name}: {err}") from None
    return out


def _build(cls, values: Mapping[str, Any], what: str):
    """Instantiate a settings class from a mapping; errors become one line."""
    for constructor in ("from_mapping", "from_dict"):  # a settings class that parses nested tables itself
        build = getattr(cls, constructor, None)
        if callable(build):
            try:
                return build(dict(values))
            except Exception as err:
                raise ValueError(" ".join(str(err).split()) or type(err).__name__) from None
    names = _field_names(cls)
    if names is not None:
        for key in values:
            if key not in names:
                raise ValueError(f"unknown key '{key}' (known keys: {', '.join(sorted(names))})")
    values = _nested(cls, values)
    try:
        return cls(**values)
    except Exception as err:  # pydantic ValidationError, TypeError, ValueError from a validator
        errors = getattr(err, "errors", None)
        if callable(errors):
            first = errors()[0]
            loc = ".".join(str(p) for p in first.get("loc", ()))
            msg = str(first.get("msg", "invalid")).removeprefix("Value error, ")
            raise ValueError(f"{loc}: {msg}".lstrip(": ")) from None
        raise ValueError(str(err).splitlines()[0] if str(err) else type(err).__name__) from None


# ------------------------------------------------------------------------- Monte-Carlo check

MONTECARLO_MODULE = "linksim.montecarlo"
MONTECARLO_SETTINGS = ("CheckSettings",)
FLIGHT_MODULE = "linksim.flight"
FLIGHT_SETTINGS = ("FlightSettings",)


def _settings_problem(module_name: str, class_names: tuple[str, ...], what: str,
                      settings: Mapping[str, Any]) -> str | None:
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError:
        return None  # not installed: the run records the missing step; nothing to check against
    try:
        cls = _settings_class(module, class_names, what)
        _build(cls, _with_seed(cls, settings, 0), what)
    except StepUnavailable as err:
        return str(err)
    except ValueError as err:
        return str(err)
    return None


def _with_seed(cls, settings: Mapping[str, Any], seed: int) -> dict[str, Any]:
    """The campaign's per-run seed goes into the settings when the class has a ``seed`` field."""
    values = dict(settings)
    names = _field_names(cls)
    if names is None or "seed" in names:
        values.setdefault("seed", seed)
    return values


def montecarlo_settings_problem(settings: Mapping[str, Any]) -> str | None:
    """One line describing what is wrong with ``[montecarlo]`` settings, or None."""
    return _settings_problem(MONTECARLO_MODULE, MONTECARLO_SETTINGS, "montecarlo", settings)


def flight_settings_problem(settings: Mapping[str, Any]) -> str | None:
    """One line describing what is wrong with ``[flight]`` settings, or None."""
    return _settings_problem(FLIGHT_MODULE, FLIGHT_SETTINGS, "flight", settings)


def _call(module_name: str, class_names: tuple[str, ...], func_name: str, what: str,
          plan_doc: dict, settings: Mapping[str, Any], seed: int) -> dict:
    module = _module(module_name, what)
    func: Callable = getattr(module, func_name, None)
    if func is None:
        raise StepUnavailable(f"{what}: {module_name} has no function {func_name}()")
    cls = _settings_class(module, class_names, what)
    try:
        settings_obj = _build(cls, _with_seed(cls, settings, seed), what)
    except ValueError as err:
        raise ValueError(f"[{what}] settings: {err}") from None
    doc = func(plan_doc, settings_obj)
    problem = result_problem(doc)
    if problem:
        raise ValueError(f"{what}: {module_name}.{func_name}() returned a malformed result: {problem}")
    return doc


def run_montecarlo(plan_doc: dict, settings: Mapping[str, Any], seed: int) -> dict:
    """Monte-Carlo check of a plan document (``linksim.montecarlo.check_plan``)."""
    return _call(MONTECARLO_MODULE, MONTECARLO_SETTINGS, "check_plan", "montecarlo",
                 plan_doc, settings, seed)


def run_flight(plan_doc: dict, settings: Mapping[str, Any], seed: int) -> dict:
    """Mock flight of a plan document (``linksim.flight.fly_plan``)."""
    return _call(FLIGHT_MODULE, FLIGHT_SETTINGS, "fly_plan", "flight", plan_doc, settings, seed)


def result_problem(doc: Any) -> str | None:
    """What makes ``doc`` not a result document of the interface contract, or None."""
    if not isinstance(doc, dict):
        return f"expected a JSON object, got {type(doc).__name__}"
    checks = doc.get("checks")
    if not isinstance(checks, list):
        return "no 'checks' list"
    for i, check in enumerate(checks):
        if not isinstance(check, dict):
            return f"checks[{i}] is not an object"
        missing = [k for k in CHECK_KEYS if k not in check]
        if missing:
            return f"checks[{i}] lacks {', '.join(missing)}"
        if check["verdict"] not in VERDICTS:
            return f"checks[{i}] verdict {check['verdict']!r} not in {VERDICTS}"
    if doc.get("overall") not in VERDICTS:
        return f"'overall' is {doc.get('overall')!r}, expected one of {VERDICTS}"
    return None
