"""A rig's test programme: cases of a scenario, its changes, faults and criteria with limits.

A programme file (YAML)::

    name: WSP reference programme
    cases:
      - name: oil_spot                 # letters, digits, _ and -; the case's directory
        scenario: oil_spot             # a shipped scenario's name or a file (relative to this one)
        changes: {run: {v0: 13.89}}    # optional: sections or keys of the scenario replaced
        faults: [{kind: stuck_valve, axle: 1, t_s: 2.0}]   # optional (:data:`FAULTS`)
        criteria:                      # at least one (:data:`CRITERIA`)
          moving_locks: {max: 0, unit: "1", source: "where the limit comes from"}

Every limit has one bound (``max`` or ``min``), the criterion's unit and a ``source``: where it
comes from, or that it is not taken from a standard. Every problem is one line naming the case.
"""
from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import yaml

from antislip_ros.core import faults as core_faults
from antislip_ros.core.params import ParameterError, key_names, short
from antislip_ros.core.scenario import Scenario, load_scenario, scenario_path, shipped_scenarios
from msg_defs import contract

PROGRAMME_DIR = Path(__file__).resolve().parent.parent / "programmes"
DEFAULT_PROGRAMME = PROGRAMME_DIR / "wsp_programme.yaml"
MAX_FILE_BYTES = 1 << 20

CRITERIA = {
    "stopping_distance_m": ("m", "stopping distance"),
    "stopping_distance_extension_m": ("m", "stopping distance beyond the same stop on clean rail"),
    "stopping_distance_extension_pct": ("%", "stopping distance extension against clean rail"),
    "braking_time_s": ("s", "braking time"),
    "moving_locks": ("1", "locks with the coach above 1 m/s (kpi lock_speed)"),
    "max_locked_distance_m": ("m", "the largest travel of one wheelset locked"),
    "longest_slide_s": ("s", "the longest slide episode"),
    "largest_slide_energy_kj": ("kJ", "tread energy of the largest slide episode"),
    "slide_energy_kj": ("kJ", "tread energy of every slide episode"),
    "air_consumption_l": ("l", "free air let out through the dump valves"),
    "failsafe_reaction_s": ("s", "simulated time from a silent unit to its axle's fail-safe "
                                 "event"),
    "sensor_loss_reaction_s": ("s", "simulated time from a speed sensor's loss until the unit "
                                    "brakes its axle at p_h, without WSP, for the rest of the "
                                    "stop"),
}
"""Criterion -> (unit, what it measures); every one but the two ``*_reaction_s`` is the KPI of
that name (``antislip run --json``)."""
REACTIONS = {"failsafe_reaction_s": "silent_unit", "sensor_loss_reaction_s": "speed_sensor_loss"}
"""The reaction criteria, by the fault kind they time."""

FAULTS = {
    "silent_unit": "the axle's unit never answers: no controller is started for it, and the "
                   "plant sends the axle fail-safe (braking at p_h) before step 0",
    **{kind: f"the plant injects it (scenario section faults): {text}"
       for kind, text in core_faults.KINDS.items()},
}
"""Fault kinds a case may give, with what the rig does; all but ``silent_unit`` go into the
case's scenario (:mod:`antislip_ros.core.faults`), with their onset ``t_s`` or ``x_m``."""
SILENT_CONTROLLER_S = 20.0
"""The plant's controller_timeout [s] in a case with a silent unit (at most): it waits this long
for the unit's controller before it starts without it (the default 60 s is for slow machines; the
graph's own nodes are still waited for up to the discovery_timeout)."""

_NAME = re.compile(r"[A-Za-z0-9_-]{1,64}")
_CASE_KEYS = {"name", "description", "scenario", "changes", "faults", "criteria"}


@dataclass(frozen=True)
class Criterion:
    name: str
    bound: str
    """``max`` or ``min``."""
    limit: float
    unit: str
    source: str

    def judge(self, measured: float) -> str | None:
        """None when ``measured`` meets the limit, else the failure's text (measured vs limit)."""
        ok = (measured <= self.limit if self.bound == "max" else measured >= self.limit)
        if ok and math.isfinite(measured):
            return None
        op = ">" if self.bound == "max" else "<"
        unit = "" if self.unit == "1" else f" {self.unit}"
        return (f"{self.name} = {number(measured)}{unit} {op} {self.bound} "
                f"{number(self.limit)}{unit}")


@dataclass(frozen=True)
class Fault:
    kind: str
    axle: int
    onset: tuple = ()
    """``(("t_s", S),)`` or ``(("x_m", M),)`` of a fault the plant injects; none: from t = 0."""
    settings: tuple = ()
    """The keys of its kind (``(("periods", 5),)``, :data:`core.faults.KIND_KEYS`), as given."""


@dataclass(frozen=True)
class Case:
    name: str
    description: str
    scenario: Scenario
    scenario_name: str
    faults: tuple
    criteria: tuple

    @property
    def silent_axles(self) -> tuple:
        return tuple(f.axle for f in self.faults if f.kind == "silent_unit")


@dataclass(frozen=True)
class Programme:
    name: str
    path: Path
    cases: tuple


def number(x: float) -> str:
    """A figure as the verdicts print it."""
    return "none" if not math.isfinite(x) else f"{x:.4g}"


def load_programme(path=None) -> Programme:
    """Read and check the programme ``path`` (None: the shipped one); a one-line
    :class:`ParameterError` naming the file for every problem."""
    path = Path(DEFAULT_PROGRAMME if path is None else path)
    try:
        return _load(path)
    except ParameterError as exc:
        raise ParameterError(f"programme {path}: {exc}") from None


def _load(path: Path) -> Programme:
    try:
        with open(path, "rb") as f:
            raw = f.read(MAX_FILE_BYTES + 1)
    except OSError as exc:
        raise ParameterError(exc.strerror or str(exc)) from None
    if len(raw) > MAX_FILE_BYTES:
        raise ParameterError(f"larger than {MAX_FILE_BYTES} bytes")
    try:
        doc = yaml.safe_load(raw.decode("utf-8"))
    except UnicodeDecodeError:
        raise ParameterError("not a text file (UTF-8)") from None
    except yaml.YAMLError as exc:
        raise ParameterError("not YAML: " + " ".join(str(exc).split())[:200]) from None
    if not isinstance(doc, Mapping):
        raise ParameterError("expected a mapping with 'cases'")
    unknown = set(doc) - {"name", "cases"}
    if unknown:
        raise ParameterError(f"unknown key(s) {key_names(unknown)}; allowed: name, cases")
    cases = doc.get("cases")
    if not isinstance(cases, list) or not cases:
        raise ParameterError("'cases' must be a non-empty list")
    out, names = [], set()
    for i, item in enumerate(cases):
        case = _case(item, i, path.parent)
        if case.name in names:
            raise ParameterError(f"case {case.name}: a second case of that name")
        names.add(case.name)
        out.append(case)
    return Programme(str(doc.get("name") or path.stem), path, tuple(out))


def _case(item, i: int, base: Path) -> Case:
    if not isinstance(item, Mapping):
        raise ParameterError(f"case {i + 1}: expected a mapping, got {short(item)}")
    name = item.get("name")
    if not isinstance(name, str) or not _NAME.fullmatch(name):
        raise ParameterError(f"case {i + 1}: 'name' must be 1 to 64 letters, digits, _ or -, "
                             f"got {short(name)}")
    try:
        unknown = set(item) - _CASE_KEYS
        if unknown:
            raise ParameterError(f"unknown key(s) {key_names(unknown)}; allowed: "
                                 f"{key_names(_CASE_KEYS)}")
        scenario_name = item.get("scenario")
        if not isinstance(scenario_name, str) or not scenario_name:
            raise ParameterError("'scenario' must be a shipped scenario's name or a file")
        scenario = _scenario(scenario_name, item.get("changes") or {}, base)
        faults = tuple(_fault(f"faults[{j}]", f) for j, f in enumerate(_list(item, "faults")))
        injected = [{"kind": f.kind, "axle": f.axle, **dict(f.onset), **dict(f.settings)}
                    for f in faults if f.kind in core_faults.KINDS]
        if injected:
            scenario = scenario.replace(faults=[*scenario.to_dict()["faults"], *injected])
        criteria = item.get("criteria")
        if not isinstance(criteria, Mapping) or not criteria:
            raise ParameterError("'criteria' must be a non-empty mapping of criterion: limit")
        crit = tuple(_criterion(k, v) for k, v in criteria.items())
        for c in crit:
            kind = REACTIONS.get(c.name)
            if kind and not any(f.kind == kind for f in faults):
                raise ParameterError(f"{c.name} needs a fault {kind}")
        return Case(name, str(item.get("description") or ""), scenario, scenario_name, faults,
                    crit)
    except ParameterError as exc:
        raise ParameterError(f"case {name}: {exc}") from None


def _list(item, key) -> list:
    value = item.get(key) or []
    if not isinstance(value, list):
        raise ParameterError(f"'{key}' must be a list")
    return value


def _scenario(name: str, changes, base: Path) -> Scenario:
    path = Path(name)
    if not path.is_absolute() and (base / path).is_file():
        path = base / path
    elif not scenario_path(name).is_file():
        raise ParameterError(f"unknown scenario {short(name)}: neither a file nor a shipped "
                             f"scenario ({', '.join(shipped_scenarios())})")
    else:
        path = scenario_path(name)
    scenario = load_scenario(path)
    if not isinstance(changes, Mapping):
        raise ParameterError(f"'changes' must be a mapping of scenario sections, got "
                             f"{short(changes)}")
    try:
        return scenario.replace(**changes) if changes else scenario
    except ParameterError as exc:
        raise ParameterError(f"changes: {exc}") from None


def _fault(name: str, item) -> Fault:
    if not isinstance(item, Mapping) or not {"kind", "axle"} <= set(item):
        raise ParameterError(f"a fault is {{kind: KIND, axle: N}} with t_s or x_m for a fault "
                             f"the plant injects, got {short(item)}")
    if item["kind"] not in FAULTS:
        raise ParameterError(f"unknown fault kind {short(item['kind'])}; allowed: "
                             f"{', '.join(FAULTS)}")
    if item["axle"] not in contract.AXLES or isinstance(item["axle"], bool):
        raise ParameterError(f"fault axle must be one of {list(contract.AXLES)}, got "
                             f"{short(item['axle'])}")
    onset = {k: item[k] for k in ("t_s", "x_m") if k in item}
    if item["kind"] == "silent_unit":
        if onset:
            raise ParameterError("a silent_unit is silent from the start: no t_s or x_m")
        if set(item) - {"kind", "axle"}:
            raise ParameterError(f"unknown key(s) {key_names(set(item) - {'kind', 'axle'})} "
                                 "for silent_unit; allowed: kind, axle")
        return Fault("silent_unit", int(item["axle"]))
    checked = core_faults.check_fault(name, item)
    return Fault(item["kind"], int(item["axle"]), tuple((k, checked[k]) for k in onset),
                 tuple((k, checked[k]) for k in item if k in core_faults.KIND_KEYS[item["kind"]]))


def _criterion(name, limit) -> Criterion:
    if name not in CRITERIA:
        raise ParameterError(f"unknown criterion {short(name)}; allowed: {', '.join(CRITERIA)}")
    unit = CRITERIA[name][0]
    if not isinstance(limit, Mapping):
        raise ParameterError(f"{name}: expected {{max: X, unit: {unit}, source: ...}}, got "
                             f"{short(limit)}")
    unknown = set(limit) - {"max", "min", "unit", "source"}
    if unknown:
        raise ParameterError(f"{name}: unknown key(s) {key_names(unknown)}")
    bounds = [b for b in ("max", "min") if b in limit]
    if len(bounds) != 1:
        raise ParameterError(f"{name}: give exactly one of max, min")
    value = limit[bounds[0]]
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ParameterError(f"{name}: {bounds[0]} must be a finite number, got {short(value)}")
    if "unit" not in limit:
        raise ParameterError(f"{name}: limit without unit (expected unit: {unit!r})")
    if str(limit["unit"]) != unit:
        raise ParameterError(f"{name}: unit {short(limit['unit'])}, expected {unit!r}")
    source = limit.get("source")
    if not isinstance(source, str) or not source.strip():
        raise ParameterError(f"{name}: 'source' must say where the limit comes from (or that "
                             "it is not taken from a standard)")
    return Criterion(name, bounds[0], float(value), unit, source.strip())


def measure(case: Case, kpi: dict, report: dict) -> dict:
    """Each criterion's measured value of a completed run (``kpi``: the run's KPI object,
    ``report``: the plant's end-of-run report)."""
    out = {}
    for c in case.criteria:
        if c.name == "failsafe_reaction_s":
            first = {}
            for e in report.get("failsafe_events", []):
                if e["event"] == "failsafe":
                    first.setdefault(e["axle"], e["t_s"])
            out[c.name] = max(first.get(f.axle, math.inf) for f in case.faults
                              if f.kind == "silent_unit")
        elif c.name == "sensor_loss_reaction_s":
            reactions = [f.get("reaction_s") for f in report.get("faults", [])
                         if f["kind"] == "speed_sensor_loss"]
            out[c.name] = max((math.inf if r is None else r for r in reactions),
                              default=math.inf)
        else:
            out[c.name] = float(kpi[c.name])
    return out
