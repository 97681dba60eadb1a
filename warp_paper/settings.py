"""Configuration tables as frozen dataclasses: one field per key, its default, meaning and check.

A table of a scenario file ([material], [run], [solver], ...) is a dataclass deriving from
:class:`Table`, each key a field made by :func:`setting`. The field holds everything about the key:
its default (the one place that states it), a line saying what it means (with its unit), and the
check its value must pass, which runs once, when the dataclass is built, and raises
:class:`~warp_paper.errors.InputError` naming ``table.key`` and the value. The schema of a file,
the "did you mean" hints, ``warp-paper scenarios --show`` and the README's table of keys are all
read from these fields, so a new key is one field.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
from typing import Any, Callable, ClassVar, Optional

from .errors import InputError

__all__ = ["setting", "Table", "number", "one_of", "optional", "boolean", "integer_at_least", "suggest", "is_finite"]

Check = Callable[[str, Any], Any]
"""check(where, value) -> the value to keep (normalised), or raise InputError naming ``where``."""


def setting(default, doc: str, check: Optional[Check] = None, unit: str = "", default_factory=None):
    """A configuration key: a dataclass field with its ``doc`` (what it means), ``unit`` and
    ``check``. ``default_factory`` instead of ``default`` for a mutable default (a list)."""
    metadata = {"doc": doc, "check": check, "unit": unit}
    if default_factory is not None:
        return dataclasses.field(default_factory=default_factory, metadata=metadata)
    return dataclasses.field(default=default, metadata=metadata)


def suggest(name: str, choices) -> str:
    """' (did you mean 'x'?)' for the choice closest to a misspelt ``name``, else ''."""
    close = difflib.get_close_matches(str(name), [str(c) for c in choices], n=1)
    return f" (did you mean {close[0]!r}?)" if close else ""


class Table:
    """A configuration table: a frozen dataclass whose fields are made by :func:`setting`.

    TABLE: the table's name in a scenario file (the prefix of its keys in messages).
    """

    TABLE: ClassVar[str] = ""

    def __post_init__(self):
        for f in dataclasses.fields(self):
            check = f.metadata.get("check")
            if check is not None:
                object.__setattr__(self, f.name, check(f"{self.TABLE}.{f.name}", getattr(self, f.name)))

    @classmethod
    def keys(cls) -> tuple:
        """The table's keys, in their order."""
        return tuple(f.name for f in dataclasses.fields(cls))

    @classmethod
    def check_key(cls, key: str) -> None:
        """Refuse a key the table does not have, suggesting the nearest one."""
        if key not in cls.keys():
            raise InputError(f"unknown key {cls.TABLE}.{key}{suggest(key, cls.keys())}")

    @classmethod
    def from_table(cls, body: dict):
        """The table of a file's ``body`` (its keys checked, then its values)."""
        for key in body:
            cls.check_key(key)
        return cls(**body)

    @classmethod
    def describe(cls) -> list:
        """(key, default, doc, unit) of every key, for documentation."""
        out = []
        for f in dataclasses.fields(cls):
            default = f.default_factory() if f.default_factory is not dataclasses.MISSING else f.default
            out.append((f.name, default, f.metadata.get("doc", ""), f.metadata.get("unit", "")))
        return out


def is_finite(value) -> bool:
    """Whether a number is finite as a float (an integer too large for one is not)."""
    try:
        return math.isfinite(float(value))
    except OverflowError:
        return False


def number(positive: bool = False, integer: bool = False, required: bool = False) -> Check:
    """A finite number (a float, or with ``integer`` an int), positive with ``positive``; None is
    kept unless ``required``."""
    def check(where, value):
        if value is None:
            if required:
                raise InputError(f"{where} is required")
            return None
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not is_finite(value):
            raise InputError(f"{where} must be a finite number, got {value!r}")
        if integer and int(value) != value:
            raise InputError(f"{where} must be an integer, got {value!r}")
        if positive and value <= 0:
            raise InputError(f"{where} must be positive, got {value!r}")
        return int(value) if integer else float(value)
    return check


def integer_at_least(low: int) -> Check:
    """An integer (not a boolean) of at least ``low``."""
    def check(where, value):
        if isinstance(value, bool) or not (isinstance(value, int) and value >= low):
            raise InputError(f"{where} must be an integer >= {low}, got {value!r}")
        return value
    return check


def one_of(*choices, separator: str = "; ") -> Check:
    """One of ``choices``, with a hint at the nearest when misspelt."""
    def check(where, value):
        if value not in choices:
            raise InputError(f"{where} must be one of {', '.join(map(str, choices))}{separator}got {value!r}"
                             f"{suggest(value, choices) if isinstance(value, str) else ''}")
        return value
    return check


def boolean() -> Check:
    """true or false."""
    def check(where, value):
        if not isinstance(value, bool):
            raise InputError(f"{where} must be true or false, got {value!r}")
        return value
    return check


def optional(inner: Check) -> Check:
    """None (unset), or a value ``inner`` accepts."""
    def check(where, value):
        return None if value is None else inner(where, value)
    return check
