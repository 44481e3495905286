"""Strict JSON and TOML text (README, "Bad input, files and exit codes").

JSON has no NaN or Infinity: the tokens Python's reader accepts by default and numbers too large
for a float are refused with the key named, and so is a key given twice in one object (a plan's
hash covers one value, another reader might take the other). TOML integers must fit 64 bits,
as the TOML specification asks; a document nested too deeply is one line too. Files are read
by :mod:`foundation.io`, which parses them here.
"""

from __future__ import annotations

import json
import math
import sys
import tomllib
from typing import Any, Callable

#: Decimal digits beyond which an integer cannot be a float (10^309 > the largest double).
_FLOAT_DIGITS = 309
#: TOML integers are 64-bit signed (the TOML specification: larger ones must be refused).
TOML_INT_RANGE = (-(1 << 63), (1 << 63) - 1)


def key_path(where) -> str:
    """A JSON location as ``a/b/3`` (``(top level)`` for the root)."""
    return "/".join(str(k) for k in where) or "(top level)"


def _parse_int(text: str) -> int | float:
    """A JSON integer; one too large for a float becomes infinity, which the finiteness check
    then refuses with its key named (and Python's 4300-digit conversion limit is never hit)."""
    if len(text.lstrip("-")) > _FLOAT_DIGITS:
        return -math.inf if text.startswith("-") else math.inf
    value = int(text)
    return value if abs(value) <= sys.float_info.max else math.copysign(math.inf, value)


class _Duplicated(dict):
    """A decoded JSON object in which the key :attr:`duplicate` was given more than once."""

    duplicate: str = ""


def _object(pairs: list[tuple[str, Any]]) -> dict:
    doc = dict(pairs)
    if len(doc) == len(pairs):
        return doc
    seen: set[str] = set()
    marked = _Duplicated(doc)
    marked.duplicate = next(k for k, _ in pairs if k in seen or seen.add(k))
    return marked


def first_path(obj: Any, wanted: Callable[[Any], bool], where: tuple = ()) -> tuple | None:
    """The key path of the first value of a decoded document (the document itself, then each
    entry in order, depth first) for which ``wanted`` holds, or None."""
    if wanted(obj):
        return where
    items = obj.items() if isinstance(obj, dict) else enumerate(obj) if isinstance(obj, (list, tuple)) else ()
    for key, value in items:
        found = first_path(value, wanted, (*where, key))
        if found is not None:
            return found
    return None


def _value_at(doc: Any, where: tuple) -> Any:
    for key in where:
        doc = doc[key]
    return doc


def find_non_finite(obj: Any) -> tuple | None:
    """The key path of the first NaN or infinite float in a decoded document, or None."""
    return first_path(obj, lambda v: isinstance(v, float) and not math.isfinite(v))


def find_duplicate_key(obj: Any) -> tuple | None:
    """The key path of the first key given twice in one object of a document decoded by
    :func:`loads_strict`, or None."""
    where = first_path(obj, lambda v: isinstance(v, _Duplicated))
    return None if where is None else (*where, _value_at(obj, where).duplicate)


def loads_strict(text: str, source: str, error: type[Exception] = ValueError) -> Any:
    """Parse JSON text, refusing NaN, Infinity, out-of-range numbers and duplicate keys with the
    key named (``error``, one line naming ``source``)."""
    try:
        # NaN, Infinity, 1e999 and 10^400 arrive as non-finite floats: found below
        doc = json.loads(text, object_pairs_hook=_object, parse_int=_parse_int)
    except json.JSONDecodeError as err:
        raise error(f"{source}: not valid JSON ({err.msg} at line {err.lineno})") from None
    except RecursionError:
        raise error(f"{source}: not valid JSON (nested too deeply)") from None
    where = find_duplicate_key(doc)
    if where is not None:
        raise error(f"{source}: '{key_path(where)}' is given more than once in one object: every key "
                    f"must be unique") from None
    where = find_non_finite(doc)
    if where is not None:
        what = "NaN" if math.isnan(_value_at(doc, where)) else "infinite (Infinity, or a number too large for a float)"
        raise error(f"{source}: '{key_path(where)}' is {what}: only finite numbers are allowed") from None
    return doc


def loads_toml(text: str, source: str, error: type[Exception] = ValueError) -> dict[str, Any]:
    """Parse TOML text; invalid TOML, integers beyond 64 bits and a document nested too deeply
    each raise ``error`` with one line naming ``source`` (and the key)."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise error(f"{source}: not valid TOML ({err})") from None
    except RecursionError:
        raise error(f"{source}: not valid TOML (nested too deeply)") from None
    except ValueError:  # an integer of more than 4300 digits (Python's conversion limit)
        raise error(f"{source}: not valid TOML (an integer of thousands of digits; TOML integers "
                    f"are 64-bit)") from None
    lo, hi = TOML_INT_RANGE
    where = first_path(data, lambda v: isinstance(v, int) and not isinstance(v, bool) and not lo <= v <= hi)
    if where is not None:
        raise error(f"{source}: key '{'.'.join(str(k) for k in where)}': integer out of range "
                    f"(TOML integers are 64-bit)") from None
    return data
