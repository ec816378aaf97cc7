"""Declared parameters: one place that states a parameter's type, default, range, unit and meaning.

Methods, attacks and metrics declare their parameters as a tuple of :class:`Param`; the same
declaration validates user input (``validate_params``), fills defaults, and is printed by
``meshmark methods`` / ``meshmark attacks``.
"""
from __future__ import annotations

import difflib
from dataclasses import dataclass
from typing import Any, Sequence

from .errors import ParameterError

_TYPES = {"float": (int, float), "int": (int,), "bool": (bool,), "str": (str,), "list": (list, tuple)}


@dataclass(frozen=True)
class Param:
    """One declared parameter.

    ``kind`` is one of float, int, bool, str, list, any. ``low``/``high`` bound numbers (inclusive
    unless ``low_open``/``high_open``); ``choices`` restricts strings; ``nullable`` admits None.
    """

    name: str
    kind: str
    default: Any
    doc: str
    unit: str = ""
    low: float | None = None
    high: float | None = None
    low_open: bool = False
    high_open: bool = False
    choices: tuple | None = None
    nullable: bool = False

    def describe_range(self) -> str:
        if self.choices:
            return "one of " + ", ".join(map(str, self.choices))
        if self.low is None and self.high is None:
            return self.kind
        lo = "-inf" if self.low is None else f"{self.low:g}"
        hi = "inf" if self.high is None else f"{self.high:g}"
        return f"{'(' if self.low_open else '['}{lo}, {hi}{')' if self.high_open else ']'}"

    def check(self, value: Any, where: str) -> Any:
        """Return the value (ints widened to float for float params) or raise ParameterError."""
        label = f"{where}: parameter {self.name!r}"
        if value is None:
            if self.nullable:
                return None
            raise ParameterError(f"{label} must not be empty")
        if self.kind != "any":
            ok_types = _TYPES[self.kind]
            if isinstance(value, bool) and self.kind != "bool":
                hint = (" (YAML reads a bare on/off/yes/no as a boolean: quote it)"
                        if self.kind == "str" else "")
                raise ParameterError(f"{label} must be {self.kind}, got a boolean{hint}")
            if not isinstance(value, ok_types):
                raise ParameterError(f"{label} must be {self.kind}, got {type(value).__name__} {value!r}")
        if self.kind == "float":
            value = float(value)
            if value != value or value in (float("inf"), float("-inf")):
                raise ParameterError(f"{label} must be a finite number, got {value!r}")
        if self.kind in ("float", "int"):
            bad_low = self.low is not None and (value <= self.low if self.low_open else value < self.low)
            bad_high = self.high is not None and (value >= self.high if self.high_open else value > self.high)
            if bad_low or bad_high:
                raise ParameterError(f"{label} = {value!r} is out of range {self.describe_range()}")
        if self.choices is not None and value not in self.choices:
            raise ParameterError(f"{label} = {value!r} is not {self.describe_range()}")
        if self.kind == "list":
            value = list(value)
        return value


def closest_name(name: str, known: Sequence[str]) -> str:
    """' (did you mean X?)' when a known name is close to ``name``, else ''."""
    match = difflib.get_close_matches(name, list(known), n=1, cutoff=0.6)
    return f" (did you mean {match[0]!r}?)" if match else ""


def validate_params(specs: Sequence[Param], given: dict, where: str) -> dict:
    """Check ``given`` against ``specs``: unknown names and bad values raise ParameterError.

    Returns a new dict with every declared parameter, defaults filled in, in declaration order.
    """
    by_name = {p.name: p for p in specs}
    for key in given:
        if key not in by_name:
            known = ", ".join(by_name) or "none"
            raise ParameterError(
                f"{where}: unknown parameter {key!r}{closest_name(key, list(by_name))}; known: {known}"
            )
    return {p.name: p.check(given.get(p.name, p.default), where) for p in specs}


def parse_cli_value(text: str) -> Any:
    """Parse a ``k=v`` value from the command line: YAML scalars/lists (safe_load)."""
    import yaml

    try:
        return yaml.safe_load(text)
    except yaml.YAMLError:
        return text


def parse_cli_params(pairs: Sequence[str] | None) -> dict:
    out = {}
    for pair in pairs or ():
        if "=" not in pair:
            raise ParameterError(f"--param {pair!r}: expected name=value")
        k, v = pair.split("=", 1)
        out[k.strip()] = parse_cli_value(v)
    return out
