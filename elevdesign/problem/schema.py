"""Declarative field specs for frozen dataclasses and a validator driven by them.

A field is declared with :func:`spec` (unit, allowed range or choices, doc,
optional default). :func:`parse_dataclass` turns a TOML table into the dataclass
and refuses, with a :class:`~elevdesign.errors.ProblemError` naming the source,
the dotted field, the value and what is allowed:

- a missing required field, an unknown field,
- a wrong type (a string where a number belongs, a bool where a number belongs),
- a non-finite number (nan, inf), a number out of range, a string not in its choices.
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from collections.abc import Callable, Mapping
from typing import Any

from ..errors import ProblemError

__all__ = ["spec", "parse_dataclass", "Range", "describe_fields", "SourceOf", "allowed_hint"]

#: maps a dotted field path to the source that set it (file name or ``--set ...``)
SourceOf = Callable[[str], str]


@dataclasses.dataclass(frozen=True)
class Range:
    """Allowed interval of a number; ``None`` means unbounded on that side."""

    low: float | None = None
    high: float | None = None
    low_open: bool = False
    high_open: bool = False

    def contains(self, value: float) -> bool:
        """True if ``value`` lies in the interval."""
        if self.low is not None and (value <= self.low if self.low_open else value < self.low):
            return False
        if self.high is not None and (value >= self.high if self.high_open else value > self.high):
            return False
        return True

    def describe(self, unit: str) -> str:
        """Human-readable form, e.g. ``> 0 N/m`` or ``0 <= value <= 1600 kg``."""
        u = f" {unit}" if unit else ""
        lo = None if self.low is None else f"{self.low:g}"
        hi = None if self.high is None else f"{self.high:g}"
        if lo is not None and hi is not None:
            return (f"{lo} {'<' if self.low_open else '<='} value "
                    f"{'<' if self.high_open else '<='} {hi}{u}")
        if lo is not None:
            return f"{'>' if self.low_open else '>='} {lo}{u}"
        if hi is not None:
            return f"{'<' if self.high_open else '<='} {hi}{u}"
        return f"any finite number{u}"


def spec(unit: str = "", *, low: float | None = None, high: float | None = None,
         low_open: bool = False, high_open: bool = False, doc: str = "",
         choices: tuple[str, ...] | None = None, default: Any = dataclasses.MISSING,
         item_choices: tuple[Any, ...] | None = None, none_means: str | None = None) -> Any:
    """Declare a validated dataclass field.

    Parameters
    ----------
    unit : str
        SI unit of the value (shown in messages and docs); ``""`` for dimensionless.
    low, high : float, optional
        Bounds; ``low_open``/``high_open`` make them strict.
    doc : str
        One line on what the field is and where its default comes from.
    choices : tuple of str, optional
        Allowed values of a string field.
    default : optional
        Makes the field optional in the file.
    item_choices : tuple, optional
        Allowed items of a list field.
    none_means : str, optional
        What a default of None stands for, in the generated reference.
    """
    meta = {"unit": unit, "range": Range(low, high, low_open, high_open), "doc": doc,
            "choices": choices, "item_choices": item_choices}
    if none_means is not None:
        meta["none_means"] = none_means
    if default is dataclasses.MISSING:
        return dataclasses.field(metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


def _type_name(tp: Any) -> str:
    return getattr(tp, "__name__", str(tp))


def _unwrap_optional(tp: Any) -> tuple[Any, bool]:
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if len(args) == 1:
            return args[0], True
    return tp, False


#: integers beyond this are refused before any arithmetic (a float holds them no better)
MAX_INTEGER = 2 ** 53


def allowed_hint(tp: Any, meta: Mapping[str, Any], with_unit: bool = True) -> str:
    """What a field accepts, in words: the one text every message and the docs use.

    Parameters
    ----------
    tp : type
        The field's type (``Optional`` unwrapped).
    meta : mapping
        The field's :func:`spec` metadata.
    with_unit : bool
        Append the unit to a numeric range.

    Returns
    -------
    str
    """
    unit = meta.get("unit", "") if with_unit else ""
    if dataclasses.is_dataclass(tp):
        return "a table"
    if tp is bool:
        return "true, false"
    if meta.get("choices"):
        return "one of " + ", ".join(str(c) for c in meta["choices"])
    if meta.get("item_choices"):
        return "a non-empty list of " + ", ".join(str(c) for c in meta["item_choices"])
    origin = typing.get_origin(tp)
    if origin is tuple and typing.get_args(tp)[0] is str:
        return "a non-empty list of names"
    if origin is tuple:
        return "a non-empty list, each " + meta["range"].describe(unit)
    if tp is str:
        return "a name (text)"
    return meta["range"].describe(unit) + (" (integer)" if tp is int else "")


def _check_number(value: Any, path: str, meta: Mapping[str, Any], source: SourceOf,
                  integer: bool) -> float | int:
    kind = "an integer" if integer else "a number"
    if isinstance(value, bool) or not isinstance(value, (int, float)) or \
            (integer and not isinstance(value, int)):
        allowed = (", ".join(str(c) for c in meta["item_choices"]) if meta.get("item_choices")
                   else meta["range"].describe(meta["unit"]))
        raise ProblemError(source(path), path,
                           f"value {value!r} has the wrong type; expected {kind} ({allowed})")
    if isinstance(value, int) and abs(value) > MAX_INTEGER:
        raise ProblemError(source(path), path,
                           f"value has {len(str(abs(value)))} digits, far outside the allowed "
                           f"range ({meta['range'].describe(meta['unit'])})")
    if not math.isfinite(value):
        raise ProblemError(source(path), path,
                           f"value {value!r} is not finite; allowed "
                           f"{meta['range'].describe(meta['unit'])}")
    if not meta["range"].contains(value):
        raise ProblemError(source(path), path,
                           f"value {value!r} is out of range; allowed "
                           f"{meta['range'].describe(meta['unit'])}")
    return int(value) if integer else float(value)


def _parse_value(tp: Any, value: Any, path: str, meta: Mapping[str, Any],
                 source: SourceOf, default: Any = None) -> Any:
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, Mapping):
            raise ProblemError(source(path), path,
                               f"value {value!r} has the wrong type; expected a table")
        return parse_dataclass(tp, value, path, source, defaults=default)
    if tp is float:
        return _check_number(value, path, meta, source, integer=False)
    if tp is int:
        return _check_number(value, path, meta, source, integer=True)
    if tp is bool:
        if not isinstance(value, bool):
            raise ProblemError(source(path), path,
                               f"value {value!r} has the wrong type; expected true or false")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ProblemError(source(path), path,
                               f"value {value!r} has the wrong type; expected a string")
        if meta.get("choices") and value not in meta["choices"]:
            raise ProblemError(source(path), path,
                               f"value {value!r} is not allowed; choose one of "
                               f"{', '.join(repr(c) for c in meta['choices'])}")
        return value
    origin = typing.get_origin(tp)
    if origin is tuple:
        (item_tp, _ellipsis) = typing.get_args(tp)
        if not isinstance(value, list) or not value:
            raise ProblemError(source(path), path,
                               f"value {value!r} has the wrong type; expected a non-empty list")
        items = [_parse_value(item_tp, v, f"{path}[{k}]", meta, source)
                 for k, v in enumerate(value)]
        allowed = meta.get("item_choices")
        for k, item in enumerate(items):
            if allowed is not None and item not in allowed:
                raise ProblemError(source(path), f"{path}[{k}]",
                                   f"value {item!r} is not allowed; choose from "
                                   f"{', '.join(repr(c) for c in allowed)}")
        if len(set(items)) != len(items):
            raise ProblemError(source(path), path, f"value {value!r} repeats an item")
        return tuple(items)
    raise TypeError(f"schema: unsupported field type {tp!r} at {path}")  # programming error


def parse_dataclass(cls: type, table: Mapping[str, Any], path: str, source: SourceOf,
                    defaults: Any = None) -> Any:
    """Build the frozen dataclass ``cls`` from a TOML table, validating every field.

    Parameters
    ----------
    cls : type
        A dataclass whose fields were declared with :func:`spec` (or are dataclasses).
    table : mapping
        The parsed TOML table.
    path : str
        Dotted path of the table (``""`` for the top level), for messages.
    source : callable
        Maps a dotted field path to the file or ``--set`` argument it came from.
    defaults : object, optional
        An instance of ``cls`` whose values fill fields the table leaves out (a partial
        sub-table of a field that has a default).

    Returns
    -------
    object
        An instance of ``cls``.

    Raises
    ------
    ProblemError
        On the first missing, unknown, mistyped, non-finite or out-of-range field.
    """
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    prefix = f"{path}." if path else ""
    for key in table:
        if key not in fields:
            allowed = ", ".join(sorted(fields))
            raise ProblemError(source(prefix + key), prefix + key,
                               f"unknown field (value {table[key]!r}); the fields allowed "
                               f"in [{path or 'top level'}] are: {allowed}")
    values = {}
    for name, fld in fields.items():
        full = prefix + name
        tp, optional = _unwrap_optional(hints[name])
        if name not in table:
            if defaults is not None:
                values[name] = getattr(defaults, name)
                continue
            if fld.default is not dataclasses.MISSING or \
                    fld.default_factory is not dataclasses.MISSING:
                continue
            meta = fld.metadata
            what = meta.get("doc", "") if meta else ""
            hint = allowed_hint(tp, meta) if meta else "a table"
            raise ProblemError(source(full), full,
                               f"missing required field ({what}; allowed {hint})".replace("(; ", "("))
        value = table[name]
        if optional and value is None:
            values[name] = None
            continue
        default = fld.default if dataclasses.is_dataclass(fld.default) else None
        values[name] = _parse_value(tp, value, full, fld.metadata, source, default)
    return cls(**values)


def describe_fields(cls: type, path: str = "", defaults: Any = None
                    ) -> list[tuple[str, str, str, str, str]]:
    """Rows ``(dotted field, unit, allowed, default, doc)`` for documentation of a schema
    (default ``"required"`` for a field the file must give). ``defaults`` is an instance
    whose values are the defaults (for a sub-table whose parent field has a default)."""
    rows = []
    hints = typing.get_type_hints(cls)
    for fld in dataclasses.fields(cls):
        full = f"{path}.{fld.name}" if path else fld.name
        tp, optional = _unwrap_optional(hints[fld.name])
        own_default = getattr(defaults, fld.name) if defaults is not None else fld.default
        if dataclasses.is_dataclass(tp):
            if dataclasses.is_dataclass(own_default):
                rows.extend(describe_fields(tp, full, own_default))
            elif not optional:  # optional sub-tables are documented on their own
                rows.extend(describe_fields(tp, full))
            continue
        meta = fld.metadata
        allowed = allowed_hint(tp, meta, with_unit=False)
        if own_default is dataclasses.MISSING:
            default = "required"
        elif own_default is None:
            default = meta.get("none_means", "common value")
        else:
            default = repr(own_default).lower() if tp is bool else \
                repr(list(own_default)) if isinstance(own_default, tuple) else f"{own_default!r}"
        rows.append((full, meta.get("unit", ""), allowed, default, meta.get("doc", "")))
    return rows
