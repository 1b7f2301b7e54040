"""Physical parameters: unit, default with its source, validated range, and the one check.

Every number a user can set (scenario file, ROS parameter, controller vector ``q``) is described
by a :class:`Spec`. :func:`check` is the single validation used by the core, the scenario loader
and the nodes' parameter descriptors.
"""
from __future__ import annotations

import math
import reprlib
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

BAR = 1.0e5
"""Pa per bar."""
G = 9.81
"""Gravitational acceleration [m/s^2]."""


class ParameterError(ValueError):
    """A parameter is unknown, of the wrong type, not finite or out of its range."""


_SHORT = reprlib.Repr()
_SHORT.maxstring = _SHORT.maxother = _SHORT.maxlong = 40
_SHORT.maxlist = _SHORT.maxtuple = _SHORT.maxdict = _SHORT.maxset = 4
_SHORT.maxlevel = 2


def short(value: object) -> str:
    """A bounded, one-line ``repr`` of a user-given value (however large or deep it is)."""
    try:
        text = _SHORT.repr(value)
    except (ValueError, RecursionError):  # e.g. an int beyond the interpreter's digit limit
        text = f"<{type(value).__name__}>"
    return " ".join(text.split())


def key_names(keys: Iterable[object]) -> str:
    """Comma-separated names of mapping keys of any type, sorted, each bounded."""
    return ", ".join(sorted(k if isinstance(k, str) and len(k) <= 40 else short(k)
                            for k in keys))


@dataclass(frozen=True)
class Spec:
    """One physical parameter: ``default`` in ``unit``, allowed closed range ``[lo, hi]``."""

    unit: str
    default: float
    lo: float
    hi: float
    source: str
    description: str = ""
    integer: bool = False

    def range_text(self) -> str:
        unit = "" if self.unit == "1" else f" {self.unit}"
        return f"[{self.lo:g}, {self.hi:g}]{unit}"


def check(name: str, value: object, spec: Spec) -> float:
    """Return ``value`` as float (or int) if it is a finite number inside ``spec``'s range."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(f"{name}: expected a number in {spec.range_text()}, "
                             f"got {type(value).__name__} {short(value)}")
    try:
        x = float(value)
    except OverflowError:  # an integer beyond the float range
        raise ParameterError(f"{name}: {short(value)} is outside the allowed range "
                             f"{spec.range_text()}") from None
    if not math.isfinite(x):
        raise ParameterError(f"{name}: {short(value)} is not finite; allowed {spec.range_text()}")
    if spec.integer and x != int(x):
        raise ParameterError(f"{name}: expected an integer in {spec.range_text()}, "
                             f"got {short(value)}")
    if not spec.lo <= x <= spec.hi:
        raise ParameterError(f"{name}: {x:g} is outside the allowed range {spec.range_text()}")
    return int(x) if spec.integer else x


def check_all(section: str, values: Mapping[str, object], specs: Mapping[str, Spec]) -> dict:
    """Validate a mapping against ``specs``: unknown keys are errors, missing keys get defaults."""
    unknown = set(values) - set(specs)
    if unknown:
        raise ParameterError(
            f"{section}: unknown key(s) {key_names(unknown)}; allowed: {key_names(specs)}")
    out = {k: (int(s.default) if s.integer else float(s.default)) for k, s in specs.items()}
    for k, v in values.items():
        out[k] = check(f"{section}.{k}", v, specs[k])
    return out


def defaults(specs: Mapping[str, Spec]) -> dict:
    """The default value of every parameter in ``specs``."""
    return check_all("defaults", {}, specs)
