"""Message <-> numpy conversion and validation for the topics of :mod:`msg_defs.contract`.

Every function reads fields by attribute name only (``header.stamp.sec``, ``name``, ``position``,
``fluid_pressure``, ``layout.dim``, ``data``...), so it works on rclpy messages and on messages
decoded from a recording without rclpy (rosbags, mcap_ros2), whose sequences may be lists or
numpy arrays. :func:`message_class` imports the ROS message packages, only when it is called.
"""
from __future__ import annotations

import importlib
import json
import math
from collections.abc import Sequence

import numpy as np

from . import contract

NS_PER_S = 1_000_000_000


def message_class(message_type: contract.Topic | str):
    """The Python class of a ROS message type, given as ``pkg/msg/Name`` or by a contract topic.
    Imports the message package (a ROS 2 environment) on the call."""
    if isinstance(message_type, contract.Topic):
        message_type = message_type.type
    package, kind, name = message_type.split("/")
    return getattr(importlib.import_module(f"{package}.{kind}"), name)


def strict_json(value, **dumps) -> str:
    """``value`` as strict JSON (``json.dumps`` with ``dumps``): numpy scalars as numbers,
    non-finite floats as null (a reading that does not exist, such as a lost sensor's)."""
    return json.dumps(_finite(value), allow_nan=False, **dumps)


def _finite(value):
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(v) for v in value]
    if isinstance(value, (np.floating, np.integer, np.bool_)):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def dt_to_ns(dt: float) -> int:
    """The control period in integer nanoseconds, ``round(dt * 1e9)``; ``dt`` must be positive."""
    if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
        raise ValueError(f"control period must be a positive finite number of seconds, got {dt!r}")
    ns = round(dt * 1e9)
    if ns < 1:
        raise ValueError(f"control period {dt!r} s is below 1 ns")
    return ns


def stamp_to_ns(stamp) -> int:
    """``builtin_interfaces/Time`` (``sec``, ``nanosec``) as integer nanoseconds."""
    return int(stamp.sec) * NS_PER_S + int(stamp.nanosec)


def set_stamp(stamp, t_ns: int) -> None:
    """Write integer nanoseconds ``t_ns`` into a ``builtin_interfaces/Time``."""
    stamp.sec, stamp.nanosec = divmod(int(t_ns), NS_PER_S)


def step_of(t_ns: int, dt_ns: int) -> int | None:
    """The step k with ``t_k = t_ns``, or None when ``t_ns`` is off the step grid or negative."""
    k, rest = divmod(t_ns, dt_ns)
    return k if rest == 0 and k >= 0 else None


def classify_stamp(t_ns: int, expected_ns: int, dt_ns: int) -> str | None:
    """None if ``t_ns`` is the expected step's stamp, else 'off_grid', 'stale' or 'future'."""
    if t_ns == expected_ns:
        return None
    if step_of(t_ns, dt_ns) is None:
        return "off_grid"
    return "stale" if t_ns < expected_ns else "future"


def pressure_fault(value: float, p_max: float) -> str | None:
    """None for a usable command pressure in [0, p_max] Pa, else the reject reason."""
    if not math.isfinite(value):
        return "not_finite"
    if value < 0.0:
        return "negative"
    if value > p_max:
        return "over_range"
    return None


def command_fault(msg, axle: int, expected_ns: int, dt_ns: int, p_max: float) -> str | None:
    """None if the FluidPressure ``msg`` is a valid command of ``axle`` for the step stamped
    ``expected_ns``; else one of :data:`contract.REJECT_REASONS`."""
    if msg.header.frame_id != contract.AXLE_NAMES[axle - 1]:
        return "wrong_axle"
    return (pressure_fault(float(msg.fluid_pressure), p_max)
            or classify_stamp(stamp_to_ns(msg.header.stamp), expected_ns, dt_ns))


def vector(msg, field: str, names: Sequence[str] = contract.AXLE_NAMES) -> np.ndarray:
    """The entries ``names`` of a JointState-as-named-vector's ``field`` as a float array, in the
    order of ``names`` whatever the message's order. Raises ValueError on a malformed message."""
    msg_names = list(msg.name)
    values = np.asarray(getattr(msg, field), dtype=float)
    if values.shape != (len(msg_names),):
        raise ValueError(f"{field} has {values.size} entries for {len(msg_names)} names")
    if msg_names == list(names):
        return values.copy()
    index = {n: i for i, n in enumerate(msg_names)}
    missing = [n for n in names if n not in index]
    if missing:
        raise ValueError(f"missing name(s) {', '.join(missing)} in {msg_names}")
    return values[[index[n] for n in names]]


def slip_arrays(msg) -> tuple[np.ndarray, np.ndarray]:
    """(creepage [1], angular acceleration [rad/s^2]) per axle from a /wheelsets/slip message."""
    return vector(msg, "position"), vector(msg, "velocity")


def wheel_speeds(msg) -> np.ndarray:
    """Wheel angular speeds omega [rad/s] per axle from a /wheelsets/joint_states message."""
    return vector(msg, "velocity")


def diagnostics_values(scalars: dict, per_axle: dict) -> np.ndarray:
    """The ``position`` vector of a /plant/diagnostics message, in
    :func:`contract.diagnostic_channels` order, from ``{name: float}`` and
    ``{name: (4,) array}``."""
    head = [float(scalars[n]) for n, _, _ in contract.DIAGNOSTIC_SCALARS]
    body = [np.asarray(per_axle[q], dtype=float).reshape(len(contract.AXLES))
            for q, _, _ in contract.DIAGNOSTIC_PER_AXLE]
    return np.concatenate([np.asarray(head), *body])


def diagnostics_row(msg) -> dict:
    """A /plant/diagnostics message as ``{scalar: float, per-axle quantity: (4,) array}``."""
    values = vector(msg, "position", contract.diagnostic_channels())
    n_s, n_a = len(contract.DIAGNOSTIC_SCALARS), len(contract.AXLES)
    out = {n: float(values[i]) for i, (n, _, _) in enumerate(contract.DIAGNOSTIC_SCALARS)}
    for j, (q, _, _) in enumerate(contract.DIAGNOSTIC_PER_AXLE):
        out[q] = values[n_s + j * n_a: n_s + (j + 1) * n_a].copy()
    return out


def grid_layout(x0: float, dx: float, names: Sequence[str], values: np.ndarray):
    """The /track/tribology encoding of a grid: ``(dims, data_offset, data)`` with ``dims`` a list
    of (label, size, stride) for ``layout.dim`` and ``data`` a flat float64 array."""
    values = np.asarray(values, dtype=float)
    if values.ndim != 2 or values.shape[1] != len(names):
        raise ValueError(f"grid values must be shaped (n, {len(names)}), got {values.shape}")
    if any("," in n for n in names):
        raise ValueError(f"parameter names may not contain ',': {names}")
    n, p = values.shape
    dims = [("x", n, n * p), (",".join(names), p, p)]
    return dims, 2, np.concatenate([[float(x0), float(dx)], values.ravel()])


def grid_from_msg(msg) -> tuple[float, float, tuple[str, ...], np.ndarray]:
    """``(x0 [m], dx [m], parameter names, values (n, P))`` from a /track/tribology message.
    Raises ValueError if the layout does not match the contract or a value is not finite."""
    dims = list(msg.layout.dim)
    if len(dims) != 2 or dims[0].label != "x" or int(msg.layout.data_offset) != 2:
        raise ValueError("tribology grid: expected data_offset 2 and dims ('x', parameters)")
    n, p = int(dims[0].size), int(dims[1].size)
    names = tuple(dims[1].label.split(",")) if p else ()
    data = np.asarray(msg.data, dtype=float)
    if len(names) != p or data.shape != (2 + n * p,) or int(dims[0].stride) != n * p \
            or int(dims[1].stride) != p:
        raise ValueError(f"tribology grid: sizes do not match (n={n}, P={p}, data={data.size})")
    if not np.all(np.isfinite(data)) or not data[1] > 0:
        raise ValueError("tribology grid: values must be finite and dx positive")
    return float(data[0]), float(data[1]), names, data[2:].reshape(n, p)


PATCH_COLUMNS = ("start_m", "length_m", "edge_m")
"""The first columns of a /track/patches row; the tribology parameters follow."""


def patches_layout(patches: Sequence[dict], names: Sequence[str]):
    """The /track/patches encoding: ``(dims, data_offset, data)`` as for :func:`grid_layout`;
    each patch is a mapping with ``start_m``, ``length_m``, ``edge_m`` and one value per name,
    in the order they are laid over the grid (a run's fixed patches, then its drawn ones)."""
    columns = PATCH_COLUMNS + tuple(names)
    rows = np.array([[float(p[c]) for c in columns] for p in patches], dtype=float)
    m, c = len(patches), len(columns)
    return [("patch", m, m * c), (",".join(columns), c, c)], 0, rows.reshape(m * c)


def patches_from_msg(msg) -> tuple[dict, ...]:
    """The patches of a /track/patches message as mappings (see :func:`patches_layout`), in the
    message's order. Raises ValueError if the layout does not match the contract, a value is not
    finite, a length is not positive or an edge width negative."""
    dims = list(msg.layout.dim)
    if len(dims) != 2 or dims[0].label != "patch" or int(msg.layout.data_offset) != 0:
        raise ValueError("patches: expected data_offset 0 and dims ('patch', columns)")
    m, c = int(dims[0].size), int(dims[1].size)
    columns = tuple(dims[1].label.split(","))
    data = np.asarray(msg.data, dtype=float)
    if columns[:3] != PATCH_COLUMNS or len(columns) != c or data.shape != (m * c,):
        raise ValueError(
            f"patches: columns {columns} or size {data.size} do not match m={m}, C={c}")
    if not np.all(np.isfinite(data)):
        raise ValueError("patches: values must be finite")
    rows = data.reshape(m, c)
    if np.any(rows[:, 1] <= 0.0) or np.any(rows[:, 2] < 0.0):
        raise ValueError("patches: lengths must be positive and edge widths not negative")
    return tuple({k: float(v) for k, v in zip(columns, row, strict=True)}
                 for row in data.reshape(m, c))
