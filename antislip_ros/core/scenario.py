"""Scenarios: a validated, complete description of one braking stop.

A scenario file is YAML with the sections of :data:`SECTIONS` (among them ``contamination``, the
process that draws contaminated patches per seed, and ``recovery``, the rail cleaning by dissipated
energy) plus ``patches`` (fixed contaminated track patches), ``coupler`` (a force time series
from neighbouring vehicles), ``control`` (strategy, measurement, safety timer, ``q``,
estimator) and ``faults`` (what the plant injects per axle, :mod:`.faults`). ``track.dry_set``
names the Polach set of the clean rail, the defaults of the track's ``base_*`` keys
(:data:`~antislip_ros.core.adhesion.DRY_SETS`). Every key is checked against its
:class:`~antislip_ros.core.params.Spec`; an unknown key, a wrong type, NaN or a value out of range
is a :class:`ParameterError` naming the key and the allowed range, raised before anything runs.
The built-in default is ``antislip_ros/scenarios/oil_spot.yaml``; :func:`load_scenario` takes a
path or the bare name of a shipped scenario (:func:`shipped_scenarios`).

Bad input of any kind is a :class:`ParameterError` of one line, never another exception: a file
larger than :data:`MAX_FILE_BYTES`, not UTF-8, empty, with duplicate keys, YAML aliases (refused
outright: no alias expansion, so no "billion laughs"), more than :data:`MAX_NODES` nodes or deeper
than :data:`MAX_DEPTH`. Beyond the per-key ranges, :func:`check_consistency` refuses combinations
the model cannot run: an integration substep above its stability bound, a track grid shorter than
a slow stop, a brake demand that does not clamp the pads, pads whose static friction is below
their kinetic, a patch beyond the track's end, a contamination process without a class to draw or
starting beyond the track.
"""
from __future__ import annotations

import copy
import math
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from itertools import pairwise
from pathlib import Path

import yaml

from . import control, estimator, faults
from .adhesion import CONTACT_SPECS, DRY_SETS, P_SPECS, SLIDING_MODELS
from .params import BAR, ParameterError, Spec, check, check_all, key_names, short
from .pneumatics import CYLINDER_SPECS, DISTRIBUTOR_SPECS, FULL_BAR, P_FULL
from .recovery import RECOVERY_SPECS
from .supply import MODELS as SUPPLY_MODELS
from .supply import SUPPLY_SPECS
from .tribology import CLASSES, CONTAMINATION_SPECS
from .valves import MODELS, VALVE_SPECS
from .vehicle import BRAKE_SPECS, PAD_MODELS, VEHICLE_SPECS

SCENARIO_DIR = Path(__file__).resolve().parent.parent / "scenarios"
DEFAULT_SCENARIO = SCENARIO_DIR / "oil_spot.yaml"

MAX_FILE_BYTES = 1 << 20
"""A scenario file is refused above 1 MiB (the shipped ones are under 1 kB; a coupler series of
10^4 samples is about 0.2 MB)."""
MAX_NODES = 200_000
"""YAML nodes (scalars, lists, mappings) a scenario file may hold."""
MAX_DEPTH = 32
"""Nesting depth a scenario file may have (a scenario needs 4)."""
STABILITY_LIMIT = 2.0
"""Bound of ``h*omega`` for the semi-implicit Euler step of the spring-mass chain (see
:func:`step_stability`)."""
A_MIN_TRACK = 0.6
"""Deceleration [m/s^2] of the slow stop the track grid must cover: about half the 1.1 m/s^2
design deceleration and below the slowest shipped stop (0.76 m/s^2, two_tact on the oily
section). A stop that is slower still runs off the grid and sees its last value."""

RUN_SPECS = {
    "v0": Spec("m/s", 22.22, 1.0, 70.0, "80 km/h; see the default scenario file for the choice",
               "speed when braking starts"),
    "dt": Spec("s", 0.01, 1e-3, 0.1, "10 ms, a common WSP control period (typical)",
               "control period"),
    "substeps": Spec("1", 4, 1, 50,
                     "2.5 ms integration step: every strategy's stopping distance on oil_spot, "
                     "oily_section and oil over the whole stop agrees with 8 and 16 substeps "
                     "within 0.5 % (2 substeps leave quadratic and three_tact 0.6 and 0.9 % off "
                     "on the whole-stop oil); stable far below the bound h*omega < 2",
                     "integration substeps per control period", integer=True),
    "max_time": Spec("s", 120.0, 1.0, 1200.0, "far beyond any service stop from 250 km/h",
                     "simulated time after which a run ends without standstill"),
    "seed": Spec("1", 1, 0, 2**31 - 1, "any",
                 "seed of the tribology field and wheel-load fluctuation", integer=True),
    "demand_pressure": Spec("Pa", P_FULL, 0.0, 6.0 * BAR, f"full service braking, UIC {FULL_BAR}",
                            "brake demand as cylinder pressure"),
    "demand_start": Spec("s", 0.0, 0.0, 60.0, "braking starts at once",
                         "time of the brake demand step"),
}

TRACK_SPECS = {
    "start_m": Spec("m", -40.0, -1000.0, 0.0, "behind the rearmost axle at the start",
                    "first grid point"),
    "end_m": Spec("m", 800.0, 10.0, 20000.0, "beyond the longest expected stop",
                  "last grid point"),
    "grid_step_m": Spec("m", 0.5, 0.01, 5.0,
                        "a twentieth of the correlation length "
                        "(patches are exact, not on the grid)",
                        "grid spacing of the random field and of the wheel-load fluctuation"),
    "correlation_length_m": Spec("m", 10.0, 0.1, 1000.0,
                                 "typical: adhesion varies over tens of metres "
                                 "on nominally clean rail",
                                 "correlation length of the random variation"),
    **{f"base_{k}": s for k, s in P_SPECS.items()},
    "sigma_mu_0": Spec("1", 0.08, 0.0, 1.0, "typical scatter of dry-rail peak adhesion",
                       "log-std of mu_0"),
    "sigma_k_A": Spec("1", 0.10, 0.0, 1.0, "typical", "log-std of k_A"),
    "sigma_k_S": Spec("1", 0.10, 0.0, 1.0, "typical", "log-std of k_S"),
    "sigma_A": Spec("1", 0.0, 0.0, 1.0, "held at the base value", "log-std of A"),
    "sigma_B": Spec("1", 0.0, 0.0, 1.0, "held at the base value", "log-std of B"),
}

_OIL = ("no published oily set: Polach's wet shape with mu_0 lowered to give peak adhesion "
        "about 0.055")
_WET = "Polach (2005) wet set"
PATCH_SPECS = {
    "start_m": Spec("m", 100.0, -1000.0, 20000.0, "see the scenario file",
                    "where the patch begins"),
    "length_m": Spec("m", 4.7, 0.01, 21000.0, "paper section 5: a 4.7 m oil spot",
                     "patch length (at most the longest track)"),
    "edge_m": Spec("m", 0.1, 0.0, 10.0, "typical smeared edge",
                   "width of the linear transition at each end"),
    "mu_0": Spec("1", 0.06, P_SPECS["mu_0"].lo, P_SPECS["mu_0"].hi, _OIL,
                 P_SPECS["mu_0"].description),
    "k_A": Spec("1", 0.30, P_SPECS["k_A"].lo, P_SPECS["k_A"].hi, _WET,
                P_SPECS["k_A"].description),
    "k_S": Spec("1", 0.10, P_SPECS["k_S"].lo, P_SPECS["k_S"].hi, _WET,
                P_SPECS["k_S"].description),
    "A": Spec("1", 0.40, P_SPECS["A"].lo, P_SPECS["A"].hi, _WET, P_SPECS["A"].description),
    "B": Spec("s/m", 0.20, P_SPECS["B"].lo, P_SPECS["B"].hi, _WET, P_SPECS["B"].description),
}

SECTIONS = {
    "run": RUN_SPECS,
    "vehicle": VEHICLE_SPECS,
    "brake": BRAKE_SPECS,
    "distributor": DISTRIBUTOR_SPECS,
    "cylinder": CYLINDER_SPECS,
    "valves": VALVE_SPECS,
    "supply": SUPPLY_SPECS,
    "adhesion": CONTACT_SPECS,
    "track": TRACK_SPECS,
    "contamination": CONTAMINATION_SPECS,
    "recovery": RECOVERY_SPECS,
}
"""Sections whose values are plain numbers, each with its table of Specs."""

CHOICES = {("cylinder", "model"): MODELS, ("supply", "model"): SUPPLY_MODELS,
           ("adhesion", "sliding_model"): SLIDING_MODELS, ("brake", "pad_model"): PAD_MODELS}
"""The string keys of those sections, by (section, key), with their values (the first the
default): the cylinder valves (:mod:`.valves`), the brake-air supply (:mod:`.supply`), a sliding
wheel's friction (:data:`.adhesion.SLIDING_MODELS`), the pads' friction
(:data:`.vehicle.PAD_MODELS`)."""

MEASUREMENTS = ("true", "estimated")
"""``true``: controllers see the plant's creepage and angular acceleration (the paper's setting);
``estimated``: they estimate them from the four wheel speeds, as real devices do."""

_COUPLER_FORCE = Spec("N", 0.0, -1e6, 1e6, "draw and buffer gear forces stay well below 1 MN",
                      "coupler force on the body, positive forward (pushed by the train behind)")
_COUPLER_TIME = Spec("s", 0.0, 0.0, 1200.0, "simulated time", "time of a coupler force sample")
_PATCH_KEYS = set(PATCH_SPECS) | {"name"}
LISTS = ("patches", "faults")
"""The sections that are lists of mappings, flattened as ``name.<index>.<key>``."""


@dataclass(frozen=True)
class Scenario:
    """A fully validated scenario. Build it with :func:`load_scenario` or :meth:`from_dict`."""

    run: dict
    vehicle: dict
    brake: dict
    distributor: dict
    cylinder: dict
    valves: dict
    supply: dict
    adhesion: dict
    track: dict
    contamination: dict
    recovery: dict
    patches: tuple = ()
    coupler: dict = field(default_factory=lambda: {"time_s": [], "force_N": []})
    control: dict = field(default_factory=dict)
    faults: tuple = ()

    @classmethod
    def from_dict(cls, data: Mapping) -> Scenario:
        """Validate a nested mapping (the parsed YAML); missing keys take their defaults."""
        if data is None:
            data = {}
        if not isinstance(data, Mapping):
            raise ParameterError(
                f"scenario: expected a mapping of sections, got {type(data).__name__}")
        allowed = set(SECTIONS) | {"patches", "coupler", "control", "faults"}
        unknown = set(data) - allowed
        if unknown:
            raise ParameterError(f"scenario: unknown section(s) {key_names(unknown)}; "
                                 f"allowed: {key_names(allowed)}")
        given = {name: dict(_mapping(name, data.get(name))) for name in SECTIONS}
        chosen = {(name, key): _choice(f"{name}.{key}", given[name].pop(key, choices[0]),
                                       choices)
                  for (name, key), choices in CHOICES.items()}
        dry = _choice("track.dry_set", given["track"].pop("dry_set", "polach"),
                      tuple(DRY_SETS))
        given["track"] = {**_dry_base(dry), **given["track"]}
        sections = {name: check_all(name, given[name], specs) for name, specs in SECTIONS.items()}
        for (name, key), value in chosen.items():
            sections[name][key] = value
        sections["track"]["dry_set"] = dry
        patches = _patches(data.get("patches", []))
        check_consistency(sections, patches)
        return cls(**sections, patches=patches, coupler=_coupler(data.get("coupler")),
                   control=_control(data.get("control")),
                   faults=faults.validate(data.get("faults")))

    def to_dict(self) -> dict:
        """The nested mapping that :meth:`from_dict` reads back to an equal scenario."""
        out = {name: dict(getattr(self, name)) for name in SECTIONS}
        out["patches"] = [dict(p) for p in self.patches]
        out["coupler"] = copy.deepcopy(self.coupler)
        out["control"] = copy.deepcopy(self.control)
        out["faults"] = [dict(f) for f in self.faults]
        return out

    def replace(self, **changes) -> Scenario:
        """A copy with whole sections or single keys changed, e.g. ``replace(run={'v0': 10})``.

        A new ``track.dry_set`` brings its own ``base_*`` values, but those given with it."""
        data = self.to_dict()
        track = changes.get("track")
        if isinstance(track, Mapping) and "dry_set" in track:
            base = _dry_base("polach")
            data["track"] = {k: v for k, v in data["track"].items() if k not in base}
        for name, value in changes.items():
            if isinstance(value, Mapping) and isinstance(data.get(name), dict):
                data[name].update(value)
            else:
                data[name] = value
        return Scenario.from_dict(data)

    def flat(self) -> dict:
        """``'section.key' -> value`` for every setting (lists for the coupler series)."""
        return _flatten(self.to_dict())

    @classmethod
    def from_flat(cls, flat: Mapping) -> Scenario:
        """Inverse of :meth:`flat`; keys are validated like a scenario file's."""
        return cls.from_dict(_unflatten(flat))

    @property
    def strategy(self) -> str:
        return self.control["strategy"]

    def with_strategy(self, strategy: str) -> Scenario:
        """This scenario with the controller ``strategy``: its own ``q`` if the strategy is the
        scenario's, else the strategy's default ``q`` (changing the strategy resets ``q``)."""
        if strategy == self.strategy:
            return self
        return self.replace(control={"strategy": strategy, "q": {}})


def step_stability(sections: Mapping) -> tuple[float, int]:
    """``(h*omega, least substeps)`` of the integration substep ``h = dt/substeps``.

    The bodies (wheelsets, bogie frames, car body) form a spring-damper chain integrated by
    semi-implicit Euler. For one oscillator of stiffness rate ``w^2 = k/m`` and damping rate
    ``g = c/m`` that step is stable iff ``(h*w)^2 + 2*h*g < 4``; ``omega`` here is the
    equivalent ``sqrt((h*w)^2 + 2*h*g) / h`` (stable below :data:`STABILITY_LIMIT`), with
    ``w^2`` and ``g`` bounded (Gershgorin) by twice the stiffness and damping attached to a body
    over its mass, the largest of the three bodies. On the default coach (13 Hz guidance mode)
    ``h = 5 ms`` gives about 1.0.
    """
    v, run = sections["vehicle"], sections["run"]
    bodies = ((v["m_wheelset"], v["k_guidance"], v["c_guidance"]),
              (v["m_bogie"], 2 * v["k_guidance"] + v["k_secondary"],
               2 * v["c_guidance"] + v["c_secondary"]),
              (v["m_body"], 2 * v["k_secondary"], 2 * v["c_secondary"]))
    w2 = max(2 * k / m for m, k, _ in bodies)
    g = max(2 * c / m for m, _, c in bodies)

    def h_omega(h):
        return math.sqrt(h * h * w2 + 2 * h * g)

    # the largest h with h_omega(h) = STABILITY_LIMIT: the root of w2 h^2 + 2 g h - 4 = 0
    h_max = (-g + math.sqrt(g * g + STABILITY_LIMIT ** 2 * w2)) / w2
    return h_omega(run["dt"] / run["substeps"]), math.ceil(run["dt"] / h_max)


def check_consistency(sections: Mapping, patches=()) -> None:
    """Refuse combinations of individually valid values that the model cannot run sensibly."""
    run, track, vehicle = sections["run"], sections["track"], sections["vehicle"]
    h_omega, least = step_stability(sections)
    if h_omega >= STABILITY_LIMIT:
        raise ParameterError(
            f"run.substeps: {run['substeps']} substeps of dt = {run['dt']:g} s give an "
            f"integration step h*omega = {h_omega:.3g} (stable below {STABILITY_LIMIT:g}); "
            f"use at least {least} substeps or a smaller dt")
    if track["end_m"] <= track["start_m"]:
        raise ParameterError(f"track.end_m: {track['end_m']:g} m must be beyond track.start_m "
                             f"= {track['start_m']:g} m")
    lead = vehicle["bogie_distance"] / 2 + vehicle["axle_spacing"] / 2
    need = run["v0"] ** 2 / (2 * A_MIN_TRACK) + lead
    if track["end_m"] < need:
        raise ParameterError(
            f"track.end_m: {track['end_m']:g} m ends before a stop from v0 = {run['v0']:g} m/s "
            f"can end: a stop at {A_MIN_TRACK:g} m/s^2 (about half the design deceleration) "
            f"needs {need:.0f} m for the leading axle; set track.end_m >= {math.ceil(need)}")
    clamp = sections["brake"]["return_pressure"]
    if run["demand_pressure"] <= clamp:
        raise ParameterError(
            f"run.demand_pressure: {run['demand_pressure']:g} Pa does not brake (the pads clamp "
            f"only above brake.return_pressure = {clamp:g} Pa): the run would coast until "
            f"run.max_time")
    if run["demand_start"] >= run["max_time"]:
        raise ParameterError(
            f"run.demand_start: {run['demand_start']:g} s is not before run.max_time = "
            f"{run['max_time']:g} s: the run would end before the brake is applied")
    brake = sections["brake"]
    if brake["pad_model"] == "speed" and brake["pad_friction_static"] < brake["pad_friction_low"]:
        raise ParameterError(
            f"brake.pad_friction_static: {brake['pad_friction_static']:g} is below "
            f"brake.pad_friction_low = {brake['pad_friction_low']:g}: a held disc would hold "
            f"less than it brakes a turning one")
    _check_track_contents(track, sections["contamination"], patches)


def _check_track_contents(track, contamination, patches) -> None:
    """Fixed patches and the contamination process lie on the track."""
    for i, patch in enumerate(patches):
        end = patch["start_m"] + patch["length_m"]
        if end > track["end_m"]:
            raise ParameterError(
                f"patches[{i}]: ends at {end:g} m, beyond track.end_m = {track['end_m']:g} m; "
                f"shorten or move it, or extend the track")
    if contamination["from_m"] > track["end_m"]:
        raise ParameterError(
            f"contamination.from_m: {contamination['from_m']:g} m is beyond track.end_m = "
            f"{track['end_m']:g} m")
    shares = [contamination[f"share_{k}"] for k in CLASSES]
    if contamination["rate_per_km"] > 0.0 and not any(shares):
        raise ParameterError(
            "contamination: rate_per_km > 0 but every share_* is 0: set the share of at least "
            f"one class ({', '.join(CLASSES)})")


def shipped_scenarios() -> dict[str, Path]:
    """The scenarios shipped in ``antislip_ros/scenarios/``, by name (file name without .yaml)."""
    return {p.stem: p for p in sorted(SCENARIO_DIR.glob("*.yaml"))}


def scenario_path(name) -> Path:
    """The file of ``name``: a path as given, or a shipped scenario's bare name (``oil_spot``)
    when no such file exists; ``None`` gives the built-in default."""
    if name is None:
        return DEFAULT_SCENARIO
    path = Path(name)
    shipped = shipped_scenarios()
    if not path.exists() and str(name) in shipped:
        return shipped[str(name)]
    return path


def load_scenario(path=None) -> Scenario:
    """Read and validate a scenario file or shipped scenario (see :func:`scenario_path`);
    ``None`` gives the built-in default.

    Every problem is a one-line :class:`ParameterError` naming the file (see the module text)."""
    path = scenario_path(path)
    try:
        return _load(path)
    except ParameterError as exc:
        raise ParameterError(f"scenario file {path}: {exc}") from None


def scenario_from_args(args, strategy: str | None = None) -> Scenario:
    """The scenario of a command line (``antislip simulate``, ``antislip run``): the file
    ``args.scenario`` (None: the built-in default) with ``args.seed`` and ``args.measurement``
    if given, and with ``strategy`` if given (:meth:`Scenario.with_strategy`)."""
    scenario = load_scenario(args.scenario)
    changes = {}
    if args.seed is not None:
        changes["run"] = {"seed": args.seed}
    if args.measurement is not None:
        changes["control"] = {"measurement": args.measurement}
    scenario = scenario.replace(**changes) if changes else scenario
    return scenario if strategy is None else scenario.with_strategy(strategy)


def _load(path: Path) -> Scenario:
    try:
        with open(path, "rb") as f:
            raw = f.read(MAX_FILE_BYTES + 1)
    except FileNotFoundError as exc:
        raise ParameterError(f"{exc.strerror}; the shipped scenarios, by name: "
                             f"{', '.join(shipped_scenarios())}") from None
    except OSError as exc:
        raise ParameterError(exc.strerror or str(exc)) from None
    if len(raw) > MAX_FILE_BYTES:
        raise ParameterError(f"larger than the limit of {MAX_FILE_BYTES} bytes")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ParameterError(f"not UTF-8 text (byte {exc.start}: {raw[exc.start]:#04x})") from None
    try:
        data = yaml.load(text, Loader=_Loader)
    except yaml.MarkedYAMLError as exc:
        where = exc.problem_mark or exc.context_mark
        at = f" (line {where.line + 1}, column {where.column + 1})" if where else ""
        raise ParameterError(f"not valid YAML: {_one_line(exc.problem or exc.context)}{at}") \
            from None
    except (yaml.YAMLError, ValueError, TypeError, RecursionError, MemoryError) as exc:
        raise ParameterError(f"not valid YAML: {_one_line(exc) or type(exc).__name__}") from None
    if data is None:
        raise ParameterError("empty document (write {} for a scenario of all defaults)")
    return Scenario.from_dict(data)


def _one_line(text, limit=200) -> str:
    text = " ".join(str(text).split())
    return text if len(text) <= limit else text[:limit] + "..."


class _Loader(yaml.SafeLoader):
    """YAML with the YAML 1.2 float syntax too: ``3.8e5`` is a number, not a string.

    Refuses aliases, duplicate keys, more than :data:`MAX_NODES` nodes and nesting deeper than
    :data:`MAX_DEPTH`."""

    def __init__(self, stream):
        super().__init__(stream)
        self._nodes = 0
        self._depth = 0

    def compose_node(self, parent, index):
        if self.check_event(yaml.AliasEvent):
            event = self.peek_event()
            raise yaml.composer.ComposerError(
                None, None, f"alias *{event.anchor} refused: scenario files may not use "
                "anchors and aliases", event.start_mark)
        self._nodes += 1
        if self._nodes > MAX_NODES:
            raise yaml.composer.ComposerError(None, None, f"more than {MAX_NODES} nodes",
                                              self.peek_event().start_mark)
        self._depth += 1
        try:
            if self._depth > MAX_DEPTH:
                raise yaml.composer.ComposerError(None, None, f"nested deeper than {MAX_DEPTH}",
                                                  self.peek_event().start_mark)
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1

    def construct_mapping(self, node, deep=False):
        if isinstance(node, yaml.MappingNode):
            seen = set()
            for key_node, _ in node.value:
                if key_node.tag == "tag:yaml.org,2002:merge":
                    continue
                key = self.construct_object(key_node, deep=True)
                try:
                    duplicate = key in seen
                    seen.add(key)
                except TypeError:  # unhashable: the base class refuses it
                    continue
                if duplicate:
                    raise yaml.constructor.ConstructorError(
                        None, None, f"duplicate key {short(key)}", key_node.start_mark)
        return super().construct_mapping(node, deep=deep)


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
    list("-+0123456789"))


def _mapping(name, value):
    if value is None:
        return {}
    if not isinstance(value, Mapping):
        raise ParameterError(f"{name}: expected a mapping of keys, got {type(value).__name__}")
    return value


def _dry_base(name: str) -> dict:
    """The ``track.base_*`` values of dry set ``name`` (:data:`adhesion.DRY_SETS`)."""
    return {f"base_{k}": s.default for k, s in DRY_SETS[name].items()}


def _choice(name, value, allowed):
    if value not in allowed:
        raise ParameterError(f"{name}: {short(value)} is not one of {', '.join(allowed)}")
    return value


def _patches(items) -> tuple:
    if not isinstance(items, list):
        raise ParameterError(f"patches: expected a list of patches, got {type(items).__name__}")
    out = []
    for i, item in enumerate(items):
        item = dict(_mapping(f"patches[{i}]", item))
        name = item.pop("name", f"patch {i}")
        if not isinstance(name, str):
            raise ParameterError(f"patches[{i}].name: expected a string, "
                                 f"got {type(name).__name__} {short(name)}")
        patch = check_all(f"patches[{i}]", item, PATCH_SPECS)
        out.append({"name": name, **patch})
    return tuple(out)


def _coupler(value) -> dict:
    value = dict(_mapping("coupler", value))
    unknown = set(value) - {"time_s", "force_N"}
    if unknown:
        raise ParameterError(
            f"coupler: unknown key(s) {key_names(unknown)}; allowed: force_N, time_s")
    times, forces = value.get("time_s", []), value.get("force_N", [])
    if not isinstance(times, list) or not isinstance(forces, list) or len(times) != len(forces):
        raise ParameterError("coupler: time_s and force_N must be lists of equal length")
    times = [check(f"coupler.time_s[{i}]", t, _COUPLER_TIME) for i, t in enumerate(times)]
    forces = [check(f"coupler.force_N[{i}]", f, _COUPLER_FORCE) for i, f in enumerate(forces)]
    if any(b <= a for a, b in pairwise(times)):
        raise ParameterError("coupler.time_s: must increase strictly")
    return {"time_s": times, "force_N": forces}


def _control(value) -> dict:
    value = dict(_mapping("control", value))
    allowed = {"strategy", "measurement", "safety_timer_s", "q", "estimator"}
    unknown = set(value) - allowed
    if unknown:
        raise ParameterError(f"control: unknown key(s) {key_names(unknown)}; "
                             f"allowed: {key_names(allowed)}")
    strategy = _choice("control.strategy", value.get("strategy", control.DEFAULT_STRATEGY),
                       control.STRATEGIES)
    timer = control.CONTROLLER_SPECS["safety_timer_s"]
    return {
        "strategy": strategy,
        "measurement": _choice("control.measurement", value.get("measurement", "true"),
                               MEASUREMENTS),
        "safety_timer_s": check("control.safety_timer_s",
                                value.get("safety_timer_s", timer.default), timer),
        "q": _prefixed("control.", control.validate_q, strategy,
                       _mapping("control.q", value.get("q"))),
        "estimator": check_all("control.estimator",
                               _mapping("control.estimator", value.get("estimator")),
                               estimator.ESTIMATOR_SPECS),
    }


def _prefixed(prefix, check, *args):
    """``check(*args)`` with ``prefix`` put before the key its error names."""
    try:
        return check(*args)
    except ParameterError as exc:
        raise ParameterError(f"{prefix}{exc}") from None


def _flatten(data, prefix=""):
    out = {}
    items = enumerate(data) if isinstance(data, (list, tuple)) else data.items()
    for key, value in items:
        name = f"{prefix}{key}"
        if isinstance(value, Mapping) or (isinstance(value, (list, tuple)) and name in LISTS):
            out.update(_flatten(value, name + "."))
        else:
            out[name] = value
    return out


def _unflatten(flat):
    data: dict = {}
    for name, value in flat.items():
        parts = str(name).split(".")
        node = data
        for part in parts[:-1]:
            node = node.setdefault(part, {})
        node[parts[-1]] = value
    for name in LISTS:
        if name in data:
            items = data[name]
            try:
                data[name] = [items[k] for k in sorted(items, key=int)]
            except (ValueError, TypeError):
                raise ParameterError(f"{name}: flat keys must be {name}.<index>.<key>") from None
    return data
